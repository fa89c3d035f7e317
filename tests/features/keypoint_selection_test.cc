#include "features/keypoint_selection.h"

#include <gtest/gtest.h>

#include <cmath>

#include "util/error.h"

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

// M-SIP's index-proposal weights exp(S / S_peak) - 1: a left neighbour at half the peak
// and nothing else pulls the peak by -(e^0.5 - 1) / (e^0.5 - 1 + e - 1) pixels.
TEST(RefinePeaksSoftArgmax, UsesTheIndexProposalWeights) {
  cv::Mat s = cv::Mat::zeros(20, 20, CV_32FC1);
  s.at<float>(10, 10) = 2.f;
  s.at<float>(10, 9) = 1.f;
  std::vector<ScorePeak> p{{10, 10, 2.f}};
  RefinePeaksSoftArgmax(s, 5, &p);
  const double a = std::exp(0.5) - 1, b = std::exp(1.0) - 1;
  EXPECT_NEAR(p[0].dx, -a / (a + b), 1e-6);
  EXPECT_EQ(p[0].dy, 0.f);
  // On the map's edge the window is cut, not read outside.
  s = cv::Mat::zeros(20, 20, CV_32FC1);
  s.at<float>(0, 0) = 1.f;
  s.at<float>(1, 0) = 1.f;
  p = {{0, 0, 1.f}};
  RefinePeaksSoftArgmax(s, 5, &p);
  EXPECT_NEAR(p[0].dy, 0.5, 1e-6);
  EXPECT_EQ(p[0].dx, 0.f);
  EXPECT_THROW(RefinePeaksSoftArgmax(s, 4, &p), Error);
}

TEST(RefinePeaksSoftArgmax, GaussianBlobMovesTowardItsCentre) {
  for (double cx : {10.0, 10.3, 9.6}) {
    cv::Mat s(25, 25, CV_32FC1);
    for (int y = 0; y < s.rows; ++y)
      for (int x = 0; x < s.cols; ++x)
        s.at<float>(y, x) = static_cast<float>(
            std::exp(-((x - cx) * (x - cx) + (y - 12.0) * (y - 12.0)) / (2 * 1.5 * 1.5)));
    std::vector<ScorePeak> p{PeakOf(s)};
    RefinePeaksSoftArgmax(s, 5, &p);
    EXPECT_NEAR(p[0].x + p[0].dx, cx, 0.25) << cx;
    EXPECT_NEAR(p[0].y + p[0].dy, 12.0, 1e-5) << cx;
    if (cx != 10.0) {
      EXPECT_GT(p[0].dx * (cx - p[0].x), 0) << cx;
    }
  }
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

// Peaks far apart: n points spaced 100 px along row y.
std::vector<cv::Point2f> Row(int n, float y) {
  std::vector<cv::Point2f> p;
  for (int i = 0; i < n; ++i) p.emplace_back(100.f * i, y);
  return p;
}

std::vector<size_t> Sizes(const std::vector<std::vector<int>>& keep) {
  std::vector<size_t> n;
  for (const auto& k : keep) n.push_back(k.size());
  return n;
}

TEST(SelectPerLevel, DeficitCarriesForward) {
  // Level 0 has only 3 candidates of its 10: the 7 missing go to level 1, whose 20
  // candidates cover 5 + 7; level 2 gets its own 2.
  const auto keep = SelectPerLevel({Row(3, 0), Row(20, 1000), Row(10, 2000)}, {10, 5, 2}, 0);
  EXPECT_EQ(Sizes(keep), (std::vector<size_t>{3, 12, 2}));
  EXPECT_EQ(keep[2], (std::vector<int>{0, 1}));  // the strongest first
  // Nothing is invented where candidates run out.
  EXPECT_EQ(Sizes(SelectPerLevel({{}, Row(1, 0), {}}, {4, 4, 4}, 0)),
            (std::vector<size_t>{0, 1, 0}));
}

TEST(SelectPerLevel, SkipsPeaksNearOnesKeptOnFinerLevels) {
  const std::vector<cv::Point2f> fine = {{10, 10}, {50, 10}};
  // Coarse: a copy of the first fine peak 1.5 px off, one exactly 2 px from the second
  // (not within radius 2), and two far away.
  const std::vector<cv::Point2f> coarse = {{11.5f, 10}, {52, 10}, {200, 200}, {300, 300}};
  EXPECT_EQ(SelectPerLevel({fine, coarse}, {2, 2}, 0)[1], (std::vector<int>{0, 1}));
  const auto keep = SelectPerLevel({fine, coarse}, {2, 2}, 2.0);
  EXPECT_EQ(keep[0], (std::vector<int>{0, 1}));
  EXPECT_EQ(keep[1], (std::vector<int>{1, 2}));  // the copy passed over, the next taken
  // With a larger radius both near peaks go, and the level's budget is still met.
  EXPECT_EQ(SelectPerLevel({fine, coarse}, {2, 2}, 3.0)[1], (std::vector<int>{2, 3}));
  // A passed-over peak's share carries on when the level runs out of peaks.
  const auto short_level = SelectPerLevel({fine, {{10, 11}}, Row(3, 500)}, {2, 1, 1}, 2.0);
  EXPECT_EQ(Sizes(short_level), (std::vector<size_t>{2, 0, 2}));
}

TEST(SelectPerLevel, WhatTheLastLevelCannotFillGoesBackToTheLevels) {
  // The coarse level's two peaks are copies of the fine level's first two: its quota
  // returns to the fine level, which has peaks to spare.
  const std::vector<std::vector<cv::Point2f>> levels = {Row(5, 0), {{0, 1}, {100, 1}}};
  const auto keep = SelectPerLevel(levels, {2, 2}, 2.0);
  EXPECT_EQ(keep[0], (std::vector<int>{0, 1, 2, 3}));
  EXPECT_TRUE(keep[1].empty());
  // Without the radius the release's selection: nothing to pass over.
  EXPECT_EQ(SelectPerLevel(levels, {2, 2}, 0)[1], (std::vector<int>{0, 1}));
  // Where distinct peaks run out, copies fill the rest: as many keypoints as without
  // the radius, the strongest copy first.
  const auto few = SelectPerLevel({Row(3, 0), {{0, 1}, {100, 1}}}, {2, 2}, 2.0);
  EXPECT_EQ(few[0], (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(few[1], (std::vector<int>{0}));
  EXPECT_EQ(Sizes(SelectPerLevel({Row(3, 0), {{0, 1}, {100, 1}}}, {2, 2}, 0)),
            (std::vector<size_t>{2, 2}));
  // A refilled peak still keeps its distance from other levels' kept peaks.
  const auto spaced = SelectPerLevel({{{0, 0}, {300, 0}, {400, 0}}, {{0, 1}, {301, 1}, {500, 0}}},
                                     {1, 3}, 2.0);
  EXPECT_EQ(spaced[0], (std::vector<int>{0, 2}));  // (300, 0) is held by level 1's (301, 1)
  EXPECT_EQ(spaced[1], (std::vector<int>{1, 2}));
}

TEST(SelectPerLevel, PeaksOfOneLevelDoNotSuppressEachOther) {
  // Within a level, NMS has spaced the peaks already; the radius is across levels only.
  const std::vector<cv::Point2f> level = {{0, 0}, {1, 0}, {0, 1}};
  EXPECT_EQ(SelectPerLevel({level}, {3}, 5.0)[0], (std::vector<int>{0, 1, 2}));
  // Across levels, the radius reaches over cell borders in every direction.
  for (const cv::Point2f& d : {cv::Point2f(-4.9f, 0), cv::Point2f(0, 4.9f),
                               cv::Point2f(3.4f, -3.4f), cv::Point2f(-3.4f, -3.4f)}) {
    const cv::Point2f p(20.1f, 19.9f);
    EXPECT_EQ(SelectPerLevel({{p}, {p + d, {500, 500}}}, {1, 1}, 5.0)[1], (std::vector<int>{1}))
        << d;
  }
  EXPECT_THROW(SelectPerLevel({{}}, {1, 1}, 1.0), Error);
  EXPECT_THROW(SelectPerLevel({{}}, {1}, -1.0), Error);
}

}  // namespace
}  // namespace hddnet
