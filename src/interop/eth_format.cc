#include "interop/eth_format.h"

#include <cstring>
#include <filesystem>
#include <map>
#include <limits>

#include "database/database.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

template <typename T>
void Write(const std::string& path, int32_t rows, int32_t cols, const std::vector<T>& data) {
  HDDNET_CHECK(rows >= 0 && cols >= 0 &&
                   data.size() == static_cast<size_t>(rows) * static_cast<size_t>(cols),
               "ETH matrix for '", path, "': ", rows, " x ", cols, " does not hold ",
               data.size(), " values");
  std::string bytes(8 + data.size() * sizeof(T), '\0');
  std::memcpy(&bytes[0], &rows, 4);
  std::memcpy(&bytes[4], &cols, 4);
  if (!data.empty()) std::memcpy(&bytes[8], data.data(), data.size() * sizeof(T));
  const fs::path parent = fs::path(path).parent_path();
  if (!parent.empty()) fs::create_directories(parent);
  WriteFileAtomic(path, bytes);
}

template <typename T>
void Read(const std::string& path, int32_t* rows, int32_t* cols, std::vector<T>* data) {
  const std::string bytes = ReadFileToString(path);
  HDDNET_CHECK(bytes.size() >= 8, "ETH file '", path, "' is too short for its header");
  std::memcpy(rows, &bytes[0], 4);
  std::memcpy(cols, &bytes[4], 4);
  HDDNET_CHECK(*rows >= 0 && *cols >= 0 &&
                   (bytes.size() - 8) / sizeof(T) ==
                       static_cast<uint64_t>(*rows) * static_cast<uint64_t>(*cols) &&
                   (bytes.size() - 8) % sizeof(T) == 0,
               "ETH file '", path, "': header says ", *rows, " x ", *cols, " but it holds ",
               bytes.size() - 8, " bytes of data");
  data->resize(static_cast<size_t>(*rows) * static_cast<size_t>(*cols));
  if (!data->empty()) std::memcpy(data->data(), &bytes[8], data->size() * sizeof(T));
}

int32_t ToInt32(size_t n, const std::string& what) {
  HDDNET_CHECK(n <= static_cast<size_t>(std::numeric_limits<int32_t>::max()), what,
               ": too large for the ETH format (", n, ")");
  return static_cast<int32_t>(n);
}

}  // namespace

void WriteEthMatrix(const std::string& path, const EthMatrixFloat& m) {
  Write(path, m.rows, m.cols, m.data);
}
void WriteEthMatrix(const std::string& path, const EthMatrixUint32& m) {
  Write(path, m.rows, m.cols, m.data);
}
EthMatrixFloat ReadEthMatrixFloat(const std::string& path) {
  EthMatrixFloat m;
  Read(path, &m.rows, &m.cols, &m.data);
  return m;
}
EthMatrixUint32 ReadEthMatrixUint32(const std::string& path) {
  EthMatrixUint32 m;
  Read(path, &m.rows, &m.cols, &m.data);
  return m;
}

void EthExportOptions::Check() const {
  HDDNET_CHECK(!database_path.empty(), "--database_path is required");
  HDDNET_CHECK(fs::is_regular_file(database_path), "database '", database_path,
               "' does not exist");
  HDDNET_CHECK(!output_path.empty(), "--output_path is required");
}

EthExportSummary ExportEthBenchmarkFiles(const EthExportOptions& options) {
  options.Check();
  auto db = Database::Open(options.database_path);
  const fs::path out = options.output_path;
  EthExportSummary s;
  std::vector<ImageRecord> images;
  for (const auto& image : db->ReadAllImages()) {
    if (!db->ExistsKeypoints(image.image_id)) continue;
    images.push_back(image);
    const FeatureKeypoints kps = db->ReadKeypoints(image.image_id);
    EthMatrixFloat k;
    k.rows = ToInt32(kps.size(), image.name);
    k.cols = 4;
    for (const auto& kp : kps) k.data.insert(k.data.end(), {kp.x, kp.y, kp.scale, kp.orientation});
    WriteEthMatrix((out / "keypoints" / (image.name + ".bin")).string(), k);
    if (options.export_descriptors) {
      const FeatureDescriptors d = db->ReadDescriptorsFloat(image.image_id);
      EthMatrixFloat m;
      m.rows = ToInt32(static_cast<size_t>(d.rows()), image.name);
      m.cols = ToInt32(static_cast<size_t>(d.cols()), image.name);
      m.data.assign(d.data(), d.data() + d.size());  // row-major already
      WriteEthMatrix((out / "descriptors" / (image.name + ".bin")).string(), m);
    }
    ++s.num_images;
  }
  if (options.export_matches) {
    std::map<image_t, std::string> names;
    for (const auto& image : images) names[image.image_id] = image.name;
    // (smaller id, larger id): the benchmark's importer does not swap columns.
    for (const auto& [a, b] : db->ReadMatchedPairs()) {
      const FeatureMatches matches = db->ReadMatches(a, b);
      EthMatrixUint32 m;
      m.rows = ToInt32(matches.size(), names.at(a));
      m.cols = 2;
      for (const auto& [x, y] : matches) m.data.insert(m.data.end(), {x, y});
      WriteEthMatrix((out / "matches" / (names.at(a) + "---" + names.at(b) + ".bin")).string(), m);
      ++s.num_pairs;
    }
  }
  return s;
}

}  // namespace hddnet
