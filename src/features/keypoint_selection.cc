#include "features/keypoint_selection.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <unordered_map>
#include <opencv2/imgproc.hpp>

#include "util/error.h"

namespace hddnet {

namespace {

// Central-difference Hessian of the score at an interior pixel (x, y).
struct Hessian2 {
  double xx, yy, xy;
};
Hessian2 ScoreHessian(const cv::Mat& score, int x, int y) {
  auto s = [&](int dx, int dy) { return static_cast<double>(score.at<float>(y + dy, x + dx)); };
  return {s(1, 0) - 2 * s(0, 0) + s(-1, 0), s(0, 1) - 2 * s(0, 0) + s(0, -1),
          0.25 * (s(1, 1) - s(1, -1) - s(-1, 1) + s(-1, -1))};
}

}  // namespace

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
    const Hessian2 h = ScoreHessian(score, p.x, p.y);
    const double hxx = h.xx, hyy = h.yy, hxy = h.xy;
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

void RefinePeaksSoftArgmax(const cv::Mat& score, int window, std::vector<ScorePeak>* peaks) {
  HDDNET_CHECK(score.type() == CV_32FC1, "RefinePeaksSoftArgmax: score map must be CV_32FC1");
  HDDNET_CHECK(window >= 3 && window % 2 == 1, "RefinePeaksSoftArgmax: window must be odd and >= 3");
  const int r = window / 2;
  for (auto& p : *peaks) {
    p.dx = p.dy = 0;
    const double peak = score.at<float>(p.y, p.x);
    if (!(peak > 0)) continue;
    double sw = 0, sx = 0, sy = 0;
    for (int y = std::max(0, p.y - r); y <= std::min(score.rows - 1, p.y + r); ++y)
      for (int x = std::max(0, p.x - r); x <= std::min(score.cols - 1, p.x + r); ++x) {
        const double w = std::exp(std::max(0.0f, score.at<float>(y, x)) / peak) - 1.0;
        sw += w;
        sx += w * (x - p.x);
        sy += w * (y - p.y);
      }
    if (!(sw > 0)) continue;
    p.dx = static_cast<float>(std::clamp(sx / sw, -0.5 * window, 0.5 * window));
    p.dy = static_cast<float>(std::clamp(sy / sw, -0.5 * window, 0.5 * window));
  }
}

double EstimateNoiseSigma(const cv::Mat& image) {
  HDDNET_CHECK(image.type() == CV_32FC1, "EstimateNoiseSigma: image must be CV_32FC1");
  if (image.rows < 3 || image.cols < 3) return 0;
  const cv::Mat kernel = (cv::Mat_<float>(3, 3) << 1, -2, 1, -2, 4, -2, 1, -2, 1);
  cv::Mat response;
  cv::filter2D(image, response, CV_32F, kernel);
  // Interior only: the border's reflected pixels are not noise.
  cv::Mat inner = cv::abs(response(cv::Rect(1, 1, image.cols - 2, image.rows - 2)));
  std::vector<float> v(inner.begin<float>(), inner.end<float>());
  auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return 1.4826 * static_cast<double>(*mid) / 6.0;
}

void PeakFilterOptions::Check() const {
  HDDNET_CHECK(min_contrast >= 0 && min_contrast < 1,
               "--HDDNetExtraction.min_contrast must be in [0, 1)");
  HDDNET_CHECK(min_contrast_noise_ratio >= 0,
               "--HDDNetExtraction.min_contrast_noise_ratio must be >= 0");
  HDDNET_CHECK(window >= 3 && window % 2 == 1, "the contrast window must be odd and >= 3");
  HDDNET_CHECK(edge_ratio == 0 || edge_ratio >= 1,
               "--HDDNetExtraction.edge_ratio must be 0 (off) or >= 1");
}

PeakFilterCounts FilterPeaks(const cv::Mat& image, const cv::Mat& score, double noise_sigma,
                             const PeakFilterOptions& options, std::vector<ScorePeak>* peaks) {
  HDDNET_CHECK(image.type() == CV_32FC1 && score.type() == CV_32FC1 &&
                   image.size() == score.size(),
               "FilterPeaks: image and score must be CV_32FC1 maps of one size");
  const double floor = std::max(options.min_contrast, options.min_contrast_noise_ratio * noise_sigma);
  const int r = options.window / 2;
  const double r_edge = options.edge_ratio;
  const double max_edge_measure = r_edge > 0 ? (r_edge + 1) * (r_edge + 1) / r_edge : 0;
  PeakFilterCounts counts;
  std::vector<ScorePeak> kept;
  kept.reserve(peaks->size());
  for (const ScorePeak& p : *peaks) {
    if (floor > 0) {
      double sum = 0, sum2 = 0;
      int n = 0;
      for (int y = std::max(0, p.y - r); y <= std::min(image.rows - 1, p.y + r); ++y) {
        const float* row = image.ptr<float>(y);
        for (int x = std::max(0, p.x - r); x <= std::min(image.cols - 1, p.x + r); ++x) {
          sum += row[x];
          sum2 += static_cast<double>(row[x]) * row[x];
          ++n;
        }
      }
      const double mean = sum / n;
      const double std_dev = std::sqrt(std::max(0.0, sum2 / n - mean * mean));
      if (!(std_dev >= floor)) {
        ++counts.low_contrast;
        continue;
      }
    }
    if (r_edge > 0) {
      // A peak on the map's edge has no centred Hessian: kept (the border removes it).
      if (p.x >= 1 && p.y >= 1 && p.x < score.cols - 1 && p.y < score.rows - 1) {
        const Hessian2 h = ScoreHessian(score, p.x, p.y);
        const double tr = h.xx + h.yy, det = h.xx * h.yy - h.xy * h.xy;
        if (!(tr < 0 && det > 0 && tr * tr / det < max_edge_measure)) {
          ++counts.edge;
          continue;
        }
      }
    }
    kept.push_back(p);
  }
  peaks->swap(kept);
  return counts;
}

cv::Rect ContentRect(const cv::Mat& image, float dark, int min_band) {
  HDDNET_CHECK(image.type() == CV_32FC1, "ContentRect: image must be CV_32FC1");
  auto row_dark = [&](int y) {
    const float* r = image.ptr<float>(y);
    return std::all_of(r, r + image.cols, [&](float v) { return v <= dark; });
  };
  auto col_dark = [&](int x, int y0, int y1) {
    for (int y = y0; y < y1; ++y)
      if (image.at<float>(y, x) > dark) return false;
    return true;
  };
  int y0 = 0, y1 = image.rows;
  while (y0 < y1 && row_dark(y0)) ++y0;
  if (y0 == y1) return {};
  while (y1 > y0 && row_dark(y1 - 1)) --y1;
  int x0 = 0, x1 = image.cols;
  while (x0 < x1 && col_dark(x0, y0, y1)) ++x0;
  while (x1 > x0 && col_dark(x1 - 1, y0, y1)) --x1;
  if (y0 < min_band) y0 = 0;
  if (image.rows - y1 < min_band) y1 = image.rows;
  if (x0 < min_band) x0 = 0;
  if (image.cols - x1 < min_band) x1 = image.cols;
  return {x0, y0, x1 - x0, y1 - y0};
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

std::vector<std::vector<int>> SelectPerLevel(
    const std::vector<std::vector<cv::Point2f>>& positions, const std::vector<int>& quotas,
    double radius) {
  HDDNET_CHECK(positions.size() == quotas.size(), "SelectPerLevel: size mismatch");
  HDDNET_CHECK(radius >= 0, "SelectPerLevel: radius must be >= 0, got ", radius);
  // Kept peaks, hashed into cells of side `radius` with their level: a peak's neighbours
  // within `radius` lie in its own cell or the 8 around it.
  struct Kept {
    cv::Point2f p;
    size_t level;
  };
  std::unordered_map<int64_t, std::vector<Kept>> grid;
  auto cell = [radius](float v) { return static_cast<int64_t>(std::floor(v / radius)); };
  auto key = [](int64_t cx, int64_t cy) { return cx * 73856093LL ^ cy * 19349663LL; };
  // Only other levels' peaks count: a level's own are spaced by NMS already.
  auto near_kept = [&](const cv::Point2f& p, size_t level) {
    const int64_t cx = cell(p.x), cy = cell(p.y);
    const double r2 = radius * radius;
    for (int64_t dy = -1; dy <= 1; ++dy)
      for (int64_t dx = -1; dx <= 1; ++dx) {
        auto it = grid.find(key(cx + dx, cy + dy));
        if (it == grid.end()) continue;
        for (const Kept& q : it->second) {
          const double ex = q.p.x - p.x, ey = q.p.y - p.y;
          if (q.level != level && ex * ex + ey * ey < r2) return true;
        }
      }
    return false;
  };

  std::vector<std::vector<int>> keep(positions.size());
  std::vector<size_t> next(positions.size(), 0);  // each level's first unvisited peak
  std::vector<std::vector<int>> passed(positions.size());  // passed over, in score order
  long taken = 0;
  // Takes level l's next peaks, passing over those near kept ones, until `want` more.
  auto take = [&](size_t l, long want) {
    for (long got = 0; next[l] < positions[l].size() && got < want; ++next[l]) {
      const cv::Point2f& p = positions[l][next[l]];
      if (radius > 0 && near_kept(p, l)) {
        passed[l].push_back(static_cast<int>(next[l]));
        continue;
      }
      keep[l].push_back(static_cast<int>(next[l]));
      if (radius > 0) grid[key(cell(p.x), cell(p.y))].push_back({p, l});
      ++got;
      ++taken;
    }
  };
  long cumulative_quota = 0;
  for (size_t l = 0; l < positions.size(); ++l) {
    cumulative_quota += quotas[l];
    take(l, std::max(0L, cumulative_quota - taken));
  }
  // Passed-over peaks would otherwise lose budget where the coarse levels run out: what
  // is still missing goes back to the levels, finest first. (With radius 0 it stays
  // missing, as in the release.)
  if (radius > 0)
    for (size_t l = 0; l < positions.size() && taken < cumulative_quota; ++l)
      take(l, cumulative_quota - taken);
  // Copies rather than fewer keypoints: where distinct peaks run out (large budgets,
  // small images), passed-over peaks fill the rest, finest level and strongest first.
  for (size_t l = 0; l < positions.size() && taken < cumulative_quota; ++l) {
    const size_t n = std::min(passed[l].size(), static_cast<size_t>(cumulative_quota - taken));
    keep[l].insert(keep[l].end(), passed[l].begin(), passed[l].begin() + n);
    std::sort(keep[l].begin(), keep[l].end());
    taken += static_cast<long>(n);
  }
  return keep;
}

}  // namespace hddnet
