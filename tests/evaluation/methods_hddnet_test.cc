// The `hddnet` evaluation method over the library's FeatureExtractor, with the
// test blob-detector model (random descriptor: NOT a trained model).
#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "evaluation/methods.h"
#include "testing/blob_model.h"
#include "util/error.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;
const std::string kTmp = HDDNET_TEST_TMP_DIR "/methods_hddnet";

std::string ModelPath() {
  static const std::string path = [] {
    fs::create_directories(kTmp);
    const std::string p = kTmp + "/blob.hddnet";
    testing::WriteBlobDetectorModel(p);
    return p;
  }();
  return path;
}

// Dark 128x96 image with bright blobs centred on OpenCV pixels.
std::string BlobImage() {
  cv::Mat img(96, 128, CV_8UC1, cv::Scalar(20));
  const cv::Point blobs[] = {{40, 30}, {90, 60}, {30, 70}};
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x)
      for (const auto& b : blobs) {
        const double d2 = (x - b.x) * (x - b.x) + (y - b.y) * (y - b.y);
        img.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(img.at<uint8_t>(y, x) +
                                                           200 * std::exp(-d2 / (2 * 9.0)));
      }
  const std::string path = kTmp + "/blobs.png";
  cv::imwrite(path, img);
  return path;
}

// The blob model, explicitly allowed although untrained.
HDDNetMethodOptions BlobModelOptions() {
  HDDNetMethodOptions options;
  options.extraction.model_path = ModelPath();
  options.extraction.allow_untrained_model = true;
  options.extraction.num_threads = 2;
  return options;
}

TEST(HDDNetMethod, RefusesAnUntrainedModelUnlessAllowed) {
  ASSERT_TRUE(HaveHDDNetMethod());
  HDDNetMethodOptions options;
  options.extraction.model_path = ModelPath();
  try {
    CreateHDDNetMethod(options);
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--HDDNetExtraction.allow_untrained_model"), std::string::npos) << e.what();
  }
}

TEST(HDDNetMethod, ExtractsLabelledFeaturesInColmapConvention) {
  HDDNetMethodOptions options = BlobModelOptions();
  auto method = CreateHDDNetMethod(options);
  EXPECT_EQ(method->name(), "hddnet-UNTRAINED");  // never passes for HDD-Net's numbers
  EXPECT_NE(method->description().find("UNTRAINED"), std::string::npos);

  const std::string image = BlobImage();
  FeatureKeypoints k;
  FeatureDescriptors d;
  method->Extract(image, 50, &k, &d);
  ASSERT_FALSE(k.empty());
  EXPECT_LE(k.size(), 50u);
  EXPECT_EQ(static_cast<size_t>(d.rows()), k.size());
  for (Eigen::Index r = 0; r < d.rows(); ++r) EXPECT_NEAR(d.row(r).norm(), 1.0, 1e-4);
  for (size_t i = 1; i < k.size(); ++i) EXPECT_GE(k[i - 1].score, k[i].score);
  // The strongest keypoints sit on the blobs, +0.5 for COLMAP's convention.
  double best = 1e9;
  for (const auto& kp : k) best = std::min(best, std::hypot(kp.x - 40.5, kp.y - 30.5));
  EXPECT_LT(best, 1.0);

  // Another budget is extracted as such: at most 2 keypoints.
  method->Extract(image, 2, &k, &d);
  EXPECT_LE(k.size(), 2u);
  EXPECT_FALSE(k.empty());
}

// With the budgets declared, each image runs the networks once for all of them; the
// features must be those of one extraction per budget, in any request order.
TEST(HDDNetMethod, DeclaredBudgetsShareOneExtractionWithTheSameResult) {
  HDDNetMethodOptions options = BlobModelOptions();
  auto single = CreateHDDNetMethod(options);
  options.budgets = {2, 50};
  auto shared = CreateHDDNetMethod(options);
  const std::string image = BlobImage();
  for (int budget : {50, 2, 50}) {  // the second 50 is a fresh extraction, not a stale copy
    FeatureKeypoints k1, k2;
    FeatureDescriptors d1, d2;
    single->Extract(image, budget, &k1, &d1);
    shared->Extract(image, budget, &k2, &d2);
    ASSERT_EQ(k1.size(), k2.size()) << budget;
    ASSERT_FALSE(k2.empty());
    for (size_t i = 0; i < k1.size(); ++i) {
      EXPECT_EQ(k1[i].x, k2[i].x);
      EXPECT_EQ(k1[i].y, k2[i].y);
    }
    EXPECT_LT((d1 - d2).norm(), 1e-5f);
  }
}

}  // namespace
}  // namespace hddnet
