#pragma once
// The byte layout of a model file (*.hddnet), without LibTorch, so that the parser can be
// fuzzed and checked on its own (model_file.h puts tensors in and out of it):
//   "HDDNETMF" | uint32 format version | str config text | str metadata text |
//   uint32 tensor count | per tensor: str name, uint32 ndim, int64 dims[ndim],
//   float32 data[prod(dims)] | uint64 FNV-1a 64 of everything before it
// where str = uint64 length + bytes; all little-endian (the machines we run on).
#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "nets/model_config.h"

namespace hddnet::nets {

// The default model's file name, searched in the build tree's and the install tree's
// models/ folder (util/misc.h FindDefaultModelFile). Here, not in model_file.h, so that
// the LibTorch-free hddnet_colmap can name it (--version).
constexpr const char* kDefaultModelFileName = "hddnet_default.hddnet";

struct ModelFileInfo {
  std::string path;
  std::string hash;  // FNV-1a 64 of the file's bytes
  int format_version = 0;
  ModelConfig config;
  // Free-form, e.g. "training_steps", "training_data", "created", "name", "licence".
  std::map<std::string, std::string> metadata;
  // A model with no "training_steps" or "training_steps" = 0 has random weights; where
  // "trained_parts" is set (e.g. "detector" after the detector-only stage), the parts
  // it does not name are untrained.
  bool IsTrained() const;
  // "" when fully trained, else the untrained parts, e.g. "descriptor".
  std::string UntrainedParts() const;
};

// Tensors are at most this many dimensions (the networks use 1 to 4).
constexpr uint32_t kMaxTensorDims = 8;

// One tensor of a file as written (`data`) or as parsed (`offset` into the bytes).
struct ModelFileTensor {
  std::string name;
  std::vector<int64_t> shape;
  const float* data = nullptr;  // EncodeModelFile's input
  size_t offset = 0;            // ParseModelFile's output: where the float32 data starts
  size_t NumElements() const;
};

struct ModelFileContents {
  ModelFileInfo info;
  std::vector<ModelFileTensor> tensors;  // in file order, names unique
};

std::string EncodeModelFile(const ModelConfig& config,
                            const std::map<std::string, std::string>& metadata,
                            const std::vector<ModelFileTensor>& tensors);

// Validates magic, version, checksum and configuration, and (unless header_only) the
// tensor table: sizes within the file, no duplicate names, nothing left over. Throws Error
// naming `path` for anything else.
ModelFileContents ParseModelFile(const std::string& path, const std::string& bytes,
                                 bool header_only = false);

}  // namespace hddnet::nets
