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
  // Sub-pixel offset of the peak from (x, y) in level pixels, each in [-0.5, 0.5]
  // (0 unless RefinePeaks ran).
  float dx = 0, dy = 0;
};

// Pixels that equal the maximum of their nms_size x nms_size neighbourhood (ties kept,
// like scipy's maximum_filter), have score > 0 and lie at least `border` pixels from
// every edge. Sorted by decreasing score, ties in raster order.
std::vector<ScorePeak> FindLocalMaxima(const cv::Mat& score, int nms_size, int border);

// Sets each peak's (dx, dy) to the maximum of the quadratic fitted to the score's 3x3
// neighbourhood (central differences, as SIFT's keypoint interpolation): a peak found on
// a coarse pyramid level is otherwise off by up to half a level pixel, which is 2.8
// original pixels on the release pyramid's coarsest level. Peaks on the image edge, or
// whose neighbourhood is not a strict maximum of the fit (flat, ridge, saddle), keep
// (0, 0); offsets are clamped to half a pixel so a peak never leaves its own pixel.
void RefinePeaks(const cv::Mat& score, std::vector<ScorePeak>* peaks);

// Sets each peak's (dx, dy) to the soft-argmax of the score over the window x window
// pixels around it, with M-SIP's index-proposal weights exp(S / S_peak) - 1 (Key.Net's
// ip_layer: the location the detector is trained to make consistent across views). Pixels
// outside the map are left out; offsets stay within half the window. `window` odd, >= 3.
void RefinePeaksSoftArgmax(const cv::Mat& score, int window, std::vector<ScorePeak>* peaks);

// Robust estimate of the standard deviation of an image's additive noise: the median
// absolute response of Immerkaer's operator [1 -2 1; -2 4 -2; 1 -2 1] (which cancels
// linear intensity ramps; its response to white noise has 6 sigma), scaled by 1.4826 for
// a Gaussian. The median keeps texture out while it covers less than half the image; a
// clean or constant image gives 0.
double EstimateNoiseSigma(const cv::Mat& image);

// The tests a score peak must pass to become a keypoint, so that a budget of N is an
// upper bound and not a quota filled from the background: a learned detector's score is
// normalised locally (Key.Net's LocalNorm), so a flat or black region still has maxima,
// and a constant one ties everywhere.
struct PeakFilterOptions {
  // The level image's standard deviation over window x window pixels around the peak
  // must reach max(min_contrast, min_contrast_noise_ratio x the level's noise sigma):
  // the image values are in [0, 1] (divided by the image's maximum), like SIFT's
  // contrast threshold an absolute floor, and the noise-relative one for noisy sensors.
  double min_contrast = 0;
  double min_contrast_noise_ratio = 0;
  int window = 15;
  // SIFT's edge test on the score map: tr(H)^2 / det(H) of the 3x3 Hessian at the peak
  // must stay below (r + 1)^2 / r, and H be negative definite. A ridge of the score (along
  // an image edge, a frame, or the band where the networks' padding responds) fails it.
  // 0 = off.
  double edge_ratio = 0;
  bool Any() const { return min_contrast > 0 || min_contrast_noise_ratio > 0 || edge_ratio > 0; }
  void Check() const;
};

struct PeakFilterCounts {
  int low_contrast = 0, edge = 0;
};

// Removes the peaks of `score` (a map of the same size as `image`, both CV_32FC1) that
// fail the tests above; the order of the others is kept. noise_sigma: the level's
// (EstimateNoiseSigma), used only with min_contrast_noise_ratio > 0.
PeakFilterCounts FilterPeaks(const cv::Mat& image, const cv::Mat& score, double noise_sigma,
                             const PeakFilterOptions& options, std::vector<ScorePeak>* peaks);

// The image inside the dark bands along its edges (letterboxes, black frames, a black
// background that reaches the edge): the edge rows and columns whose pixels are all at
// most `dark` are peeled off, each side until a brighter pixel. The networks take such a
// band for their zero padding and respond along its inner edge as they do along the
// image's own, so the extractor applies its border there too. Bands narrower than
// min_band pixels are ignored; an image dark everywhere gives an empty rectangle.
cv::Rect ContentRect(const cv::Mat& image, float dark, int min_band = 2);

// quota_l = floor(num_points * w_l / sum(w)), w_l = area_l^exponent (1: the release's
// quotas proportional to area; 0: equal quotas).
std::vector<int> PointsPerLevel(int num_points, const std::vector<double>& level_areas,
                                double exponent = 1.0);

// Which peaks each level keeps: levels in order (finest first), each taking its peaks in
// score order until it holds its quota plus what earlier levels could not fill (the
// deficit carries forward; what the last level cannot fill stays unfilled, as in the
// release). positions[l]: level l's peaks, sorted by score, in one coordinate frame for
// all levels. Returns each level's kept indices, increasing (with radius 0, a prefix of
// each level's peaks).
//
// With radius > 0, a peak within `radius` of one kept on another level is passed over and
// the level's next taken: the pyramid finds one corner on several levels, and each copy
// spends budget on a place already held (an SfM track can use only one of them per image,
// and their similar descriptors defeat the ratio test). What the levels then leave
// unfilled goes back to them, finest first, and only where distinct peaks run out are
// passed-over ones taken, so the keypoint count is the release's.
std::vector<std::vector<int>> SelectPerLevel(
    const std::vector<std::vector<cv::Point2f>>& positions, const std::vector<int>& quotas,
    double radius);

}  // namespace hddnet
