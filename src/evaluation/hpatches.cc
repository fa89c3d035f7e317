#include "evaluation/hpatches.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace fs = std::filesystem;

namespace {

const char* const kImageExtensions[] = {".ppm", ".pgm", ".pnm", ".png", ".jpg", ".jpeg",
                                        ".bmp", ".tif", ".tiff", ".webp"};

bool IsImageFile(const fs::path& path) {
  const std::string ext = ToLower(path.extension().string());
  for (const char* e : kImageExtensions) {
    if (ext == e) return true;
  }
  return false;
}

}  // namespace

void HomographyDatasetOptions::Check() const {
  HDDNET_CHECK(num_images >= 2, "HomographyDatasetOptions.num_images must be >= 2, got ",
               num_images);
  HDDNET_CHECK(max_long_side > 0 && max_short_side > 0 && max_short_side <= max_long_side,
               "HomographyDatasetOptions.max_long_side/max_short_side must be positive with "
               "short <= long, got ",
               max_long_side, "x", max_short_side);
}

const std::vector<NamedSequenceGroup>& NamedSequenceGroups() {
  static const std::vector<NamedSequenceGroup> groups = {
      {"v", "viewpoint"}, {"i", "illumination"}, {"b", "blur"}, {"j", "JPEG"}};
  return groups;
}

std::string SequenceGroup(const std::string& sequence_name) {
  const size_t underscore = sequence_name.find('_');
  const std::string prefix =
      underscore == std::string::npos ? sequence_name : sequence_name.substr(0, underscore);
  for (const NamedSequenceGroup& g : NamedSequenceGroups())
    if (prefix == g.prefix) return g.name;
  return prefix;
}

int SequenceGroupRank(const std::string& group) {
  const auto& groups = NamedSequenceGroups();
  int rank = 0;
  while (rank < static_cast<int>(groups.size()) && group != groups[rank].name) ++rank;
  return rank;
}

Eigen::Matrix3d ReadHomographyFile(const std::string& path) {
  HDDNET_CHECK(fs::is_regular_file(path), "homography file '", path, "' is missing");
  const std::string text = ReadFileToString(path);
  std::istringstream lines(text);
  std::string line;
  std::vector<std::vector<double>> rows;
  int line_number = 0;
  while (std::getline(lines, line)) {
    ++line_number;
    if (Trim(line).empty()) continue;
    std::istringstream tokens(line);
    std::string token;
    std::vector<double> row;
    while (tokens >> token) {
      char* end = nullptr;
      const double v = std::strtod(token.c_str(), &end);
      HDDNET_CHECK(end && *end == '\0' && std::isfinite(v), "homography file '", path, "' line ",
                   line_number, ": '", token, "' is not a finite number");
      row.push_back(v);
    }
    HDDNET_CHECK(row.size() == 3, "homography file '", path, "' line ", line_number, " has ",
                 row.size(), " numbers; expected a 3x3 matrix, three numbers per line");
    rows.push_back(row);
  }
  HDDNET_CHECK(rows.size() == 3, "homography file '", path, "' has ", rows.size(),
               " rows; expected a 3x3 matrix");
  Eigen::Matrix3d H;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) H(r, c) = rows[r][c];
  // Scale-free test: compare the determinant with the size of the entries.
  const double scale = H.cwiseAbs().maxCoeff();
  HDDNET_CHECK(scale > 0 && std::abs(H.determinant()) > 1e-12 * scale * scale * scale,
               "homography file '", path, "' holds a singular matrix");
  return H;
}

std::string FindSequenceImage(const std::string& dir, int index) {
  const std::string stem = std::to_string(index);
  std::vector<std::string> found;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    if (entry.path().stem().string() == stem && IsImageFile(entry.path()) &&
        entry.is_regular_file()) {
      found.push_back(entry.path().string());
    }
  }
  HDDNET_CHECK(!ec, "cannot list sequence folder '", dir, "': ", ec.message());
  HDDNET_CHECK(!found.empty(), "sequence folder '", dir, "': image ", index, " is missing (expected '",
               (fs::path(dir) / (stem + ".ppm")).string(), "' or another image extension)");
  std::sort(found.begin(), found.end());
  HDDNET_CHECK(found.size() == 1, "sequence folder '", dir, "': image ", index,
               " is ambiguous ('", found[0], "' and '", found[1], "')");
  return found[0];
}

HomographySequence ReadHomographySequence(const std::string& dir,
                                          const HomographyDatasetOptions& options) {
  options.Check();
  HDDNET_CHECK(fs::is_directory(dir), "sequence folder '", dir, "' does not exist");
  HomographySequence seq;
  seq.dir = dir;
  seq.name = fs::path(dir).filename().string();
  if (seq.name.empty()) seq.name = fs::path(dir).parent_path().filename().string();
  seq.group = SequenceGroup(seq.name);
  for (int k = 1; k <= options.num_images; ++k) {
    const std::string path = FindSequenceImage(dir, k);
    // IMREAD_UNCHANGED skips colour conversion; only the size is needed here.
    const cv::Mat image = cv::imread(path, cv::IMREAD_UNCHANGED);
    HDDNET_CHECK(!image.empty(), "image '", path, "' cannot be read (corrupt or unsupported)");
    seq.image_paths.push_back(path);
    seq.widths.push_back(image.cols);
    seq.heights.push_back(image.rows);
    seq.homographies.push_back(
        k == 1 ? Eigen::Matrix3d::Identity()
               : ReadHomographyFile((fs::path(dir) / ("H_1_" + std::to_string(k))).string()));
  }
  return seq;
}

HomographyDataset ReadHomographyDataset(const std::string& dir,
                                        const HomographyDatasetOptions& options) {
  options.Check();
  HDDNET_CHECK(fs::is_directory(dir), "dataset folder '", dir, "' does not exist");
  std::vector<std::string> folders;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (entry.is_directory() && !name.empty() && name[0] != '.') folders.push_back(name);
  }
  std::sort(folders.begin(), folders.end());
  HDDNET_CHECK(!folders.empty(), "dataset folder '", dir,
               "' has no sequence folders (expected HPatches layout: <sequence>/1.ppm, H_1_2, ...)");

  HomographyDataset dataset;
  dataset.dir = dir;
  for (const std::string& name : folders) {
    HomographySequence seq = ReadHomographySequence((fs::path(dir) / name).string(), options);
    std::string too_large;
    for (int i = 0; i < seq.num_images() && options.skip_large_images; ++i) {
      const int long_side = std::max(seq.widths[i], seq.heights[i]);
      const int short_side = std::min(seq.widths[i], seq.heights[i]);
      if (long_side > options.max_long_side || short_side > options.max_short_side) {
        too_large = Msg("image ", i + 1, " is ", seq.widths[i], "x", seq.heights[i], ", larger than ",
                        options.max_long_side, "x", options.max_short_side);
        break;
      }
    }
    if (too_large.empty()) {
      dataset.sequences.push_back(std::move(seq));
    } else {
      dataset.skipped.push_back({name, too_large});
    }
  }
  return dataset;
}

}  // namespace hddnet
