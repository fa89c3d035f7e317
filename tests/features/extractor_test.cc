#include "features/extractor.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <map>
#include <set>
#include <opencv2/imgproc.hpp>

#include "nets/model_file.h"
#include "nets/quantized_conv.h"
#include "synth/texture.h"
#include "testing/blob_model.h"
#include "util/cpu_isa.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace {

std::string BlobModelPath() {
  static const std::string path = [] {
    const std::string dir = HDDNET_TEST_TMP_DIR "/features";
    std::filesystem::create_directories(dir);
    const std::string p = dir + "/blob.hddnet";
    testing::WriteBlobDetectorModel(p);
    return p;
  }();
  return path;
}

// Dark image with bright Gaussian blobs centred on array pixels.
cv::Mat BlobImage(int w, int h, const std::vector<cv::Point3d>& blobs /* x, y, sigma */) {
  cv::Mat img(h, w, CV_32FC1, cv::Scalar(0.1));
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (const auto& b : blobs) {
        const double d2 = (x - b.x) * (x - b.x) + (y - b.y) * (y - b.y);
        img.at<float>(y, x) += static_cast<float>(0.8 * std::exp(-d2 / (2 * b.z * b.z)));
      }
  return img;
}

HDDNetExtractionOptions TestOptions() {
  HDDNetExtractionOptions o;
  o.model_path = BlobModelPath();
  o.allow_untrained_model = true;
  o.num_threads = 2;
  return o;
}

// The same keypoint positions, in the same order (sizes checked by the caller).
void ExpectSamePositions(const FeatureKeypoints& a, const FeatureKeypoints& b) {
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) {
    EXPECT_EQ(a[i].x, b[i].x) << i;
    EXPECT_EQ(a[i].y, b[i].y) << i;
  }
}

const FeatureKeypoint* Nearest(const FeatureKeypoints& kps, double x, double y) {
  const FeatureKeypoint* best = nullptr;
  double bd = 1e9;
  for (const auto& k : kps) {
    const double d = std::hypot(k.x - x, k.y - y);
    if (d < bd) bd = d, best = &k;
  }
  return best;
}

TEST(Extractor, RefusesUntrainedModelsByDefault) {
  auto o = TestOptions();
  o.allow_untrained_model = false;
  EXPECT_THROW(FeatureExtractor::Create(o), Error);
}

TEST(Extractor, SingleScaleKeypointsUseColmapPixelConvention) {
  auto o = TestOptions();
  o.single_scale = true;
  o.subpixel_refinement = false;  // integer pixels, to see the convention exactly
  auto ex = FeatureExtractor::Create(o);
  const cv::Mat img = BlobImage(160, 120, {{60, 50, 3}, {110, 70, 3}});
  FeatureKeypoints kps;
  FeatureDescriptors desc;
  ex->Extract(img, cv::Mat(), &kps, &desc);
  ASSERT_GE(kps.size(), 2u);
  ASSERT_EQ(desc.rows(), static_cast<Eigen::Index>(kps.size()));
  EXPECT_EQ(desc.cols(), 128);
  // The two strongest are the blobs, at array centre + 0.5, scale 1 (single level).
  for (auto [x, y] : {std::pair{60, 50}, std::pair{110, 70}}) {
    const auto* k = Nearest(kps, x + 0.5, y + 0.5);
    EXPECT_FLOAT_EQ(k->x, x + 0.5f);
    EXPECT_FLOAT_EQ(k->y, y + 0.5f);
    EXPECT_FLOAT_EQ(k->scale, 1.f);
    EXPECT_EQ(k->level, 0);
  }
  EXPECT_GE(kps[0].score, kps[1].score);
  for (Eigen::Index i = 0; i < desc.rows(); ++i) EXPECT_NEAR(desc.row(i).norm(), 1.f, 1e-4);
}

TEST(Extractor, SubpixelRefinementLocatesOffGridBlobs) {
  const std::vector<std::pair<double, double>> centres{{60.3, 50.6}, {110.7, 70.2}};
  const cv::Mat img = BlobImage(160, 120, {{60.3, 50.6, 3}, {110.7, 70.2, 3}});
  for (bool refine : {false, true}) {
    auto o = TestOptions();
    o.single_scale = true;
    o.subpixel_refinement = refine;
    auto ex = FeatureExtractor::Create(o);
    FeatureKeypoints kps;
    FeatureDescriptors desc;
    ex->Extract(img, cv::Mat(), &kps, &desc);
    for (auto [x, y] : centres) {
      const auto* k = Nearest(kps, x + 0.5, y + 0.5);
      ASSERT_TRUE(k);
      const double err = std::hypot(k->x - (x + 0.5), k->y - (y + 0.5));
      // Integer pixels are off by (0.3, 0.4) and (0.3, 0.2) here.
      if (refine) {
        EXPECT_LT(err, 0.15) << x << "," << y;
      } else {
        EXPECT_GT(err, 0.3) << x << "," << y;
      }
    }
  }
}

TEST(Extractor, MultiScaleKeypointsCarryTheirLevelScaleInOriginalPixels) {
  for (const std::string preset : {"default", "release"}) {
    auto o = TestOptions();
    o.ApplyPreset(preset);
    auto ex = FeatureExtractor::Create(o);
    const cv::Mat img = BlobImage(320, 240, {{80.3, 120.6, 2.0}, {220.7, 110.2, 8.0}});
    FeatureKeypoints kps;
    FeatureDescriptors desc;
    ex->Extract(img, cv::Mat(), &kps, &desc);
    ASSERT_FALSE(kps.empty());
    // Level l spans sqrt(2)^(l - levels up) original pixels (the release has 1 up-level,
    // the default 2 on an image this small), up to the rounding of level sizes.
    std::set<int> levels;
    for (const auto& k : kps) {
      EXPECT_NEAR(k.scale, std::pow(std::sqrt(2.0), k.level - o.EffectiveLevelsUp(320)),
                  0.02 * k.scale)
          << preset << " level " << k.level;
      levels.insert(k.level);
    }
    EXPECT_GE(levels.size(), 3u) << preset;  // really multi-scale
    // Both blobs are found, within one level pixel of their centre (COLMAP convention).
    for (auto [x, y] : {std::pair{80.3, 120.6}, std::pair{220.7, 110.2}}) {
      const auto* k = Nearest(kps, x + 0.5, y + 0.5);
      ASSERT_TRUE(k);
      EXPECT_LT(std::hypot(k->x - (x + 0.5), k->y - (y + 0.5)), k->scale)
          << preset << " " << x << "," << y;
    }
  }
}

// level_quota_exponent moves the budget between levels: with candidates to spare on
// every level, exponent 0 gives each of the 6 levels exactly its equal share, and the
// release's 1 puts about half of it on the finest level (areas 1, 1/2, 1/4, ...).
TEST(Extractor, LevelQuotaExponentSetsKeypointsPerLevel) {
  cv::Mat img(480, 640, CV_32FC1);
  cv::RNG rng(7);
  rng.fill(img, cv::RNG::UNIFORM, 0.0, 1.0);
  cv::GaussianBlur(img, img, cv::Size(0, 0), 1.5);
  std::map<double, std::vector<int>> per_level;
  for (double e : {1.0, 0.0}) {
    auto o = TestOptions();
    o.level_quota_exponent = e;
    o.upsample_below = 0;  // the six levels from the image down
    o.max_num_features = 60;
    auto ex = FeatureExtractor::Create(o);
    FeatureKeypoints kps;
    FeatureDescriptors desc;
    ex->Extract(img, cv::Mat(), &kps, &desc);
    std::vector<int> n(o.num_levels_down + 1, 0);
    for (const auto& k : kps) ++n.at(k.level);
    per_level[e] = n;
  }
  EXPECT_EQ(per_level[0.0], std::vector<int>(6, 10));
  // floor(60 * area_l / sum(area)) of the levels' areas (640x480, 452x340, ...).
  EXPECT_EQ(per_level[1.0], (std::vector<int>{30, 15, 7, 3, 1, 0}));
}

// Describing on the input image's map changes descriptors of other levels only: the
// keypoints are the same, and base-level keypoints keep their descriptors exactly.
TEST(Extractor, SharedDescriptorMapKeepsKeypointsAndBaseLevelDescriptors) {
  auto o = TestOptions();
  o.num_levels_down = 2;
  const cv::Mat img = BlobImage(160, 120, {{50, 40, 2.0}, {110, 70, 5.0}, {80, 90, 3.0}});
  FeatureKeypoints k1, k2;
  FeatureDescriptors d1, d2;
  FeatureExtractor::Create(o)->Extract(img, cv::Mat(), &k1, &d1);
  o.describe_each_level = false;
  FeatureExtractor::Create(o)->Extract(img, cv::Mat(), &k2, &d2);
  ASSERT_EQ(k1.size(), k2.size());
  int base = 0, other = 0;
  for (size_t i = 0; i < k1.size(); ++i) {
    EXPECT_EQ(k1[i].x, k2[i].x);
    EXPECT_EQ(k1[i].level, k2[i].level);
    const float diff = (d1.row(i) - d2.row(i)).norm();
    if (k1[i].scale == 1.f) {
      ++base;
      EXPECT_LT(diff, 1e-5);
    } else if (diff > 1e-3) {
      ++other;
    }
  }
  EXPECT_GT(base, 0);
  EXPECT_GT(other, 0);
}

// The memory bound: the descriptor on strips gives the whole levels' features.
TEST(Extractor, StripsGiveTheFeaturesOfWholeLevels) {
  auto o = TestOptions();
  o.num_levels_down = 2;
  o.precision = "fp32";
  const cv::Mat img = BlobImage(320, 240, {{50, 40, 2.0}, {210, 170, 5.0}, {160, 120, 3.0},
                                           {290, 60, 2.5}, {40, 200, 4.0}});
  FeatureKeypoints whole_k, strip_k;
  FeatureDescriptors whole_d, strip_d;
  o.strip_pixels = 0;
  FeatureExtractor::Create(o)->Extract(img, cv::Mat(), &whole_k, &whole_d);
  o.strip_pixels = 64 * 320;  // 64-row strips: 3 on the first level, 2 on the second
  FeatureExtractor::Create(o)->Extract(img, cv::Mat(), &strip_k, &strip_d);
  ASSERT_GT(whole_k.size(), 3u);
  ASSERT_EQ(whole_k.size(), strip_k.size());
  ExpectSamePositions(whole_k, strip_k);
  EXPECT_LT((whole_d - strip_d).cwiseAbs().maxCoeff(), 1e-5);
  o.strip_pixels = -1;
  EXPECT_THROW(o.Check(), Error);
}

TEST(Extractor, DownscaledImagesMapBackToFullResolution) {
  auto o = TestOptions();
  o.single_scale = true;
  o.max_image_size = 160;  // the 320 x 240 image is processed at 160 x 120
  auto ex = FeatureExtractor::Create(o);
  const cv::Mat img = BlobImage(320, 240, {{121, 101, 6}});
  FeatureKeypoints kps;
  FeatureDescriptors desc;
  ex->Extract(img, cv::Mat(), &kps, &desc);
  ASSERT_FALSE(kps.empty());
  EXPECT_LT(std::hypot(kps[0].x - 121.5, kps[0].y - 101.5), 2.0);
  EXPECT_FLOAT_EQ(kps[0].scale, 2.f);
}

TEST(Extractor, MaskAndBudget) {
  auto o = TestOptions();
  o.single_scale = true;
  auto ex = FeatureExtractor::Create(o);
  const cv::Mat img = BlobImage(160, 120, {{40, 60, 3}, {120, 60, 3}});
  cv::Mat mask(120, 160, CV_8UC1, cv::Scalar(255));
  mask(cv::Rect(80, 0, 80, 120)).setTo(0);  // right half masked out
  FeatureKeypoints kps;
  FeatureDescriptors desc;
  ex->Extract(img, mask, &kps, &desc);
  ASSERT_FALSE(kps.empty());
  for (const auto& k : kps) EXPECT_LT(k.x, 80.f);
  o.max_num_features = 1;
  FeatureExtractor::Create(o)->Extract(img, cv::Mat(), &kps, &desc);
  EXPECT_EQ(kps.size(), 1u);
  EXPECT_EQ(desc.rows(), 1);
}

// One network run for several budgets gives exactly what one run per budget gives.
TEST(Extractor, ExtractBudgetsEqualsOneExtractionPerBudget) {
  std::vector<cv::Point3d> blobs;
  for (int i = 0; i < 40; ++i)
    blobs.push_back({20.0 + (i % 8) * 35.0 + (i % 3), 20.0 + (i / 8) * 40.0, 1.5 + (i % 5)});
  const cv::Mat img = BlobImage(320, 240, blobs);
  const std::vector<int> budgets = {5, 17, 60};
  for (double radius : {0.0, 3.0}) {
  SCOPED_TRACE(radius);
  auto o = TestOptions();
  o.cross_level_radius = radius;
  std::vector<FeatureKeypoints> kb;
  std::vector<FeatureDescriptors> db;
  FeatureExtractor::Create(o)->ExtractBudgets(img, cv::Mat(), budgets, &kb, &db);
  ASSERT_EQ(kb.size(), budgets.size());
  bool quotas_matter = false;
  for (size_t b = 0; b < budgets.size(); ++b) {
    o.max_num_features = budgets[b];
    FeatureKeypoints k;
    FeatureDescriptors d;
    FeatureExtractor::Create(o)->Extract(img, cv::Mat(), &k, &d);
    ASSERT_EQ(k.size(), kb[b].size()) << budgets[b];
    EXPECT_LE(static_cast<int>(k.size()), budgets[b]);
    for (size_t i = 0; i < k.size(); ++i) {
      EXPECT_EQ(k[i].x, kb[b][i].x);
      EXPECT_EQ(k[i].y, kb[b][i].y);
      EXPECT_EQ(k[i].level, kb[b][i].level);
    }
    EXPECT_LT((d - db[b]).norm(), 1e-5f);  // sampling batches differ: float rounding only
    // The smaller budget is not simply a prefix of the largest one.
    for (size_t i = 0; i < k.size() && b + 1 < budgets.size(); ++i)
      if (k[i].x != kb.back()[i].x || k[i].y != kb.back()[i].y) quotas_matter = true;
  }
  EXPECT_TRUE(quotas_matter);
  }
}

// Pairs of keypoints on different levels closer than `radius` input pixels.
int CrossLevelPairsWithin(const FeatureKeypoints& kps, double radius) {
  int n = 0;
  for (size_t i = 0; i < kps.size(); ++i)
    for (size_t j = i + 1; j < kps.size(); ++j)
      if (kps[i].level != kps[j].level &&
          std::hypot(kps[i].x - kps[j].x, kps[i].y - kps[j].y) < radius)
        ++n;
  return n;
}

// The pyramid finds blobs on several levels; cross_level_radius spends those copies'
// budget on other places, and the budget is still filled.
TEST(Extractor, CrossLevelRadiusSkipsCopiesOfKeptKeypoints) {
  cv::Mat img(240, 320, CV_32FC1);
  cv::RNG rng(11);
  rng.fill(img, cv::RNG::UNIFORM, 0.0, 1.0);
  cv::GaussianBlur(img, img, cv::Size(0, 0), 2.0);
  auto o = TestOptions();
  o.max_num_features = 40;  // candidates to spare on every level
  FeatureKeypoints all, spread;
  FeatureDescriptors d_all, d_spread;
  FeatureExtractor::Create(o)->Extract(img, cv::Mat(), &all, &d_all);
  o.cross_level_radius = 4.0;
  FeatureExtractor::Create(o)->Extract(img, cv::Mat(), &spread, &d_spread);
  EXPECT_GT(CrossLevelPairsWithin(all, 4.0), 0);  // copies exist without the radius
  EXPECT_EQ(CrossLevelPairsWithin(spread, 4.0), 0);
  // As many keypoints (the quotas' floors leave the same few unused either way).
  EXPECT_EQ(spread.size(), all.size());
  EXPECT_GE(static_cast<int>(spread.size()), o.max_num_features - 4);
  ASSERT_EQ(d_spread.rows(), static_cast<Eigen::Index>(spread.size()));
  // The finest level loses nothing: it is visited first (and refilled last).
  auto count = [](const FeatureKeypoints& k, int level) {
    return std::count_if(k.begin(), k.end(), [&](const FeatureKeypoint& p) { return p.level == level; });
  };
  EXPECT_GE(count(spread, 0), count(all, 0));
}

TEST(Extractor, PaperVariantGives256d) {
  const std::string p = HDDNET_TEST_TMP_DIR "/features/blob_paper.hddnet";
  testing::WriteBlobDetectorModel(p, nets::ModelConfig::Paper());
  auto o = TestOptions();
  o.model_path = p;
  auto ex = FeatureExtractor::Create(o);
  EXPECT_EQ(ex->descriptor_dim(), 256);
  EXPECT_EQ(ex->descriptor_type(), "hddnet-paper-256");
  FeatureKeypoints kps;
  FeatureDescriptors desc;
  ex->Extract(BlobImage(128, 96, {{60, 50, 3}}), cv::Mat(), &kps, &desc);
  EXPECT_EQ(desc.cols(), 256);
}

// bf16 convolutions (the default where the CPU has AVX512-BF16) find the same keypoints
// as fp32 and nearly the same descriptors.
TEST(Extractor, Bf16MatchesFp32) {
  auto o = TestOptions();
  o.precision = "fp32";
  auto fp32 = FeatureExtractor::Create(o);
  o.precision = "bf16";
  auto bf16 = FeatureExtractor::Create(o);
  const cv::Mat img = BlobImage(160, 128, {{50, 40, 2.0}, {110, 70, 4.0}, {80, 100, 3.0}});
  FeatureKeypoints k1, k2;
  FeatureDescriptors d1, d2;
  fp32->Extract(img, cv::Mat(), &k1, &d1);
  bf16->Extract(img, cv::Mat(), &k2, &d2);
  ASSERT_FALSE(k1.empty());
  ASSERT_FALSE(k2.empty());
  // The strongest keypoints are the blobs; each is found at nearly the same place.
  for (size_t i = 0; i < std::min<size_t>(3, k1.size()); ++i) {
    const auto* k = Nearest(k2, k1[i].x, k1[i].y);
    ASSERT_TRUE(k);
    EXPECT_LT(std::hypot(k->x - k1[i].x, k->y - k1[i].y), 0.5) << i;
    const Eigen::Index j = k - k2.data();
    EXPECT_GT(d1.row(static_cast<Eigen::Index>(i)).dot(d2.row(j)), 0.98) << i;
  }
}

TEST(ExtractionOptions, PresetsSetTheSchemeOnly) {
  HDDNetExtractionOptions o;
  o.max_num_features = 500;
  o.ApplyPreset("release");
  EXPECT_EQ(o.num_levels_up, 1);
  EXPECT_EQ(o.upsample_below, 0);  // the authors' one level up at every size
  EXPECT_TRUE(o.describe_each_level);
  EXPECT_EQ(o.precision, "fp32");
  EXPECT_EQ(o.max_num_features, 500);  // not a scheme option: kept
  // The authors' selection: none of the contrast, edge, score and frame tests.
  EXPECT_EQ(o.min_contrast, 0.0);
  EXPECT_EQ(o.edge_ratio, 0.0);
  EXPECT_EQ(o.min_score_ratio, 0.0);
  EXPECT_FALSE(o.frame_border);
  EXPECT_EQ(o.nms_reference_size, 0);
  o.max_image_size = 3000;  // a preset option: reset by the next preset
  o.ApplyPreset("fast");
  EXPECT_EQ(o.min_contrast, HDDNetExtractionOptions().min_contrast);
  EXPECT_EQ(o.edge_ratio, HDDNetExtractionOptions().edge_ratio);
  EXPECT_TRUE(o.frame_border);
  EXPECT_EQ(o.nms_reference_size, HDDNetExtractionOptions().nms_reference_size);
  EXPECT_EQ(o.num_levels_up, 0);
  EXPECT_EQ(o.upsample_below, HDDNetExtractionOptions().upsample_below);
  EXPECT_TRUE(o.describe_each_level);
  EXPECT_EQ(o.max_image_size, 896);
  o.ApplyPreset("default");
  const HDDNetExtractionOptions d;
  EXPECT_EQ(o.num_levels_up, d.num_levels_up);
  EXPECT_EQ(o.describe_each_level, d.describe_each_level);
  EXPECT_EQ(o.precision, d.precision);
  EXPECT_EQ(o.max_image_size, d.max_image_size);
  EXPECT_EQ(o.max_num_features, 500);
  o.ApplyPreset("sfm");
  EXPECT_EQ(o.cross_level_radius, 2.0);
  EXPECT_EQ(o.num_levels_up, d.num_levels_up);
  EXPECT_EQ(o.max_image_size, d.max_image_size);
  o.ApplyPreset("fast");  // the radius is a scheme option: reset too
  EXPECT_EQ(o.cross_level_radius, d.cross_level_radius);
  o.ApplyPreset("default");
  try {
    o.ApplyPreset("quick");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("quick"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("release"), std::string::npos);  // lists the known
  }
  EXPECT_EQ(HDDNetExtractionOptions::PresetNames().size(), 4u);
  // "auto" resolves to a concrete precision, and the resume text records that one.
  const std::string r = d.ResolvedPrecision();
  EXPECT_TRUE(r == "fp32" || r == "bf16") << r;
  o.precision = "half";
  EXPECT_THROW(o.Check(), Error);
}

// Images that decode to extreme content: no crash; either a clear Error (too small for the
// networks: the extractor reports that image and goes on) or keypoints inside the image,
// finite unit descriptors and the budget kept. Memory is bounded by max_image_size: the
// 65000 px strips are downscaled to 1600 px before the networks see them.
TEST(Extractor, ExtremeImagesGiveSaneOrEmptyFeatures) {
  const std::string model = FindDefaultModelFile(nets::kDefaultModelFileName);
  if (model.empty()) GTEST_SKIP() << "no shipped model";
  HDDNetExtractionOptions o;
  o.model_path = model;
  o.num_threads = 2;
  o.max_num_features = 500;
  auto ex = FeatureExtractor::Create(o);
  cv::Mat noise(240, 320, CV_32FC1);
  cv::randu(noise, 0.0, 1.0);
  const std::vector<std::pair<std::string, cv::Mat>> images = {
      {"black", cv::Mat(240, 320, CV_32FC1, cv::Scalar(0))},
      {"white", cv::Mat(240, 320, CV_32FC1, cv::Scalar(1))},
      {"noise", noise},
      {"65000x10", cv::Mat(10, 65000, CV_32FC1, cv::Scalar(0.5))},
      {"10x65000", cv::Mat(65000, 10, CV_32FC1, cv::Scalar(0.5))},
      {"noisy 65000x10", [] {
         cv::Mat m(10, 65000, CV_32FC1);
         cv::randu(m, 0.0, 1.0);
         return m;
       }()},
      {"1x1", cv::Mat(1, 1, CV_32FC1, cv::Scalar(0.5))},
      {"3x2", cv::Mat(2, 3, CV_32FC1, cv::Scalar(0.5))},
      {"7x7 noise", noise(cv::Rect(0, 0, 7, 7)).clone()},
  };
  for (const auto& [name, image] : images) {
    FeatureKeypoints kps;
    FeatureDescriptors desc;
    try {
      ex->Extract(image, cv::Mat(), &kps, &desc);
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("too small"), std::string::npos) << name << ": " << e.what();
      continue;
    }
    EXPECT_LE(kps.size(), 500u) << name;
    EXPECT_EQ(static_cast<size_t>(desc.rows()), kps.size()) << name;
    for (const auto& k : kps) {
      EXPECT_TRUE(k.x >= 0 && k.x <= image.cols && k.y >= 0 && k.y <= image.rows)
          << name << ": keypoint at " << k.x << ", " << k.y;
      EXPECT_GT(k.scale, 0) << name;
    }
    EXPECT_TRUE(desc.allFinite()) << name;
    for (Eigen::Index i = 0; i < desc.rows(); ++i)
      EXPECT_NEAR(desc.row(i).norm(), 1.0, 1e-3) << name << " row " << i;
  }
  // Constant images have no structure to detect (the networks' padding alone would give
  // their borders ~500 keypoints).
  for (const int i : {0, 1}) {
    FeatureKeypoints kps;
    FeatureDescriptors desc;
    ex->Extract(images[i].second, cv::Mat(), &kps, &desc);
    EXPECT_TRUE(kps.empty()) << kps.size() << " keypoints on " << images[i].first;
    EXPECT_EQ(desc.cols(), ex->descriptor_dim());
  }
}

// A 480x360 black image with blurred uniform noise in [lo, 1] inside `r`.
cv::Mat BlackWithTexture(const cv::Rect& r, int seed, double lo, double blur_sigma) {
  cv::Mat image = cv::Mat::zeros(360, 480, CV_32FC1);
  cv::Mat inside = image(r);
  cv::RNG(seed).fill(inside, cv::RNG::UNIFORM, lo, 1.0);
  cv::GaussianBlur(inside, inside, cv::Size(0, 0), blur_sigma);
  return image;
}

// An object on a black background (a turntable capture): with the selection's tests off
// the top-N peaks fill the budget from the black (the detector's score is normalised
// locally, and a constant region ties everywhere); with the default tests every keypoint
// lies on the object, and fewer than the budget come back.
TEST(Extractor, NoKeypointsOnABlackBackground) {
  const std::string model = FindDefaultModelFile(nets::kDefaultModelFileName);
  if (model.empty()) GTEST_SKIP() << "no shipped model";
  const cv::Rect object(180, 120, 120, 120);
  const cv::Mat image = BlackWithTexture(object, 11, 0.2, 1.5);
  HDDNetExtractionOptions o;
  o.model_path = model;
  o.num_threads = 2;
  o.max_num_features = 2000;
  // Outside the object by more than the contrast window's reach on the coarsest level
  // that holds keypoints.
  auto on_background = [&](const FeatureKeypoints& kps) {
    int n = 0;
    for (const auto& k : kps) {
      const double reach = 0.5 * o.nms_size * k.scale + 1;
      if (k.x < object.x - reach || k.x > object.br().x + reach || k.y < object.y - reach ||
          k.y > object.br().y + reach)
        ++n;
    }
    return n;
  };
  FeatureKeypoints kps;
  FeatureDescriptors desc;
  FeatureExtractor::Create(o)->Extract(image, cv::Mat(), &kps, &desc);
  EXPECT_GT(kps.size(), 20u);
  EXPECT_LT(kps.size(), 2000u);
  EXPECT_EQ(on_background(kps), 0) << "of " << kps.size();
  // The black reaches every edge, so frame_border alone keeps the keypoints inside the
  // object's box; the contrast test must do it without.
  HDDNetExtractionOptions no_frame = o;
  no_frame.frame_border = false;
  FeatureExtractor::Create(no_frame)->Extract(image, cv::Mat(), &kps, &desc);
  EXPECT_GT(kps.size(), 20u);
  EXPECT_EQ(on_background(kps), 0) << "of " << kps.size();
  HDDNetExtractionOptions off = no_frame;
  off.min_contrast = off.min_contrast_noise_ratio = off.edge_ratio = off.min_score_ratio = 0;
  FeatureExtractor::Create(off)->Extract(image, cv::Mat(), &kps, &desc);
  EXPECT_GT(on_background(kps), static_cast<int>(kps.size()) / 4) << "of " << kps.size();
}

// A letterboxed image: the networks respond along the black bands' inner edges as along
// the image's own edges. With frame_border every keypoint keeps border_size level pixels
// from them; without it, a row of keypoints lines them.
TEST(Extractor, FrameBorderKeepsKeypointsOffLetterboxEdges) {
  const std::string model = FindDefaultModelFile(nets::kDefaultModelFileName);
  if (model.empty()) GTEST_SKIP() << "no shipped model";
  const cv::Rect content(0, 60, 480, 240);
  const cv::Mat image = BlackWithTexture(content, 13, 0.1, 2.0);
  HDDNetExtractionOptions o;
  o.model_path = model;
  o.num_threads = 2;
  o.max_num_features = 1000;
  o.frame_border = true;
  auto near_band = [&](const FeatureKeypoints& kps) {
    int n = 0;
    for (const auto& k : kps) {
      // Sub-pixel refinement moves a keypoint by up to half a level pixel.
      const double margin = (o.border_size - 0.5) * k.scale - 0.5;
      if (k.y < content.y + margin || k.y > content.br().y - margin) ++n;
    }
    return n;
  };
  FeatureKeypoints kps;
  FeatureDescriptors desc;
  FeatureExtractor::Create(o)->Extract(image, cv::Mat(), &kps, &desc);
  EXPECT_GT(kps.size(), 200u);
  EXPECT_EQ(near_band(kps), 0) << "of " << kps.size();
  o.frame_border = false;
  FeatureExtractor::Create(o)->Extract(image, cv::Mat(), &kps, &desc);
  EXPECT_GT(near_band(kps), 10) << "of " << kps.size();
}

TEST(ExtractionOptions, SizeAwareNmsWindow) {
  HDDNetExtractionOptions o;
  o.nms_size = 15;
  o.nms_reference_size = 0;  // fixed
  EXPECT_EQ(o.EffectiveNmsSize(640), 15);
  o.nms_reference_size = 1600;
  EXPECT_EQ(o.EffectiveNmsSize(3000), 15);
  EXPECT_EQ(o.EffectiveNmsSize(1600), 15);
  EXPECT_EQ(o.EffectiveNmsSize(1500), 15);  // 14.06
  EXPECT_EQ(o.EffectiveNmsSize(1000), 9);   // 9.4
  EXPECT_EQ(o.EffectiveNmsSize(640), 7);    // 6.0
  EXPECT_EQ(o.EffectiveNmsSize(200), 5);    // 1.9: at least kMinNmsSize
  o.nms_size = 3;                           // never above nms_size
  EXPECT_EQ(o.EffectiveNmsSize(200), 3);
  o.nms_reference_size = -1;
  EXPECT_THROW(o.Check(), Error);
}

TEST(ExtractionOptions, UpsampleBelowDetectsSmallImagesAtTwiceTheirSize) {
  HDDNetExtractionOptions o;
  o.num_levels_up = 0;
  o.upsample_below = 0;  // off: num_levels_up at every size
  EXPECT_EQ(o.EffectiveLevelsUp(320), 0);
  o.upsample_below = 720;
  EXPECT_EQ(o.EffectiveLevelsUp(640), 2);  // x1.41 and x2
  EXPECT_EQ(o.EffectiveLevelsUp(719), 2);
  EXPECT_EQ(o.EffectiveLevelsUp(720), 0);
  EXPECT_EQ(o.EffectiveLevelsUp(1600), 0);
  o.pyramid_factor = 2;  // one level is twice the size
  EXPECT_EQ(o.EffectiveLevelsUp(640), 1);
  o.pyramid_factor = 1.2;  // four would be 2.07x: at most kMaxLevelsUp
  EXPECT_EQ(o.EffectiveLevelsUp(640), HDDNetExtractionOptions::kMaxLevelsUp);
  o.pyramid_factor = std::sqrt(2.0);
  o.num_levels_up = 3;  // a floor
  EXPECT_EQ(o.EffectiveLevelsUp(640), 3);
  EXPECT_EQ(o.EffectiveLevelsUp(1600), 3);
  HDDNetExtractionOptions off;
  off.upsample_below = 0;
  EXPECT_NE(HDDNetExtractionOptions().FeatureAffectingText(), off.FeatureAffectingText());
  HDDNetExtractionOptions release;
  release.ApplyPreset("release");  // the authors' fixed level up
  EXPECT_EQ(release.EffectiveLevelsUp(640), 1);
  o.upsample_below = -1;
  EXPECT_THROW(o.Check(), Error);
}

// The levels above a small image are really extracted (keypoints at scale 1/2 of a
// 320 px image below upsample_below), and a larger image is left as it was.
TEST(Extractor, UpsampleBelowDetectsAboveSmallImagesOnly) {
  const std::vector<cv::Point3d> blobs = {{80.3, 120.6, 1.5}, {220.7, 110.2, 3.0}};
  auto min_scale = [&](int w, int h, int upsample_below) {
    auto o = TestOptions();
    o.upsample_below = upsample_below;
    FeatureKeypoints kps;
    FeatureDescriptors desc;
    FeatureExtractor::Create(o)->Extract(BlobImage(w, h, blobs), cv::Mat(), &kps, &desc);
    EXPECT_FALSE(kps.empty());
    float s = 1e9f;
    for (const auto& k : kps) s = std::min(s, k.scale);
    return s;
  };
  EXPECT_NEAR(min_scale(320, 240, 0), 1.0, 0.02);
  EXPECT_NEAR(min_scale(320, 240, 640), 0.5, 0.01);
  EXPECT_NEAR(min_scale(700, 300, 640), 1.0, 0.02);
}

// The coordinate convention, level by level: an image and its exact half-size copy
// (2x2 box averages, so x = 2 x_half in COLMAP's corner-origin convention) give the same
// places, and a keypoint of the copy's level l, doubled, lands on the original's level
// l + 2 keypoint without a systematic offset. Pixel centres at integers (x = u, not
// u + 0.5) would put the doubled copy's keypoints 0.5 px off on every level. The copy
// (640 px, below upsample_below) is also detected at x1.41 and x2: its levels 0-1 check
// the levels above an image. Measured here: below 0.03 px on the copy's levels 0-4; levels
// with fewer than 100 pairs are not checked (their mean's standard error is ~0.02 px).
TEST(Extractor, HalfSizeCopyHasNoOffsetOnAnyLevel) {
  const std::string model = FindDefaultModelFile(nets::kDefaultModelFileName);
  if (model.empty()) GTEST_SKIP() << "no shipped model";
  cv::Mat bgr = synth::MakeTexture(1280, 960, 21), gray8, full, half;
  cv::cvtColor(bgr, gray8, cv::COLOR_BGR2GRAY);
  gray8.convertTo(full, CV_32F, 1.0 / 255);
  cv::resize(full, half, cv::Size(640, 480), 0, 0, cv::INTER_AREA);
  HDDNetExtractionOptions o;
  o.model_path = model;
  o.num_threads = 2;
  o.max_num_features = 4000;
  o.max_image_size = 1280;
  o.precision = "fp32";  // the same numbers on every CPU (auto is bf16 only on some)
  FeatureKeypoints kf, kh;
  FeatureDescriptors df, dh;
  auto ex = FeatureExtractor::Create(o);
  ex->Extract(full, cv::Mat(), &kf, &df);
  ex->Extract(half, cv::Mat(), &kh, &dh);
  std::map<int, std::vector<cv::Point2d>> residuals;  // by the copy's level
  for (const auto& h : kh) {
    const FeatureKeypoint* f = Nearest(kf, 2 * h.x, 2 * h.y);
    if (!f || std::abs(f->scale / (2 * h.scale) - 1) > 0.05) continue;  // level l + 2
    const cv::Point2d r(f->x - 2 * h.x, f->y - 2 * h.y);
    if (std::hypot(r.x, r.y) < 1.0) residuals[h.level].push_back(r);
  }
  int levels_checked = 0;
  for (const auto& [level, rs] : residuals) {
    if (rs.size() < 100) continue;
    cv::Point2d mean(0, 0);
    for (const auto& r : rs) mean += r;
    mean /= static_cast<double>(rs.size());
    EXPECT_LT(std::abs(mean.x), 0.05) << "level " << level << ", " << rs.size() << " pairs";
    EXPECT_LT(std::abs(mean.y), 0.05) << "level " << level << ", " << rs.size() << " pairs";
    std::cout << "level " << level << ": " << rs.size() << " pairs, mean residual (" << mean.x
              << ", " << mean.y << ") px\n";
    ++levels_checked;
  }
  EXPECT_GE(levels_checked, 4);
}

// The int8 descriptor (the shipped model, a textured image): the detector is untouched, so
// the same keypoints; the descriptors follow the float ones; the option is recorded with
// the features (a database extracted in float does not resume in int8, nor the reverse).
TEST(Extractor, Int8DescriptorFollowsFloat) {
  const std::string model = FindDefaultModelFile(nets::kDefaultModelFileName);
  if (model.empty()) GTEST_SKIP() << "no shipped model";
  cv::Mat bgr = synth::MakeTexture(640, 480, 5), gray8, img;
  cv::cvtColor(bgr, gray8, cv::COLOR_BGR2GRAY);
  gray8.convertTo(img, CV_32F, 1.0 / 255);
  HDDNetExtractionOptions o;
  o.model_path = model;
  o.num_threads = 2;
  o.max_num_features = 1000;
  o.precision = "fp32";
  FeatureKeypoints kf, kq;
  FeatureDescriptors df, dq;
  FeatureExtractor::Create(o)->Extract(img, cv::Mat(), &kf, &df);
  const std::string float_text = o.FeatureAffectingText();
  // "auto" keeps an explicit fp32 in float.
  o.descriptor_int8 = "auto";
  EXPECT_FALSE(o.ResolvedDescriptorInt8());
  o.descriptor_int8 = "1";
  FeatureExtractor::Create(o)->Extract(img, cv::Mat(), &kq, &dq);
  ASSERT_GT(kf.size(), 500u);
  ASSERT_EQ(kf.size(), kq.size());
  ExpectSamePositions(kf, kq);
  // Unit rows: the dot product is the cosine.
  const Eigen::VectorXf cos = (df.array() * dq.array()).rowwise().sum();
  std::cout << "int8 against float, cosine: mean " << cos.mean() << ", min " << cos.minCoeff() << "\n";
  EXPECT_GT(cos.mean(), 0.99f);
  EXPECT_GT(cos.minCoeff(), 0.9f);
  EXPECT_EQ(float_text.find("int8"), std::string::npos);
  EXPECT_NE(o.FeatureAffectingText().find("descriptor_int8=1;int8_clip=8"), std::string::npos);
  o.int8_clip = 0;
  EXPECT_THROW(o.Check(), Error);
  o.int8_clip = 8;
  o.descriptor_int8 = "yes";
  EXPECT_THROW(o.Check(), Error);
}

// "auto": int8 exactly where precision auto runs the CPU in fp32 (an AVX2 CPU, or this one
// capped at AVX2), float where bf16 runs, on the GPU, and with an explicit precision.
TEST(ExtractionOptions, Int8AutoFollowsTheResolvedPrecision) {
  HDDNetExtractionOptions o;
  ASSERT_EQ(o.descriptor_int8, "auto");
  ASSERT_EQ(o.precision, "auto");
  EXPECT_EQ(o.ResolvedDescriptorInt8(),
            o.ResolvedPrecision() == "fp32" && CpuIsaAllowed(CpuIsa::kAvx2));
  // Where it resolves to int8, the engine is there (the extractor would refuse otherwise).
  if (o.ResolvedDescriptorInt8()) {
    EXPECT_TRUE(nets::QuantizedConvChain::Available());
  }
  EXPECT_EQ(o.FeatureAffectingText().find("descriptor_int8") != std::string::npos,
            o.ResolvedDescriptorInt8());
  o.precision = "fp32";
  EXPECT_FALSE(o.ResolvedDescriptorInt8());
  o.precision = "bf16";
  EXPECT_FALSE(o.ResolvedDescriptorInt8());
  o.precision = "auto";
  o.use_gpu = true;
  EXPECT_FALSE(o.ResolvedDescriptorInt8());
  o.use_gpu = false;
  o.descriptor_int8 = "0";
  EXPECT_FALSE(o.ResolvedDescriptorInt8());
  o.descriptor_int8 = "1";
  EXPECT_TRUE(o.ResolvedDescriptorInt8());
  o.use_gpu = true;
  EXPECT_THROW(o.Check(), Error);
}

TEST(ExtractionOptions, CheckNamesTheOption) {
  HDDNetExtractionOptions o;
  o.nms_size = 4;
  try {
    o.Check();
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("nms_size"), std::string::npos);
  }
}

}  // namespace
}  // namespace hddnet
