#pragma once
// Feature types shared by extraction, the database, matching and evaluation.
#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace hddnet {

// A keypoint in COLMAP's pixel convention: the centre of the upper-left pixel is
// (0.5, 0.5), i.e. OpenCV/array coordinates + 0.5. `scale` is in original-image
// pixels (see features/keypoint_selection.h for its definition), `orientation` in
// radians (HDD-Net is upright: always 0).
struct FeatureKeypoint {
  float x = 0, y = 0;
  float scale = 1, orientation = 0;
  float score = 0;  // detector score (not stored in COLMAP's keypoints table)
  int level = 0;    // index into the extraction pyramid (0 = finest/up-sampled level)
};
using FeatureKeypoints = std::vector<FeatureKeypoint>;

// N x D float32, row-major, rows L2-normalised.
using FeatureDescriptors = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// COLMAP's pixel convention is OpenCV's + 0.5 (one place for the constant).
constexpr float kColmapPixelOffset = 0.5f;

}  // namespace hddnet
