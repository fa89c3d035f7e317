#include "visualization/drawing.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>
#include <set>
#include <sstream>

#include "util/error.h"

namespace hddnet {
namespace {

cv::Mat ToBgr8(const cv::Mat& image) {
  HDDNET_CHECK(!image.empty(), "drawing: empty image");
  cv::Mat eight;
  if (image.depth() == CV_16U) {
    image.convertTo(eight, CV_8U, 1.0 / 257.0);
  } else {
    HDDNET_CHECK(image.depth() == CV_8U, "drawing: only 8- and 16-bit images");
    eight = image;
  }
  cv::Mat bgr;
  if (eight.channels() == 1) {
    cv::cvtColor(eight, bgr, cv::COLOR_GRAY2BGR);
  } else {
    bgr = eight.clone();
  }
  // Dimmed, so that the features stand out on any image.
  bgr.convertTo(bgr, -1, 0.6, 0);
  return bgr;
}

double ScaleFor(const cv::Size& size, int max_size) {
  const int longer = std::max(size.width, size.height);
  return longer > max_size ? static_cast<double>(max_size) / longer : 1.0;
}

cv::Mat Resized(const cv::Mat& image, double s) {
  if (s == 1.0) return image;
  cv::Mat out;
  cv::resize(image, out, cv::Size(), s, s, cv::INTER_AREA);
  return out;
}

// COLMAP pixel centre (0.5, 0.5) -> array coordinates, scaled, in 1/16 px for cv's shift.
constexpr int kShift = 4;
cv::Point ToPoint(float x, float y, double s) {
  return cv::Point(static_cast<int>(std::lround((x - 0.5) * s * (1 << kShift))),
                   static_cast<int>(std::lround((y - 0.5) * s * (1 << kShift))));
}

// A band above the picture (never over it) with one coloured line per entry.
cv::Mat WithLegend(const cv::Mat& image,
                   const std::vector<std::pair<std::string, cv::Scalar>>& lines) {
  const double font = std::clamp(image.cols / 1600.0, 0.35, 1.2);
  const int thickness = font > 0.7 ? 2 : 1;
  int baseline = 0;
  const int h = cv::getTextSize("Ag", cv::FONT_HERSHEY_SIMPLEX, font, thickness, &baseline).height;
  const int line_h = h + baseline + 4;
  cv::Mat band(line_h * static_cast<int>(lines.size()) + 6, image.cols, CV_8UC3,
               cv::Scalar(0, 0, 0));
  for (size_t i = 0; i < lines.size(); ++i) {
    cv::putText(band, lines[i].first, cv::Point(6, line_h * static_cast<int>(i + 1)),
                cv::FONT_HERSHEY_SIMPLEX, font, lines[i].second, thickness, cv::LINE_AA);
  }
  cv::Mat out;
  cv::vconcat(band, image, out);
  return out;
}

}  // namespace

void DrawingOptions::Check() const {
  HDDNET_CHECK(radius_per_scale > 0, "radius_per_scale must be > 0");
  HDDNET_CHECK(max_size >= 64, "max_size must be >= 64");
  HDDNET_CHECK(max_inlier_lines >= 0 && max_outlier_lines >= 0,
               "max_inlier_lines and max_outlier_lines must be >= 0");
}

std::string TwoViewConfigName(int config) {
  static const char* const kNames[] = {"UNDEFINED", "DEGENERATE", "CALIBRATED",
                                       "UNCALIBRATED", "PLANAR", "PANORAMIC",
                                       "PLANAR_OR_PANORAMIC", "WATERMARK", "MULTIPLE"};
  return config >= 0 && config <= kTwoViewMultiple ? kNames[config] : "UNKNOWN";
}

cv::Mat DrawKeypoints(const cv::Mat& image, const FeatureKeypoints& keypoints,
                      const DrawingOptions& options) {
  options.Check();
  const double s = ScaleFor(image.size(), options.max_size);
  cv::Mat out = Resized(ToBgr8(image), s);
  // Weakest first, so that the strongest are drawn on top. Colour: rank in the stored
  // (score) order through the TURBO map, red = strongest.
  const size_t n = keypoints.size();
  cv::Mat ranks(1, 256, CV_8UC1);
  for (int i = 0; i < 256; ++i) ranks.at<uint8_t>(0, i) = static_cast<uint8_t>(i);
  cv::Mat lut;
  cv::applyColorMap(ranks, lut, cv::COLORMAP_TURBO);
  for (size_t k = n; k-- > 0;) {
    const auto& kp = keypoints[k];
    const int level = n > 1 ? static_cast<int>(255 - 255 * k / (n - 1)) : 255;
    const cv::Vec3b c = lut.at<cv::Vec3b>(0, level);
    const int radius = static_cast<int>(
        std::lround(std::max(1.0, options.radius_per_scale * kp.scale * s) * (1 << kShift)));
    cv::circle(out, ToPoint(kp.x, kp.y, s), radius, cv::Scalar(c[0], c[1], c[2]), 1,
               cv::LINE_AA, kShift);
  }
  std::ostringstream radius;
  radius << options.radius_per_scale;
  return WithLegend(out, {{std::to_string(n) + " keypoints", cv::Scalar(255, 255, 255)},
                          {"radius " + radius.str() + " x scale; red strongest, blue weakest",
                           cv::Scalar(200, 200, 200)}});
}

cv::Mat DrawMatches(const cv::Mat& image1, const FeatureKeypoints& keypoints1,
                    const cv::Mat& image2, const FeatureKeypoints& keypoints2,
                    const FeatureMatches& raw_matches, const FeatureMatches& inlier_matches,
                    const PairCounts& counts, const DrawingOptions& options) {
  options.Check();
  const cv::Mat a = ToBgr8(image1), b = ToBgr8(image2);
  cv::Mat side(std::max(a.rows, b.rows), a.cols + b.cols, CV_8UC3, cv::Scalar(0, 0, 0));
  a.copyTo(side(cv::Rect(0, 0, a.cols, a.rows)));
  b.copyTo(side(cv::Rect(a.cols, 0, b.cols, b.rows)));
  const double s = ScaleFor(side.size(), options.max_size);
  cv::Mat out = Resized(side, s);
  auto valid = [&](const FeatureMatch& m) {
    return m.first < keypoints1.size() && m.second < keypoints2.size();
  };
  auto line = [&](const FeatureMatch& m, const cv::Scalar& colour, int thickness) {
    const auto& k1 = keypoints1[m.first];
    const auto& k2 = keypoints2[m.second];
    cv::line(out, ToPoint(k1.x, k1.y, s), ToPoint(k2.x + static_cast<float>(a.cols), k2.y, s),
             colour, thickness, cv::LINE_AA, kShift);
  };
  const std::set<FeatureMatch> inliers(inlier_matches.begin(), inlier_matches.end());
  std::vector<FeatureMatch> outliers, shown_inliers;
  for (const auto& m : raw_matches)
    if (valid(m) && !inliers.count(m)) outliers.push_back(m);
  for (const auto& m : inlier_matches)
    if (valid(m)) shown_inliers.push_back(m);
  std::mt19937 rng(0);  // the same subset every time
  for (const auto& [lines, cap] : {std::pair{&outliers, options.max_outlier_lines},
                             std::pair{&shown_inliers, options.max_inlier_lines}}) {
    std::shuffle(lines->begin(), lines->end(), rng);
    if (lines->size() > static_cast<size_t>(cap)) lines->resize(static_cast<size_t>(cap));
  }
  const cv::Scalar kRed(60, 60, 230), kGreen(80, 220, 80);
  for (const auto& m : outliers) line(m, kRed, 1);
  for (const auto& m : shown_inliers) line(m, kGreen, 1);
  const size_t num_other = counts.num_raw - std::min(counts.num_raw, counts.num_inliers);
  auto drawn = [](size_t shown, size_t total) {
    return shown < total ? " (" + std::to_string(shown) + " drawn)" : std::string();
  };
  return WithLegend(out, {{std::to_string(counts.num_inliers) + " verified inlier matches (" +
                     TwoViewConfigName(counts.config) + ")" +
                     drawn(shown_inliers.size(), counts.num_inliers),
                 kGreen},
                {std::to_string(num_other) + " other raw matches" + drawn(outliers.size(), num_other),
                 kRed},
                {std::to_string(counts.num_keypoints1) + " and " +
                     std::to_string(counts.num_keypoints2) + " keypoints",
                 cv::Scalar(255, 255, 255)}});
}

}  // namespace hddnet
