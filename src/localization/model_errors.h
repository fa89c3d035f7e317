#pragma once
// Reprojection errors of a model's observations, grouped by the scale of the keypoint
// each observation comes from. A mean reprojection error hides where it comes from: an
// HDD-Net keypoint found on a coarse pyramid level is localised in that level's pixels
// (up to 5.7x the base level's), SIFT's in its octave's. Grouped by scale, two extraction
// settings (or methods) compare level by level.
#include <map>
#include <string>
#include <vector>

#include "geometry/alignment.h"
#include "localization/reconstruction.h"

namespace hddnet {

struct ScaleBinErrors {
  double scale_min = 0, scale_max = 0;  // keypoint scales in [scale_min, scale_max)
  long observations = 0;
  double mean_px = 0, median_px = 0;
};

// Every observation (registered image, 2D point with a 3D point) is projected with its
// image's camera and pose; its error is the distance to the 2D point, in pixels. Bins are
// half octaves, [2^(k/2), 2^((k+1)/2)), one per level of a pyramid with factor sqrt(2);
// only bins with observations are returned, by increasing scale. keypoint_scales: by image
// name, the scale of each 2D point in the model's order (the database's keypoints). Throws
// Error naming the image when it has no scales or a count other than its 2D points', and
// when a camera model has no projection here.
std::vector<ScaleBinErrors> ReprojectionErrorsByScale(
    const Reconstruction& model, const std::map<std::string, std::vector<float>>& keypoint_scales);

// Each image's keypoint scales as Database::ReadKeypoints gives them (the scale column,
// or COLMAP's scale of an affine shape), by image name, from a database opened read-only.
std::map<std::string, std::vector<float>> ReadKeypointScales(const std::string& database_path);

// A JSON array of the bins; `indent` spaces before each element.
std::string ScaleBinErrorsToJson(const std::vector<ScaleBinErrors>& bins, int indent = 2);

// One registered image's camera as the model estimated it (self-calibration: each image's
// focal length and distortion under the ETH protocol), its observations, and its pose
// errors where `errors` has the image: what drives a median pose error, image by image.
struct ImageCameraErrors {
  std::string name;
  std::string camera_model;    // COLMAP's name
  std::vector<double> params;  // in COLMAP's order (SIMPLE_RADIAL: f, cx, cy, k)
  long observations = 0;       // 2D points with a 3D point
  bool has_errors = false;
  double position_error = 0, rotation_error_deg = 0;
};

// The registered images by name; `errors` may be null (then no pose errors).
std::vector<ImageCameraErrors> PerImageCameras(const Reconstruction& model,
                                               const PoseErrors* errors);

// A JSON array of the images; `indent` spaces before each element.
std::string ImageCameraErrorsToJson(const std::vector<ImageCameraErrors>& images, int indent = 2);

}  // namespace hddnet
