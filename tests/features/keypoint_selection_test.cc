#include "features/keypoint_selection.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/core.hpp>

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

TEST(EstimateNoiseSigma, GaussianNoiseOnARampAndCleanImages) {
  cv::Mat ramp(200, 240, CV_32FC1);
  for (int y = 0; y < ramp.rows; ++y)
    for (int x = 0; x < ramp.cols; ++x) ramp.at<float>(y, x) = 0.2f + 0.002f * x + 0.001f * y;
  // A linear ramp and a constant image have no noise.
  EXPECT_NEAR(EstimateNoiseSigma(ramp), 0.0, 1e-6);
  EXPECT_EQ(EstimateNoiseSigma(cv::Mat(50, 50, CV_32FC1, cv::Scalar(0.3))), 0.0);
  cv::RNG rng(3);
  for (const double sigma : {0.005, 0.02, 0.05}) {
    cv::Mat noise(200, 240, CV_32FC1);
    rng.fill(noise, cv::RNG::NORMAL, 0.0, sigma);
    EXPECT_NEAR(EstimateNoiseSigma(ramp + noise), sigma, 0.08 * sigma) << sigma;
    // Texture on a sixth of the image (a strong checkerboard, whose edges touch 3/4 of
    // its pixels) moves the median by less than a quarter.
    cv::Mat textured = ramp + noise;
    for (int y = 0; y < textured.rows; ++y)
      for (int x = 0; x < textured.cols / 6; ++x)
        if (((x / 4) + (y / 4)) % 2) textured.at<float>(y, x) += 0.5f;
    EXPECT_NEAR(EstimateNoiseSigma(textured), sigma, 0.25 * sigma) << sigma;
  }
  EXPECT_EQ(EstimateNoiseSigma(cv::Mat(2, 2, CV_32FC1, cv::Scalar(0.5))), 0.0);
}

// An image that is black on its left half and textured on its right, with a score map
// that has a peak in each half: the contrast floor drops the black half's.
TEST(FilterPeaks, ContrastFloorDropsPeaksOnFlatRegions) {
  cv::Mat image = cv::Mat::zeros(64, 128, CV_32FC1);
  cv::Mat right = image(cv::Rect(64, 0, 64, 64));
  cv::RNG(5).fill(right, cv::RNG::UNIFORM, 0.0, 1.0);
  cv::Mat score(64, 128, CV_32FC1);
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 128; ++x) {
      const double d1 = std::hypot(x - 30, y - 30), d2 = std::hypot(x - 96, y - 30);
      score.at<float>(y, x) = static_cast<float>(std::exp(-d1 * d1 / 8) + std::exp(-d2 * d2 / 8));
    }
  const std::vector<ScorePeak> all{{30, 30, 1.f}, {96, 30, 1.f}};
  PeakFilterOptions o;
  o.window = 15;
  std::vector<ScorePeak> p = all;
  // All tests off: nothing removed.
  PeakFilterCounts c = FilterPeaks(image, score, 0.0, o, &p);
  EXPECT_EQ(p.size(), 2u);
  o.min_contrast = 0.01;
  c = FilterPeaks(image, score, 0.0, o, &p);
  ASSERT_EQ(p.size(), 1u);
  EXPECT_EQ(p[0].x, 96);
  EXPECT_EQ(c.low_contrast, 1);
  // The noise-relative floor: uniform noise in [0, 1] has a std of 0.29, so a floor of
  // 10 x a noise sigma of 0.05 (0.5) removes the textured peak too.
  p = all;
  o.min_contrast = 0;
  o.min_contrast_noise_ratio = 10;
  c = FilterPeaks(image, score, 0.05, o, &p);
  EXPECT_TRUE(p.empty());
  EXPECT_EQ(c.low_contrast, 2);
  p = all;
  o.min_contrast_noise_ratio = 2;
  FilterPeaks(image, score, 0.05, o, &p);
  EXPECT_EQ(p.size(), 1u);
}

// SIFT's edge test on the score: a round blob passes, a ridge (the score along an edge)
// and a plateau fail, an elongated blob passes up to its curvature ratio.
TEST(FilterPeaks, EdgeTestDropsRidgesAndPlateaus) {
  auto make = [](double ax, double ay) {
    cv::Mat s(41, 41, CV_32FC1);
    for (int y = 0; y < 41; ++y)
      for (int x = 0; x < 41; ++x)
        s.at<float>(y, x) = static_cast<float>(10 - ax * (x - 20) * (x - 20) - ay * (y - 20) * (y - 20));
    return s;
  };
  const cv::Mat image = [] {
    cv::Mat m(41, 41, CV_32FC1);
    cv::RNG(1).fill(m, cv::RNG::UNIFORM, 0.0, 1.0);
    return m;
  }();
  PeakFilterOptions o;
  o.edge_ratio = 10;
  auto kept = [&](const cv::Mat& score) {
    std::vector<ScorePeak> p{{20, 20, 10.f}};
    FilterPeaks(image, score, 0.0, o, &p);
    return p.size() == 1;
  };
  EXPECT_TRUE(kept(make(1, 1)));
  EXPECT_TRUE(kept(make(1, 0.2)));     // curvature ratio 5 < 10
  EXPECT_FALSE(kept(make(1, 0.05)));   // ratio 20
  EXPECT_FALSE(kept(make(1, 0)));      // a ridge
  EXPECT_FALSE(kept(cv::Mat(41, 41, CV_32FC1, cv::Scalar(3.f))));  // a plateau
  EXPECT_FALSE(kept(make(-1, -1)));    // a minimum
  o.edge_ratio = 30;
  EXPECT_TRUE(kept(make(1, 0.05)));
  o.edge_ratio = 0.5;
  EXPECT_THROW(o.Check(), Error);
}

TEST(ContentRect, PeelsDarkEdgeBandsOnly) {
  cv::Mat image(100, 160, CV_32FC1);
  cv::RNG(2).fill(image, cv::RNG::UNIFORM, 0.2, 1.0);
  EXPECT_EQ(ContentRect(image, 0.07f), cv::Rect(0, 0, 160, 100));
  // A letterbox (12 rows top, 10 bottom) and a 20-column frame on the left, with video
  // black (16 of 255) and a dark pixel inside the content that must not matter.
  image.rowRange(0, 12).setTo(16.0 / 255);
  image.rowRange(90, 100).setTo(0);
  image.colRange(0, 20).setTo(0);
  image.at<float>(50, 80) = 0;
  EXPECT_EQ(ContentRect(image, 0.07f), cv::Rect(20, 12, 140, 78));
  // A band of one pixel is ignored (min_band 2), one bright pixel in a band ends it there.
  cv::Mat thin(100, 160, CV_32FC1);
  cv::RNG(3).fill(thin, cv::RNG::UNIFORM, 0.2, 1.0);
  thin.row(0).setTo(0);
  thin.colRange(150, 160).setTo(0);
  thin.at<float>(40, 155) = 0.5f;
  EXPECT_EQ(ContentRect(thin, 0.07f), cv::Rect(0, 0, 156, 100));
  EXPECT_TRUE(ContentRect(cv::Mat::zeros(30, 30, CV_32FC1), 0.07f).empty());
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
