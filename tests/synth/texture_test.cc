#include "synth/texture.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "util/error.h"

namespace hddnet {
namespace synth {
namespace {

double MaxAbsDiff(const cv::Mat& a, const cv::Mat& b) {
  return cv::norm(a, b, cv::NORM_INF);
}

cv::Mat Grey(const cv::Mat& bgr) {
  cv::Mat g;
  cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
  return g;
}

TEST(SynthTexture, DeterministicPerSeed) {
  const cv::Mat a = MakeTexture(200, 150, 11);
  const cv::Mat b = MakeTexture(200, 150, 11);
  const cv::Mat c = MakeTexture(200, 150, 12);
  ASSERT_EQ(a.type(), CV_8UC3);
  ASSERT_EQ(a.size(), cv::Size(200, 150));
  EXPECT_EQ(MaxAbsDiff(a, b), 0.0);
  cv::Mat diff;
  cv::absdiff(Grey(a), Grey(c), diff);
  // Different seeds: different content nearly everywhere, not a shifted copy.
  EXPECT_GT(cv::mean(diff)[0], 20.0);
}

TEST(SynthTexture, HasManyCornersAndContrast) {
  const cv::Mat grey = Grey(MakeTexture(640, 480, 3));
  std::vector<cv::Point2f> corners;
  cv::goodFeaturesToTrack(grey, corners, 5000, 0.01, 5);
  EXPECT_GT(corners.size(), 200u);
  cv::Scalar mean, stddev;
  cv::meanStdDev(grey, mean, stddev);
  EXPECT_GT(stddev[0], 25.0);
  // No large flat (saturated or constant) areas: nearly every 16x16 block has texture.
  int flat = 0, blocks = 0;
  for (int y = 0; y + 16 <= grey.rows; y += 16) {
    for (int x = 0; x + 16 <= grey.cols; x += 16) {
      cv::meanStdDev(grey(cv::Rect(x, y, 16, 16)), mean, stddev);
      flat += stddev[0] < 1.0;
      ++blocks;
    }
  }
  EXPECT_LT(flat, blocks / 50);
}

TEST(SynthTexture, NotRepetitive) {
  // Periodic content would correlate with a shifted copy of itself; natural-looking
  // texture decorrelates beyond a few tens of pixels.
  cv::Mat grey;
  Grey(MakeTexture(400, 300, 5)).convertTo(grey, CV_32F);
  for (const int shift : {24, 48, 96, 160}) {
    for (const bool horizontal : {true, false}) {
      const int w = horizontal ? grey.cols - shift : grey.cols;
      const int h = horizontal ? grey.rows : grey.rows - shift;
      const cv::Mat a = grey(cv::Rect(0, 0, w, h));
      const cv::Mat b = grey(cv::Rect(horizontal ? shift : 0, horizontal ? 0 : shift, w, h));
      cv::Mat ncc;
      cv::matchTemplate(a, b, ncc, cv::TM_CCOEFF_NORMED);
      EXPECT_LT(ncc.at<float>(0, 0), 0.5) << "shift " << shift << (horizontal ? " x" : " y");
    }
  }
}

TEST(SynthTexture, TinyAndBadSizes) {
  EXPECT_EQ(MakeTexture(1, 1, 0).size(), cv::Size(1, 1));
  EXPECT_EQ(MakeTexture(16, 5, 0).size(), cv::Size(16, 5));
  EXPECT_THROW(MakeTexture(0, 10, 1), Error);
  EXPECT_THROW(MakeTexture(10, -1, 1), Error);
  EXPECT_THROW(ValueNoise(10, 10, 1, 0, 4, 1), Error);
}

TEST(SynthTexture, ValueNoiseIsSmoothAndBounded) {
  const cv::Mat n = ValueNoise(128, 96, 9, 8, 32, 1.0);
  ASSERT_EQ(n.type(), CV_32FC3);
  double lo, hi;
  cv::minMaxLoc(n.reshape(1), &lo, &hi);
  EXPECT_GE(lo, -1.0);
  EXPECT_LE(hi, 1.0);
  EXPECT_GT(hi - lo, 0.3);
  // Finest lattice 8 px: neighbouring pixels differ by much less than the range.
  cv::Mat dx;
  cv::absdiff(n(cv::Rect(1, 0, 127, 96)), n(cv::Rect(0, 0, 127, 96)), dx);
  double max_step;
  cv::minMaxLoc(dx.reshape(1), nullptr, &max_step);
  EXPECT_LT(max_step, 0.25 * (hi - lo));
}

}  // namespace
}  // namespace synth
}  // namespace hddnet
