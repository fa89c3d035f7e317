#pragma once
// Keypoint selection on detector score maps, as in the HDD-Net / Key.Net release:
// NMS over a square window (ties kept), a border without keypoints, and per-level
// quotas proportional to level area with the deficit carried to the next level.
#include <opencv2/core.hpp>
#include <vector>

namespace hddnet {

struct ScorePeak {
  int x = 0, y = 0;  // pixel indices of the level (OpenCV convention)
  float score = 0;
};

// Pixels that equal the maximum of their nms_size x nms_size neighbourhood (ties kept,
// like scipy's maximum_filter), have score > 0 and lie at least `border` pixels from
// every edge. Sorted by decreasing score, ties in raster order.
std::vector<ScorePeak> FindLocalMaxima(const cv::Mat& score, int nms_size, int border);

// quota_l = floor(num_points * area_l / sum(area)).
std::vector<int> PointsPerLevel(int num_points, const std::vector<double>& level_areas);

// Given each level's candidates (sorted by decreasing score) and quotas, returns how
// many candidates each level keeps: level l may take its quota plus whatever earlier
// levels could not fill (their deficit carries forward).
std::vector<int> TakePerLevel(const std::vector<size_t>& num_candidates,
                              const std::vector<int>& quotas);

}  // namespace hddnet
