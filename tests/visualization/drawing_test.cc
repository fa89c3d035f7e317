#include "visualization/drawing.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "testing/run_command.h"
#include "util/error.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

// Blue-green-red channel sums around a point of the picture.
cv::Vec3d Around(const cv::Mat& picture, int x, int y, int r = 1) {
  cv::Vec3d sum(0, 0, 0);
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      const cv::Vec3b p = picture.at<cv::Vec3b>(y + dy, x + dx);
      for (int c = 0; c < 3; ++c) sum[c] += p[c];
    }
  return sum;
}

TEST(Drawing, MatchesSideBySideInlierGreenOutlierRedLegendAbove) {
  const cv::Mat a(100, 120, CV_8UC1, cv::Scalar(40)), b(80, 100, CV_8UC3, cv::Scalar(40, 40, 40));
  // COLMAP pixel convention: the centre of array pixel (u, v) is (u + 0.5, v + 0.5).
  FeatureKeypoints k1 = {{10.5f, 20.5f, 1, 0}, {10.5f, 70.5f, 1, 0}};
  FeatureKeypoints k2 = {{90.5f, 20.5f, 1, 0}, {90.5f, 70.5f, 1, 0}};
  const FeatureMatches raw = {{0, 0}, {1, 1}, {5, 0}};  // an out-of-range match is skipped
  const FeatureMatches inliers = {{0, 0}};
  PairCounts counts{2, 2, 3, 1, kTwoViewCalibrated};
  DrawingOptions o;
  const cv::Mat pic = DrawMatches(a, k1, b, k2, raw, inliers, counts, o);
  ASSERT_EQ(pic.type(), CV_8UC3);
  EXPECT_EQ(pic.cols, 220);
  const int band = pic.rows - 100;  // the legend sits above the images, not over them
  EXPECT_GT(band, 10);
  // Halfway along the inlier (y = 20) and the outlier (y = 70).
  const cv::Vec3d inlier = Around(pic, 110, band + 20), outlier = Around(pic, 110, band + 70);
  EXPECT_GT(inlier[1], inlier[2] + 100) << inlier;   // green
  EXPECT_GT(outlier[2], outlier[1] + 100) << outlier;  // red
  // Far from any line the image is its dimmed self.
  const cv::Vec3b plain = pic.at<cv::Vec3b>(band + 45, 60);
  EXPECT_EQ(plain, cv::Vec3b(24, 24, 24));
}

TEST(Drawing, KeypointCirclesScaleAndDownscaledPictures) {
  const cv::Mat image(400, 400, CV_16UC1, cv::Scalar(0));
  const FeatureKeypoints k = {{200.5f, 200.5f, 5, 0}};  // radius 4 * 5 = 20 px
  DrawingOptions o;
  cv::Mat pic = DrawKeypoints(image, k, o);
  int band = pic.rows - 400;
  EXPECT_GT(cv::norm(Around(pic, 220, band + 200)), 0);  // on the circle
  EXPECT_EQ(cv::norm(Around(pic, 210, band + 200)), 0);  // inside it
  o.max_size = 200;  // downscaled: the circle shrinks with the picture
  pic = DrawKeypoints(image, k, o);
  band = pic.rows - 200;
  EXPECT_EQ(pic.cols, 200);
  EXPECT_GT(cv::norm(Around(pic, 110, band + 100)), 0);
  o.max_size = 10;
  EXPECT_THROW(DrawKeypoints(image, k, o), Error);
}

TEST(DrawCommands, MissingDatabaseIsNotCreated) {
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "draw_commands";
  fs::create_directories(dir);
  const auto r = testing::RunHddnetColmap("draw_matches --database_path " + (dir / "none.db").string() +
                                          " --image_path " + dir.string() + " --output_path " +
                                          (dir / "x.png").string() +
                                          " --image_name1 a.jpg --image_name2 b.jpg");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("none.db' does not exist"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir / "none.db"));
}

}  // namespace
}  // namespace hddnet
