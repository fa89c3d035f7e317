#include "synth/homography_sequence.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "synth/texture.h"
#include "util/error.h"

namespace hddnet {
namespace synth {
namespace {

Eigen::Vector2d Apply(const Eigen::Matrix3d& H, const Eigen::Vector2d& x) {
  return (H * x.homogeneous()).hnormalized();
}

// Grey disc of radius 3r in `base`, and in `dotted` the same plus a bright disc of
// radius r: their difference is the dot alone, unbiased by the texture around it.
void PlantDot(cv::Mat* base, cv::Mat* dotted, cv::Point at, int r) {
  cv::circle(*base, at, 3 * r, cv::Scalar::all(40), cv::FILLED, cv::LINE_8);
  cv::circle(*dotted, at, 3 * r, cv::Scalar::all(40), cv::FILLED, cv::LINE_8);
  cv::circle(*dotted, at, r, cv::Scalar::all(200), cv::FILLED, cv::LINE_8);
}

cv::Mat DiffMass(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  if (diff.channels() == 3) cv::transform(diff, diff, cv::Matx13f(1, 1, 1));
  diff.convertTo(diff, CV_32F);
  return diff;
}

TEST(SynthHomography, OptionsCheckNamesTheBadOption) {
  EXPECT_NO_THROW(HomographyOptions().Check());
  HomographyOptions o;
  o.max_scale_change = 0.5;
  try {
    o.Check();
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("max_scale_change"), std::string::npos);
  }
  o = HomographyOptions();
  o.num_images = 0;
  EXPECT_THROW(MakeHomographySequence(o), Error);
}

TEST(SynthHomography, RandomHomographyScalesWithDifficulty) {
  const HomographyOptions o;
  const Eigen::Matrix3d I = RandomHomography(640, 480, 5, 0.0, o);
  EXPECT_LT((I - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  const Eigen::Matrix3d H = RandomHomography(640, 480, 5, 1.0, o);
  EXPECT_EQ(H, RandomHomography(640, 480, 5, 1.0, o));
  EXPECT_NE(H, RandomHomography(640, 480, 6, 1.0, o));
  EXPECT_DOUBLE_EQ(H(2, 2), 1.0);
  // Moderate: the image centre stays in view and corners move, but not wildly.
  const Eigen::Vector2d c = Apply(H, Eigen::Vector2d(319.5, 239.5));
  EXPECT_LT((c - Eigen::Vector2d(319.5, 239.5)).norm(), 0.07 * 800);
  double max_motion = 0;
  for (const auto& corner : {Eigen::Vector2d(0, 0), Eigen::Vector2d(639, 0),
                             Eigen::Vector2d(0, 479), Eigen::Vector2d(639, 479)}) {
    max_motion = std::max(max_motion, (Apply(H, corner) - corner).norm());
  }
  EXPECT_GT(max_motion, 5.0);
  EXPECT_LT(max_motion, 400.0);
  EXPECT_THROW(RandomHomography(640, 480, 5, 1.5, o), Error);
}

TEST(SynthHomography, WarpPerspectiveMovesAPlantedDotByH) {
  cv::Mat base = MakeTexture(240, 180, 4), dotted = base.clone();
  const cv::Point p(100, 70);
  PlantDot(&base, &dotted, p, 3);
  HomographyOptions o;
  for (uint32_t seed = 1; seed <= 5; ++seed) {
    const Eigen::Matrix3d H = RandomHomography(240, 180, seed, 1.0, o);
    const cv::Mat diff = DiffMass(WarpPerspective(dotted, H, base.size()),
                                  WarpPerspective(base, H, base.size()));
    const cv::Moments m = cv::moments(diff);
    ASSERT_GT(m.m00, 0);
    // OpenCV convention on both sides: the first pixel centre is (0, 0).
    const Eigen::Vector2d found(m.m10 / m.m00, m.m01 / m.m00);
    const Eigen::Vector2d expected = Apply(H, Eigen::Vector2d(p.x, p.y));
    EXPECT_LT((found - expected).norm(), 0.25) << "seed " << seed;
  }
  // Single channel works too, and the mask marks where the source was seen.
  cv::Mat grey, valid;
  cv::cvtColor(base, grey, cv::COLOR_BGR2GRAY);
  Eigen::Matrix3d shift = Eigen::Matrix3d::Identity();
  shift(0, 2) = 100;  // moves the content right by 100 px
  // Without supersampling an integer shift copies pixels exactly (supersampling adds a
  // half-pixel box blur, its antialiasing).
  const cv::Mat warped = WarpPerspective(grey, shift, grey.size(), 1, &valid);
  ASSERT_EQ(warped.type(), CV_8UC1);
  EXPECT_EQ(cv::countNonZero(valid(cv::Rect(0, 0, 99, 180))), 0);
  EXPECT_EQ(cv::countNonZero(valid(cv::Rect(101, 0, 139, 180))), 139 * 180);
  EXPECT_EQ(cv::norm(warped(cv::Rect(101, 0, 139, 180)), grey(cv::Rect(1, 0, 139, 180)),
                     cv::NORM_INF),
            0.0);
}

TEST(SynthHomography, SequencePlantedPointsLandAtHTimesPoint) {
  HomographyOptions o;
  o.width = 320;
  o.height = 240;
  o.num_images = 5;
  o.seed = 9;
  const int margin = 160;
  cv::Mat canvas = MakeTexture(o.width + 2 * margin, o.height + 2 * margin, 9);
  cv::Mat dotted = canvas.clone();
  const std::vector<cv::Point> points = {{60, 50}, {250, 40}, {160, 120}, {70, 190}, {260, 200}};
  for (const cv::Point& p : points) PlantDot(&canvas, &dotted, p + cv::Point(margin, margin), 3);
  const HomographySequence base = MakeHomographySequence(canvas, o);
  const HomographySequence with = MakeHomographySequence(dotted, o);
  ASSERT_EQ(base.images.size(), 5u);
  ASSERT_EQ(base.H.size(), 5u);
  EXPECT_EQ(base.H[0], Eigen::Matrix3d::Identity());
  for (size_t k = 0; k < base.images.size(); ++k) {
    EXPECT_EQ(base.H[k], with.H[k]);
    cv::Mat diff = DiffMass(with.images[k], base.images[k]);
    int found = 0;
    for (const cv::Point& p : points) {
      const Eigen::Vector2d expected = Apply(base.H[k], Eigen::Vector2d(p.x, p.y));
      const cv::Rect window(static_cast<int>(std::floor(expected.x())) - 15,
                            static_cast<int>(std::floor(expected.y())) - 15, 31, 31);
      const cv::Rect inside = window & cv::Rect(0, 0, o.width, o.height);
      if (inside == window) {  // dots near or beyond the border are not measured
        const cv::Moments m = cv::moments(diff(inside));
        ASSERT_GT(m.m00, 0) << "dot " << p << " not found in image " << k + 1;
        const Eigen::Vector2d at(inside.x + m.m10 / m.m00, inside.y + m.m01 / m.m00);
        EXPECT_LT((at - expected).norm(), 1.0) << "dot " << p << " image " << k + 1;
        EXPECT_LT((at - expected).norm(), 0.25) << "dot " << p << " image " << k + 1;
        ++found;
      }
      if (!inside.empty()) diff(inside).setTo(0);
    }
    // Every changed pixel is accounted for by a dot at its predicted place.
    EXPECT_EQ(cv::countNonZero(diff), 0) << "image " << k + 1;
    EXPECT_GE(found, 3) << "image " << k + 1;
  }
}

TEST(SynthHomography, WrittenSequenceMatchesMemoryAndOpenCVWarp) {
  namespace fs = std::filesystem;
  const std::string dir = HDDNET_TEST_TMP_DIR "/synth_homography";
  fs::remove_all(dir);
  WriteHomographySequence(dir, 320, 240, 21, 4);
  HomographyOptions o;
  o.width = 320;
  o.height = 240;
  o.seed = 21;
  o.num_images = 4;
  const HomographySequence seq = MakeHomographySequence(o);
  const cv::Mat image1 = cv::imread(dir + "/1.ppm", cv::IMREAD_COLOR);
  ASSERT_FALSE(image1.empty());
  EXPECT_EQ(cv::norm(image1, seq.images[0], cv::NORM_INF), 0.0);
  EXPECT_FALSE(fs::exists(dir + "/H_1_1"));
  EXPECT_FALSE(fs::exists(dir + "/5.ppm"));
  for (int k = 2; k <= 4; ++k) {
    const cv::Mat image = cv::imread(dir + "/" + std::to_string(k) + ".ppm", cv::IMREAD_COLOR);
    ASSERT_FALSE(image.empty());
    EXPECT_EQ(cv::norm(image, seq.images[k - 1], cv::NORM_INF), 0.0);
    const Eigen::Matrix3d H = ReadHomographyFile(dir + "/H_1_" + std::to_string(k));
    EXPECT_LT((H - seq.H[k - 1]).norm(), 1e-12 * H.norm());
    // An independent implementation (OpenCV's, same convention) warps image 1 onto image k.
    cv::Mat Hcv(3, 3, CV_64F), mask;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) Hcv.at<double>(r, c) = H(r, c);
    }
    cv::warpPerspective(cv::Mat(image1.size(), CV_8U, cv::Scalar(255)), mask, Hcv, image1.size(),
                        cv::INTER_NEAREST);
    cv::erode(mask, mask, cv::Mat(), cv::Point(-1, -1), 3);
    ASSERT_GT(cv::countNonZero(mask), 320 * 240 / 4);
    cv::Mat b;
    cv::cvtColor(image, b, cv::COLOR_BGR2GRAY);
    b.convertTo(b, CV_32F);
    // Normalised cross-correlation of OpenCV's warp of image 1 by Hcv with image k.
    const auto ncc = [&](const cv::Mat& Hcv_try) {
      cv::Mat w, a;
      cv::warpPerspective(image1, w, Hcv_try, image1.size(), cv::INTER_LINEAR);
      cv::cvtColor(w, a, cv::COLOR_BGR2GRAY);
      a.convertTo(a, CV_32F);
      cv::Scalar ma, sa, mb, sb;
      cv::meanStdDev(a, ma, sa, mask);
      cv::meanStdDev(b, mb, sb, mask);
      const cv::Mat prod = (a - ma[0]).mul(b - mb[0]);
      return cv::mean(prod, mask)[0] / (sa[0] * sb[0]);
    };
    const double exact = ncc(Hcv);
    EXPECT_GT(exact, 0.98) << "image " << k;
    // A homography off by one pixel fits clearly worse.
    for (const int row : {0, 1}) {
      cv::Mat off = Hcv.clone();
      off.row(row) += off.row(2);  // shifts the image of every point by +1 px in x or y
      EXPECT_LT(ncc(off), exact - 0.01) << "image " << k << (row ? " y" : " x");
    }
  }
}

TEST(SynthHomography, PairFromAnyImage) {
  cv::Mat grey;
  cv::cvtColor(MakeTexture(200, 160, 2), grey, cv::COLOR_BGR2GRAY);
  const HomographyPair pair = MakeHomographyPair(grey, 3, 0.8);
  ASSERT_EQ(pair.image2.type(), CV_8UC1);
  ASSERT_EQ(pair.valid2.size(), grey.size());
  EXPECT_EQ(cv::norm(pair.image1, grey, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::countNonZero(pair.valid2), 200 * 160 / 2);
  EXPECT_EQ(cv::countNonZero(pair.image2 & (pair.valid2 == 0)), 0);  // black outside
  EXPECT_LT((pair.H - RandomHomography(200, 160, 3, 0.8, HomographyOptions())).norm(), 1e-15);
  const HomographyPair again = MakeHomographyPair(grey, 3, 0.8);
  EXPECT_EQ(cv::norm(pair.image2, again.image2, cv::NORM_INF), 0.0);
}

TEST(SynthHomography, ReadHomographyFileRejectsGarbage) {
  namespace fs = std::filesystem;
  const std::string dir = HDDNET_TEST_TMP_DIR "/synth_homography_bad";
  fs::create_directories(dir);
  std::ofstream(dir + "/short") << "1 0 0\n0 1 0\n0 0\n";
  std::ofstream(dir + "/long") << "1 0 0\n0 1 0\n0 0 1\n7\n";
  for (const std::string name : {"short", "long", "missing"}) {
    try {
      ReadHomographyFile(dir + "/" + name);
      ADD_FAILURE() << "no error for " << name;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(dir + "/" + name), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace synth
}  // namespace hddnet
