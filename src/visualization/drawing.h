#pragma once
// Pictures of features and matches, the first thing to look at when a reconstruction
// fails: keypoints as circles scaled by their scale and coloured by rank (HDD-Net stores
// keypoints by decreasing score, so rank is score order), and an image pair side by side
// with its verified (inlier) matches in one colour, the other raw matches in another,
// and a legend with the counts.
#include <opencv2/core.hpp>

#include <string>

#include "database/database.h"
#include "features/types.h"

namespace hddnet {

struct DrawingOptions {
  double radius_per_scale = 4;  // circle radius in pixels per unit of keypoint scale
  int max_size = 2000;          // the picture's longer side is downscaled to at most this
  // Lines drawn at most, a fixed random subset of each kind (a wall of 1000 lines hides
  // the image); the legend gives the full counts.
  int max_inlier_lines = 500;
  int max_outlier_lines = 500;
  void Check() const;
};

// `image` is 8-bit gray or BGR as read (Bitmap); keypoints in COLMAP's pixel convention.
cv::Mat DrawKeypoints(const cv::Mat& image, const FeatureKeypoints& keypoints,
                      const DrawingOptions& options);

struct PairCounts {
  size_t num_keypoints1 = 0, num_keypoints2 = 0, num_raw = 0, num_inliers = 0;
  int config = kTwoViewUndefined;
};

// Inliers in green, the other raw matches in red (thin), a legend at the top.
cv::Mat DrawMatches(const cv::Mat& image1, const FeatureKeypoints& keypoints1,
                    const cv::Mat& image2, const FeatureKeypoints& keypoints2,
                    const FeatureMatches& raw_matches, const FeatureMatches& inlier_matches,
                    const PairCounts& counts, const DrawingOptions& options);

// COLMAP's name of a TwoViewGeometry configuration, e.g. "CALIBRATED".
std::string TwoViewConfigName(int config);

}  // namespace hddnet
