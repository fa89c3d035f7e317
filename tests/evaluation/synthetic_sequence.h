#pragma once
// Generated homography sequences in HPatches layout for the evaluation tests: a
// smooth random texture as image 1, warps of it by known homographies as images 2..n.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdio>
#include <filesystem>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <vector>

#include "features/types.h"
#include "util/misc.h"

namespace hddnet::testing {

inline cv::Mat RandomTexture(int width, int height, uint32_t seed) {
  cv::Mat noise(height, width, CV_32F);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0.0, 1.0);
  cv::Mat coarse, fine, mixed;
  cv::GaussianBlur(noise, coarse, cv::Size(0, 0), 4.0);
  cv::GaussianBlur(noise, fine, cv::Size(0, 0), 1.5);
  mixed = 2.0 * coarse + fine;
  cv::Mat out;
  cv::normalize(mixed, out, 0, 255, cv::NORM_MINMAX);
  out.convertTo(out, CV_8U);
  return out;
}

inline void WriteHomography(const std::string& path, const Eigen::Matrix3d& H) {
  std::string text;
  for (int r = 0; r < 3; ++r) {
    char line[160];
    std::snprintf(line, sizeof(line), "%.17g %.17g %.17g\n", H(r, 0), H(r, 1), H(r, 2));
    text += line;
  }
  WriteFileAtomic(path, text);
}

// A mild viewpoint change: rotation, zoom, a little perspective, about the centre.
inline Eigen::Matrix3d MildHomography(int width, int height, double angle_deg, double zoom,
                                      double perspective) {
  const double a = angle_deg * 3.14159265358979 / 180.0;
  Eigen::Matrix3d T, R, P, Tb;
  T << 1, 0, -width / 2.0, 0, 1, -height / 2.0, 0, 0, 1;
  R << zoom * std::cos(a), -zoom * std::sin(a), 0, zoom * std::sin(a), zoom * std::cos(a), 0, 0, 0,
      1;
  P << 1, 0, 0, 0, 1, 0, perspective, 0, 1;
  Tb << 1, 0, width / 2.0, 0, 1, height / 2.0, 0, 0, 1;
  return Tb * P * R * T;
}

// Writes <dir>/1.<ext> (the texture), k.<ext> = warp by homographies[k-2], H_1_k.
inline void WriteSequence(const std::string& dir, const cv::Mat& image1,
                          const std::vector<Eigen::Matrix3d>& homographies,
                          const std::string& ext = ".png") {
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  // .ppm is colour only; the evaluation must read it as well as grey images.
  auto write = [&](const std::string& path, const cv::Mat& gray) {
    if (ext == ".ppm") {
      cv::Mat bgr;
      cv::cvtColor(gray, bgr, cv::COLOR_GRAY2BGR);
      cv::imwrite(path, bgr);
    } else {
      cv::imwrite(path, gray);
    }
  };
  write(dir + "/1" + ext, image1);
  for (size_t i = 0; i < homographies.size(); ++i) {
    const int k = static_cast<int>(i) + 2;
    cv::Mat H;
    cv::eigen2cv(homographies[i], H);
    cv::Mat warped;
    // OpenCV's warp uses the same pixel-centre convention as HPatches homographies.
    cv::warpPerspective(image1, warped, H, image1.size(), cv::INTER_LINEAR,
                        cv::BORDER_REFLECT);
    write(dir + "/" + std::to_string(k) + ext, warped);
    WriteHomography(dir + "/H_1_" + std::to_string(k), homographies[i]);
  }
}

inline Eigen::Vector2d Apply(const Eigen::Matrix3d& H, const Eigen::Vector2d& p) {
  return (H * p.homogeneous()).hnormalized();
}

// COLMAP-convention keypoint at OpenCV position p.
inline FeatureKeypoint ColmapKeypoint(const Eigen::Vector2d& p, float score) {
  FeatureKeypoint k;
  k.x = static_cast<float>(p.x()) + kColmapPixelOffset;
  k.y = static_cast<float>(p.y()) + kColmapPixelOffset;
  k.score = score;
  return k;
}

inline FeatureDescriptors RandomDescriptors(int n, int dim, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> normal;
  FeatureDescriptors d(n, dim);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < dim; ++j) d(i, j) = normal(rng);
    d.row(i).normalize();
  }
  return d;
}

}  // namespace hddnet::testing
