#include "localization/benchmark_split.h"

#include <algorithm>
#include <filesystem>
#include <sstream>

#include <Eigen/LU>
#include <opencv2/imgcodecs.hpp>

#include "geometry/alignment.h"
#include "geometry/nerf_transforms.h"
#include "image/camera_models.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {

namespace fs = std::filesystem;

namespace {

ImageIntrinsics PinholeIntrinsics(const std::string& name, const Eigen::Matrix3d& K,
                                  uint64_t width, uint64_t height) {
  return {name, kPinhole, width, height, {K(0, 0), K(1, 1), K(0, 2), K(1, 2)}};
}

std::vector<ReferenceImage> ReadStrechaFolder(const std::string& dir) {
  std::vector<ReferenceImage> out;
  for (const auto& [name, c] : ReadStrechaCameraFolder(dir)) {
    HDDNET_CHECK(c.width > 0 && c.height > 0, "camera file ", c.path,
                 ": no image size (the last line must be 'W H')");
    out.push_back({PinholeIntrinsics(name, c.K, c.width, c.height), c.pose});
  }
  return out;
}

// An image's size (0 x 0 when it cannot be read), for ground truth that does not give it.
cv::Size ImageSize(const std::string& image) {
  return cv::imread(image, cv::IMREAD_UNCHANGED).size();
}

// Middlebury's par file; the image sizes from the images themselves.
std::vector<ReferenceImage> ReadMiddleburyPar(const std::string& path, const std::string& image_path) {
  std::vector<ReferenceImage> out;
  for (const MiddleburyCamera& c : ReadMiddleburyParFile(path)) {
    const std::string image = (fs::path(image_path) / c.name).string();
    const cv::Size size = ImageSize(image);
    HDDNET_CHECK(!size.empty(), path, ":", c.line_number, ": cannot read the image ", image,
                 " (its size is the camera's)");
    out.push_back({PinholeIntrinsics(c.name, c.K, size.width, size.height), c.pose});
  }
  return out;
}

// A NeRF transforms.json: PINHOLE, or OPENCV where it gives distortion; the image size
// from the file, else from the image.
std::vector<ReferenceImage> ReadNerf(const std::string& path, const std::string& image_path) {
  std::vector<ReferenceImage> out;
  for (const NerfCamera& c : ReadNerfTransforms(path)) {
    uint64_t w = c.width, h = c.height;
    if (w == 0 || h == 0) {
      const std::string image = (fs::path(image_path) / c.name).string();
      const cv::Size size = ImageSize(image);
      HDDNET_CHECK(!size.empty(), path, ": frame ", c.name, " has no \"w\" and \"h\" and the "
                   "image ", image, " cannot be read (its size is the camera's)");
      w = size.width;
      h = size.height;
    }
    ImageIntrinsics in = PinholeIntrinsics(c.name, c.K, w, h);
    if (c.k1 != 0 || c.k2 != 0 || c.p1 != 0 || c.p2 != 0) {
      in.model_id = kOpenCV;
      in.params.insert(in.params.end(), {c.k1, c.k2, c.p1, c.p2});
    }
    out.push_back({in, c.pose});
  }
  return out;
}

}  // namespace

std::vector<ReferenceImage> ReadGroundTruthCameras(const std::string& ground_truth_path,
                                                   const std::string& image_path) {
  std::vector<ReferenceImage> out;
  switch (DetectGroundTruthFormat(ground_truth_path)) {  // the rules model_analyzer's reader uses
    case GroundTruthFormat::kMiddleburyPar:
      out = ReadMiddleburyPar(ground_truth_path, image_path);
      break;
    case GroundTruthFormat::kColmapModel:
      out = ReadReferenceImages(ground_truth_path, "");
      break;
    case GroundTruthFormat::kColmapImagesText:
      throw Error(Msg("ground truth ", ground_truth_path,
                      " is a COLMAP images.txt: it has poses but no intrinsics; give the model "
                      "folder (with cameras.txt)"));
    case GroundTruthFormat::kStrechaFolder:
      out = ReadStrechaFolder(ground_truth_path);
      break;
    case GroundTruthFormat::kNerfTransforms:
      out = ReadNerf(ground_truth_path, image_path);
      break;
  }
  std::sort(out.begin(), out.end(), [](const ReferenceImage& a, const ReferenceImage& b) {
    return a.intrinsics.name < b.intrinsics.name;
  });
  return out;
}

void LocalizationSplitOptions::Check() const {
  HDDNET_CHECK(query_every >= 2, "query_every must be >= 2, got ", query_every);
  HDDNET_CHECK(query_offset >= 0 && query_offset < query_every,
               "query_offset must be in [0, query_every), got ", query_offset);
}

LocalizationSplit SplitCameras(const std::vector<ReferenceImage>& cameras,
                               const LocalizationSplitOptions& options) {
  options.Check();
  LocalizationSplit split;
  for (size_t i = 0; i < cameras.size(); ++i) {
    const bool query = static_cast<int>(i % options.query_every) == options.query_offset;
    (query ? split.queries : split.references).push_back(cameras[i]);
  }
  HDDNET_CHECK(split.references.size() >= 2 && !split.queries.empty(), "a split of ",
               cameras.size(), " cameras needs at least 2 reference images and 1 query");
  return split;
}

void WriteLocalizationSplit(const LocalizationSplit& split, const std::string& output_path) {
  fs::create_directories(output_path);
  const fs::path out(output_path);
  std::vector<NvmCamera> nvm;
  std::vector<ImageIntrinsics> reference_intrinsics, query_intrinsics;
  for (const ReferenceImage& r : split.references) {
    NvmCamera c;
    c.name = r.intrinsics.name;
    c.focal_length = CameraModelMeanFocalLength(r.intrinsics.model_id, r.intrinsics.params);
    c.center = r.pose.Center();
    c.pose = r.pose;
    nvm.push_back(c);
    reference_intrinsics.push_back(r.intrinsics);
  }
  PoseList truth;
  for (const ReferenceImage& q : split.queries) {
    query_intrinsics.push_back(q.intrinsics);
    truth.emplace_back(q.intrinsics.name, q.pose);
  }
  WriteNvmCameras((out / "reference.nvm").string(), nvm);
  WriteIntrinsicsList((out / "database_intrinsics.txt").string(), reference_intrinsics);
  WriteIntrinsicsList((out / "queries_with_intrinsics.txt").string(), query_intrinsics);
  WritePoseFile((out / "queries_ground_truth.txt").string(), truth);
}

}  // namespace hddnet
