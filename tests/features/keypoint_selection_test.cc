#include "features/keypoint_selection.h"

#include <gtest/gtest.h>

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

TEST(PointsPerLevel, ProportionalToArea) {
  // Release pyramid areas relative to the base: 2, 1, 1/2, ... (factor sqrt(2)).
  std::vector<double> areas;
  for (int l = 0; l < 7; ++l) areas.push_back(std::pow(2.0, 1 - l));
  const auto q = PointsPerLevel(2049, areas);
  EXPECT_EQ(q, (std::vector<int>{1032, 516, 258, 129, 64, 32, 16}));  // the release's numbers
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
