#include "features/keypoint_selection.h"

#include <gtest/gtest.h>

#include <cmath>

namespace hddnet {
namespace {

TEST(FindLocalMaxima, PlantedMaximaBorderAndSuppression) {
  cv::Mat s = cv::Mat::zeros(100, 120, CV_32FC1);
  s.at<float>(50, 60) = 5.f;  // kept
  s.at<float>(54, 66) = 4.f;  // within 7 px of a stronger one: suppressed
  s.at<float>(50, 80) = 3.f;  // 20 px away: kept
  s.at<float>(5, 60) = 9.f;   // inside the 15-px border: dropped
  s.at<float>(80, 20) = 2.f;  // 10 px apart: outside each other's 7-px reach
  s.at<float>(80, 30) = 2.f;
  s.at<float>(20, 100) = 1.f;  // tie pair 3 px apart: both equal the max (ties kept)
  s.at<float>(20, 103) = 1.f;
  const auto p = FindLocalMaxima(s, 15, 15);
  ASSERT_EQ(p.size(), 6u);
  EXPECT_EQ(p[0].x, 60);
  EXPECT_EQ(p[0].y, 50);
  EXPECT_EQ(p[1].x, 80);
  EXPECT_FLOAT_EQ(p[1].score, 3.f);
  // Sorted by score, ties in raster order.
  EXPECT_EQ(p[2].x, 20);
  EXPECT_EQ(p[3].x, 30);
  EXPECT_EQ(p[4].x, 100);
  EXPECT_EQ(p[5].x, 103);
  // A 5x5 window no longer reaches from (50, 60) to (54, 66).
  EXPECT_EQ(FindLocalMaxima(s, 5, 15).size(), 7u);
}

TEST(FindLocalMaxima, ZeroMapHasNoPeaks) {
  EXPECT_TRUE(FindLocalMaxima(cv::Mat::zeros(50, 50, CV_32FC1), 15, 0).empty());
}

// Score map of a function around a sub-pixel centre, with the peak's pixel found by NMS.
ScorePeak PeakOf(const cv::Mat& s) {
  const auto p = FindLocalMaxima(s, 3, 1);
  EXPECT_FALSE(p.empty());
  return p.empty() ? ScorePeak{} : p[0];
}

TEST(RefinePeaks, RecoversThePeakOfAnAnisotropicQuadratic) {
  // Rotated (cross-term) paraboloid, peak at (30.3, 20.7): the fit is exact.
  const double cx = 30.3, cy = 20.7;
  cv::Mat s(40, 50, CV_32FC1);
  for (int y = 0; y < s.rows; ++y)
    for (int x = 0; x < s.cols; ++x) {
      const double u = x - cx, v = y - cy;
      s.at<float>(y, x) = static_cast<float>(1000 - 3 * u * u - 1 * v * v - 1.5 * u * v);
    }
  std::vector<ScorePeak> p{PeakOf(s)};
  ASSERT_EQ(p[0].x, 30);
  ASSERT_EQ(p[0].y, 21);
  RefinePeaks(s, &p);
  EXPECT_NEAR(p[0].x + p[0].dx, cx, 1e-3);
  EXPECT_NEAR(p[0].y + p[0].dy, cy, 1e-3);
}

TEST(RefinePeaks, GaussianBlobWithinATenthOfAPixel) {
  for (double cx : {10.0, 10.25, 10.49, 9.6}) {
    const double cy = 12.0 + (cx - 10.0) * 0.5;
    cv::Mat s(25, 25, CV_32FC1);
    for (int y = 0; y < s.rows; ++y)
      for (int x = 0; x < s.cols; ++x)
        s.at<float>(y, x) = static_cast<float>(
            std::exp(-((x - cx) * (x - cx) + (y - cy) * (y - cy)) / (2 * 1.5 * 1.5)));
    std::vector<ScorePeak> p{PeakOf(s)};
    RefinePeaks(s, &p);
    EXPECT_NEAR(p[0].x + p[0].dx, cx, 0.1) << cx;
    EXPECT_NEAR(p[0].y + p[0].dy, cy, 0.1) << cx;
    EXPECT_LE(std::abs(p[0].dx), 0.5f);
    EXPECT_LE(std::abs(p[0].dy), 0.5f);
  }
}

TEST(RefinePeaks, FlatRidgeAndEdgePeaksStayPut) {
  // Plateau: no strict maximum of the fit.
  cv::Mat flat(20, 20, CV_32FC1, cv::Scalar(1.f));
  std::vector<ScorePeak> p{{10, 10, 1.f, 0.3f, 0.3f}};
  RefinePeaks(flat, &p);
  EXPECT_EQ(p[0].dx, 0.f);
  EXPECT_EQ(p[0].dy, 0.f);
  // Ridge along x: curvature in y only, so the fit has no unique maximum.
  cv::Mat ridge(20, 20, CV_32FC1);
  for (int y = 0; y < 20; ++y)
    for (int x = 0; x < 20; ++x) ridge.at<float>(y, x) = static_cast<float>(10 - (y - 10.2) * (y - 10.2));
  p = {{10, 10, 1.f}};
  RefinePeaks(ridge, &p);
  EXPECT_EQ(p[0].dx, 0.f);
  EXPECT_EQ(p[0].dy, 0.f);
  // A peak on the edge has no 3x3 neighbourhood.
  cv::Mat edge = cv::Mat::zeros(20, 20, CV_32FC1);
  edge.at<float>(0, 5) = 1.f;
  edge.at<float>(0, 6) = 0.5f;
  p = {{5, 0, 1.f}};
  RefinePeaks(edge, &p);
  EXPECT_EQ(p[0].dx, 0.f);
}

TEST(PointsPerLevel, ProportionalToArea) {
  // Release pyramid areas relative to the base: 2, 1, 1/2, ... (factor sqrt(2)).
  std::vector<double> areas;
  for (int l = 0; l < 7; ++l) areas.push_back(std::pow(2.0, 1 - l));
  const auto q = PointsPerLevel(2049, areas);
  EXPECT_EQ(q, (std::vector<int>{1032, 516, 258, 129, 64, 32, 16}));  // the release's numbers
}

TEST(PointsPerLevel, ExponentShiftsTheBudgetToCoarseLevels) {
  std::vector<double> areas;
  for (int l = 0; l < 6; ++l) areas.push_back(std::pow(2.0, -l));
  EXPECT_EQ(PointsPerLevel(600, areas, 0.0), (std::vector<int>{100, 100, 100, 100, 100, 100}));
  // Exponent 0.5: weights 2^(-l/2), sum 2.988 -> floor(2048 w_l / sum).
  const auto q = PointsPerLevel(2048, areas, 0.5);
  EXPECT_EQ(q, (std::vector<int>{685, 484, 342, 242, 171, 121}));
  EXPECT_EQ(PointsPerLevel(2048, areas, 1.0), PointsPerLevel(2048, areas));
  EXPECT_EQ(PointsPerLevel(10, {0.0, 1.0}, 0.0), (std::vector<int>{0, 10}));  // empty level
}

TEST(TakePerLevel, DeficitCarriesForward) {
  // Level 0 has only 3 candidates of its 10: the 7 missing go to level 1, whose 20
  // candidates cover 5 + 7; level 2 gets its own 2.
  EXPECT_EQ(TakePerLevel({3, 20, 10}, {10, 5, 2}), (std::vector<int>{3, 12, 2}));
  // Nothing is invented where candidates run out.
  EXPECT_EQ(TakePerLevel({0, 1, 0}, {4, 4, 4}), (std::vector<int>{0, 1, 0}));
}

}  // namespace
}  // namespace hddnet
