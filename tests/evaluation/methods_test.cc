#include "evaluation/methods.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "evaluation/homography_eval.h"
#include "evaluation/hpatches.h"
#include "synthetic_sequence.h"
#include "util/error.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;
const std::string kTmp = HDDNET_TEST_TMP_DIR "/methods";

// A two-image sequence with a mild homography, on disk.
HomographySequence MildSequence(const std::string& name, int width, int height) {
  const std::string dir = kTmp + "/" + name;
  const Eigen::Matrix3d H = testing::MildHomography(width, height, 12, 1.1, 1e-4);
  testing::WriteSequence(dir, testing::RandomTexture(width, height, 31), {H}, ".png");
  HomographyDatasetOptions options;
  options.num_images = 2;
  return ReadHomographySequence(dir, options);
}

void ExpectUnitRows(const FeatureDescriptors& d) {
  for (Eigen::Index r = 0; r < d.rows(); ++r) {
    ASSERT_NEAR(d.row(r).norm(), 1.0, 1e-5) << "row " << r;
  }
}

// Features of the sequence by `method`, scored on its homography.
PairMetrics Score(LocalFeatureMethod& method, const HomographySequence& seq, int budget,
                  std::vector<FeatureKeypoints>* k, std::vector<FeatureDescriptors>* d) {
  method.ExtractBatch(seq.image_paths, budget, k, d);
  ImageFeatures f1, f2;
  f1.width = seq.widths[0];
  f1.height = seq.heights[0];
  f2.width = seq.widths[1];
  f2.height = seq.heights[1];
  f1.keypoints = (*k)[0];
  f1.descriptors = (*d)[0];
  f2.keypoints = (*k)[1];
  f2.descriptors = (*d)[1];
  return EvaluatePair(seq.homographies[1], f1, f2, budget, HomographyEvalOptions());
}

TEST(Methods, Uint8DescriptorsAreNormalised) {
  const std::vector<uint8_t> data = {3, 4, 0, 0, 0, 0, 0, 255, 0};
  const FeatureDescriptors d = NormalizeUint8Descriptors(data, 3, 3);
  EXPECT_FLOAT_EQ(d(0, 0), 0.6f);
  EXPECT_FLOAT_EQ(d(0, 1), 0.8f);
  EXPECT_EQ(d.row(1).norm(), 0.0f);  // a zero row stays zero (no NaN)
  EXPECT_FLOAT_EQ(d(2, 1), 1.0f);
  EXPECT_THROW(NormalizeUint8Descriptors(data, 2, 3), Error);
}

// A bright Gaussian blob centred on OpenCV pixel (40, 28): SIFT's strongest keypoint
// must come out at its centre in COLMAP's convention, (40.5, 28.5). OpenCV's SIFT
// maps its up-sampled first octave back with x/2 rather than (x+0.5)/2-0.5, a
// quarter-pixel bias of its own, hence the 0.3 px tolerance.
TEST(Methods, OpenCvSiftKeypointsAreInColmapConvention) {
  cv::Mat img(64, 80, CV_32F, cv::Scalar(0));
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x)
      img.at<float>(y, x) = 200.0f * std::exp(-((x - 40) * (x - 40) + (y - 28) * (y - 28)) / 18.0f);
  fs::create_directories(kTmp);
  cv::Mat img8;
  img.convertTo(img8, CV_8U);
  cv::imwrite(kTmp + "/blob.png", img8);
  auto method = CreateOpenCvSiftMethod(OpenCvSiftOptions());
  FeatureKeypoints k;
  FeatureDescriptors d;
  method->Extract(kTmp + "/blob.png", 10, &k, &d);
  ASSERT_FALSE(k.empty());
  EXPECT_NEAR(k[0].x, 40.5, 0.3);
  EXPECT_NEAR(k[0].y, 28.5, 0.3);
}

TEST(Methods, OpenCvSiftMatchesAMildHomography) {
  const HomographySequence seq = MildSequence("opencv", 320, 240);
  for (bool root : {false, true}) {
    OpenCvSiftOptions options;
    options.root_sift = root;
    auto method = CreateOpenCvSiftMethod(options);
    EXPECT_EQ(method->name(), "opencv_sift");
    std::vector<FeatureKeypoints> k;
    std::vector<FeatureDescriptors> d;
    const PairMetrics m = Score(*method, seq, 300, &k, &d);
    ASSERT_EQ(k.size(), 2u);
    EXPECT_GT(k[0].size(), 100u);
    EXPECT_LE(k[0].size(), 310u);
    EXPECT_EQ(static_cast<size_t>(d[0].rows()), k[0].size());
    ExpectUnitRows(d[0]);
    for (size_t i = 1; i < k[0].size(); ++i) EXPECT_GE(k[0][i - 1].score, k[0][i].score);
    EXPECT_GT(m.mma[4], 0.6) << "root_sift " << root;  // MMA@5px
    EXPECT_GT(m.repeatability, 0.3) << "root_sift " << root;
  }
  auto method = CreateOpenCvSiftMethod(OpenCvSiftOptions());
  FeatureKeypoints k;
  FeatureDescriptors d;
  EXPECT_THROW(method->Extract(kTmp + "/absent.png", 10, &k, &d), Error);
}

TEST(Methods, ColmapSiftThroughTheColmapBinary) {
  const std::string colmap = COLMAP_EXECUTABLE;
  if (colmap.empty() || !fs::exists(colmap)) GTEST_SKIP() << "colmap executable not found";
  const HomographySequence seq = MildSequence("colmap", 320, 240);
  ColmapSiftOptions options;
  options.colmap_executable = colmap;
  options.work_dir = kTmp + "/colmap_work";
  options.num_threads = 2;
  auto method = CreateColmapSiftMethod(options);
  EXPECT_EQ(method->name(), "colmap_sift");
  std::vector<FeatureKeypoints> k;
  std::vector<FeatureDescriptors> d;
  const PairMetrics m = Score(*method, seq, 150, &k, &d);
  ASSERT_EQ(k.size(), 2u);
  // COLMAP keeps whole DoG levels: at least the budget when the image has that many.
  EXPECT_GE(k[0].size(), 150u);
  EXPECT_EQ(m.num_keypoints1, 150);
  EXPECT_EQ(m.num_returned1, static_cast<int>(k[0].size()));
  EXPECT_EQ(d[0].cols(), 128);
  EXPECT_EQ(static_cast<size_t>(d[0].rows()), k[0].size());
  ExpectUnitRows(d[0]);
  for (const auto& kp : k[0]) {
    EXPECT_EQ(kp.score, kp.scale);
    EXPECT_GT(kp.x, 0);
    EXPECT_LT(kp.x, 320);
  }
  EXPECT_GT(m.mma[4], 0.6);
  // The temporary folders are gone afterwards.
  EXPECT_TRUE(!fs::exists(options.work_dir) || fs::is_empty(options.work_dir));

  // A failing COLMAP is an Error with its log.
  options.colmap_executable = "false";
  auto failing = CreateColmapSiftMethod(options);
  EXPECT_THROW(failing->ExtractBatch(seq.image_paths, 100, &k, &d), Error);
}

TEST(Methods, HDDNetMethodAvailability) {
  if (!HaveHDDNetMethod()) {
    try {
      CreateHDDNetMethod(HDDNetMethodOptions());
      FAIL() << "expected an Error";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("hddnet"), std::string::npos);
    }
    return;
  }
  HDDNetMethodOptions options;
  options.extraction.model_path = kTmp + "/no_such_model.hddnet";
  EXPECT_THROW(CreateHDDNetMethod(options), Error);
}

}  // namespace
}  // namespace hddnet
