#pragma once
// The ETH local-feature-evaluation benchmark's files (ahojnnes/local-feature-evaluation),
// so that its own scripts (reconstruction_pipeline.py) run on features from a database:
// each file is <int32 rows><int32 cols> then rows x cols values, row-major;
//   keypoints/<IMAGE>.bin        float32 N x 4 (x, y, scale, orientation), COLMAP pixels
//   descriptors/<IMAGE>.bin      float32 N x D
//   matches/<IMG1>---<IMG2>.bin  uint32 M x 2, zero-based indices into IMG1, IMG2
// Its importer inserts matches without COLMAP's column swap, so IMG1 is always the image
// with the smaller id in the database: the files import correctly as they are.
#include <cstdint>
#include <string>
#include <vector>

namespace hddnet {

struct EthMatrixFloat {
  int32_t rows = 0, cols = 0;
  std::vector<float> data;
};
struct EthMatrixUint32 {
  int32_t rows = 0, cols = 0;
  std::vector<uint32_t> data;
};

// Written atomically; the folder is created.
void WriteEthMatrix(const std::string& path, const EthMatrixFloat& m);
void WriteEthMatrix(const std::string& path, const EthMatrixUint32& m);
// Throws Error naming the file when the header and the size disagree.
EthMatrixFloat ReadEthMatrixFloat(const std::string& path);
EthMatrixUint32 ReadEthMatrixUint32(const std::string& path);

struct EthExportOptions {
  std::string database_path;
  std::string output_path;        // gets keypoints/, descriptors/, matches/
  bool export_descriptors = true;
  bool export_matches = true;     // the raw `matches` rows (the benchmark verifies them)
  void Check() const;
};

struct EthExportSummary {
  int num_images = 0, num_pairs = 0;
};

EthExportSummary ExportEthBenchmarkFiles(const EthExportOptions& options);

}  // namespace hddnet
