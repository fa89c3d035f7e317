#include "features/keypoint_selection.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "util/error.h"

namespace hddnet {

std::vector<ScorePeak> FindLocalMaxima(const cv::Mat& score, int nms_size, int border) {
  HDDNET_CHECK(score.type() == CV_32FC1, "FindLocalMaxima: score map must be CV_32FC1");
  HDDNET_CHECK(nms_size >= 1 && nms_size % 2 == 1, "nms_size must be odd and >= 1");
  cv::Mat local_max;
  // Dilation pads with -inf-like values, so a border pixel is compared with its
  // in-image neighbours only.
  cv::dilate(score, local_max,
             cv::getStructuringElement(cv::MORPH_RECT, cv::Size(nms_size, nms_size)));
  std::vector<ScorePeak> peaks;
  for (int y = border; y < score.rows - border; ++y) {
    const float* s = score.ptr<float>(y);
    const float* m = local_max.ptr<float>(y);
    for (int x = border; x < score.cols - border; ++x) {
      if (s[x] > 0.f && s[x] == m[x]) peaks.push_back({x, y, s[x]});
    }
  }
  std::stable_sort(peaks.begin(), peaks.end(),
                   [](const ScorePeak& a, const ScorePeak& b) { return a.score > b.score; });
  return peaks;
}

void RefinePeaks(const cv::Mat& score, std::vector<ScorePeak>* peaks) {
  HDDNET_CHECK(score.type() == CV_32FC1, "RefinePeaks: score map must be CV_32FC1");
  for (auto& p : *peaks) {
    p.dx = p.dy = 0;
    if (p.x < 1 || p.y < 1 || p.x >= score.cols - 1 || p.y >= score.rows - 1) continue;
    auto s = [&](int dx, int dy) { return static_cast<double>(score.at<float>(p.y + dy, p.x + dx)); };
    const double gx = 0.5 * (s(1, 0) - s(-1, 0)), gy = 0.5 * (s(0, 1) - s(0, -1));
    const double hxx = s(1, 0) - 2 * s(0, 0) + s(-1, 0);
    const double hyy = s(0, 1) - 2 * s(0, 0) + s(0, -1);
    const double hxy = 0.25 * (s(1, 1) - s(1, -1) - s(-1, 1) + s(-1, -1));
    const double det = hxx * hyy - hxy * hxy;
    // A maximum needs a negative-definite Hessian.
    if (!(hxx < 0 && det > 1e-12 * (hxx * hxx + hyy * hyy))) continue;
    // offset = -H^-1 g
    const double ox = -(hyy * gx - hxy * gy) / det, oy = -(hxx * gy - hxy * gx) / det;
    if (!std::isfinite(ox) || !std::isfinite(oy)) continue;
    p.dx = static_cast<float>(std::clamp(ox, -0.5, 0.5));
    p.dy = static_cast<float>(std::clamp(oy, -0.5, 0.5));
  }
}

std::vector<int> PointsPerLevel(int num_points, const std::vector<double>& level_areas,
                                double exponent) {
  std::vector<double> w;
  double total = 0;
  for (double a : level_areas) {
    w.push_back(a > 0 ? std::pow(a, exponent) : 0.0);
    total += w.back();
  }
  std::vector<int> q;
  for (double x : w) {
    q.push_back(total > 0 ? static_cast<int>(std::floor(num_points * x / total)) : 0);
  }
  return q;
}

std::vector<int> TakePerLevel(const std::vector<size_t>& num_candidates,
                              const std::vector<int>& quotas) {
  HDDNET_CHECK(num_candidates.size() == quotas.size(), "TakePerLevel: size mismatch");
  std::vector<int> take(quotas.size(), 0);
  long cumulative_quota = 0, taken = 0;
  for (size_t l = 0; l < quotas.size(); ++l) {
    cumulative_quota += quotas[l];
    const long want = std::max(0L, cumulative_quota - taken);
    take[l] = static_cast<int>(std::min<long>(want, static_cast<long>(num_candidates[l])));
    taken += take[l];
  }
  return take;
}

}  // namespace hddnet
