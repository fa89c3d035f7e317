#include "training/pair_generator.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "util/error.h"

namespace hddnet::training {
namespace {
namespace fs = std::filesystem;

std::string TmpDir(const std::string& name) {
  const std::string dir = std::string(HDDNET_TEST_TMP_DIR) + "/training_pairs/" + name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// A textured colour image: smoothed noise.
cv::Mat TexturedImage(int w, int h, uint64_t seed) {
  cv::Mat noise(h, w, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(noise, noise, cv::Size(), 1.5);
  cv::normalize(noise, noise, 0, 255, cv::NORM_MINMAX);
  return noise;
}

// Dark background with bright Gaussian blobs on a grid: each blob's centre is a planted
// point whose exact position is known and can be re-found in any warped crop.
cv::Mat BlobImage(int w, int h, int spacing, double sigma) {
  cv::Mat img(h, w, CV_32F, cv::Scalar(20));
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      // Offset grid so blob centres are not at integer crop positions by construction.
      const double gx = std::fmod(x + 0.37 * spacing, spacing) - spacing / 2.0;
      const double gy = std::fmod(y + 0.61 * spacing, spacing) - spacing / 2.0;
      img.at<float>(y, x) += 220.0f * std::exp(-(gx * gx + gy * gy) / (2 * sigma * sigma));
    }
  cv::Mat u8, bgr;
  img.convertTo(u8, CV_8U);
  cv::cvtColor(u8, bgr, cv::COLOR_GRAY2BGR);
  return bgr;
}

// Intensity-weighted centroid of the blob near p (background subtracted).
cv::Point2d Centroid(const cv::Mat& gray, cv::Point2d p, int r) {
  double sw = 0, sx = 0, sy = 0;
  const int cx = static_cast<int>(std::lround(p.x)), cy = static_cast<int>(std::lround(p.y));
  for (int y = cy - r; y <= cy + r; ++y)
    for (int x = cx - r; x <= cx + r; ++x) {
      if (x < 0 || y < 0 || x >= gray.cols || y >= gray.rows) return {NAN, NAN};
      const double v = std::max(0.0, gray.at<uint8_t>(y, x) - 40.0);
      sw += v;
      sx += v * x;
      sy += v * y;
    }
  if (sw <= 0) return {-1e9, -1e9};  // nothing there: counts as a miss
  return {sx / sw, sy / sw};
}

TEST(PairGenerator, HomographiesAreInverse) {
  PairGeneratorOptions o;
  const cv::Mat img = TexturedImage(500, 400, 1);
  std::mt19937_64 rng(7);
  for (int k = 0; k < 10; ++k) {
    TrainingPair pair;
    ASSERT_TRUE(GeneratePair(img, o, false, &rng, &pair));
    EXPECT_EQ(pair.src.rows, 192);
    EXPECT_EQ(pair.dst.cols, 192);
    const Homography id = Multiply(pair.src_to_dst, pair.dst_to_src);
    for (int i = 0; i < 9; ++i) EXPECT_NEAR(id[i], (i % 4 == 0) ? 1.0 : 0.0, 1e-9);
    // Within the configured ranges: |det| of the affine part is scale^2 (skew has det 1).
    const Homography& h = pair.dst_to_src;
    const double det = h[0] * h[4] - h[1] * h[3];
    EXPECT_GE(det, 0.25 - 1e-9);
    EXPECT_LE(det, 4.0 + 1e-9);
    // The crop centre maps to the crop centre.
    const cv::Point2d c = Apply(h, {95.5, 95.5});
    EXPECT_NEAR(c.x, 95.5, 1e-9);
    EXPECT_NEAR(c.y, 95.5, 1e-9);
  }
}

// Rotations stay within +-max_rotation_deg unless large_rotation_fraction sends some of
// them to the full circle.
TEST(PairGenerator, LargeRotationFractionWidensTheRotations) {
  const cv::Mat img = TexturedImage(500, 400, 3);
  auto max_abs_angle = [&](double fraction) {
    PairGeneratorOptions o;
    o.max_skew = 0;  // similarity: the angle is atan2(h10, h00)
    o.large_rotation_fraction = fraction;
    std::mt19937_64 rng(11);
    double worst = 0;
    for (int k = 0; k < 40; ++k) {
      TrainingPair pair;
      if (!GeneratePair(img, o, false, &rng, &pair)) continue;
      const Homography& h = pair.dst_to_src;
      worst = std::max(worst, std::abs(std::atan2(h[3], h[0])) * 180.0 / M_PI);
    }
    return worst;
  };
  EXPECT_LE(max_abs_angle(0.0), 30.0 + 1e-6);
  EXPECT_GT(max_abs_angle(1.0), 90.0);
}

// The core correctness property: a point planted in the source crop is found in the
// destination crop exactly where src_to_dst sends it.
TEST(PairGenerator, PlantedPointsCorrespondExactly) {
  PairGeneratorOptions o;
  o.photometric = false;  // intensities untouched, so the centroids are clean
  o.min_textured_fraction = 0.01;
  const double sigma = 2.5;
  const cv::Mat img = BlobImage(560, 480, 24, sigma);
  std::mt19937_64 rng(42);
  int checked = 0;
  double worst = 0;
  for (int k = 0; k < 8; ++k) {
    TrainingPair pair;
    ASSERT_TRUE(GeneratePair(img, o, false, &rng, &pair));
    // Local maxima in src are the planted blobs.
    for (int y = 12; y < 180; ++y)
      for (int x = 12; x < 180; ++x) {
        const uint8_t v = pair.src.at<uint8_t>(y, x);
        if (v < 150) continue;
        bool is_max = true;
        for (int dy = -2; dy <= 2 && is_max; ++dy)
          for (int dx = -2; dx <= 2; ++dx)
            if ((dx || dy) && pair.src.at<uint8_t>(y + dy, x + dx) > v) is_max = false;
        if (!is_max) continue;
        const cv::Point2d ps = Centroid(pair.src, {double(x), double(y)}, 5);
        const cv::Point2d pd = Apply(pair.src_to_dst, ps);
        if (pd.x < 12 || pd.y < 12 || pd.x > 179 || pd.y > 179) continue;
        // Blob footprint in dst depends on the scale; use a window that fits it.
        const Homography& h = pair.src_to_dst;
        const double f = h[0] * h[0] + h[1] * h[1] + h[3] * h[3] + h[4] * h[4];
        const double det = h[0] * h[4] - h[1] * h[3];
        const double smax = std::sqrt((f + std::sqrt(std::max(0.0, f * f - 4 * det * det))) / 2);
        const double smin = std::abs(det) / smax;
        if (smin < 0.7) continue;  // too small in dst for a clean centroid
        const cv::Point2d found = Centroid(pair.dst, pd, static_cast<int>(std::ceil(3 * sigma * smax)));
        if (std::isnan(found.x)) continue;  // window leaves the crop
        const double err = std::hypot(found.x - pd.x, found.y - pd.y);
        worst = std::max(worst, err);
        ++checked;
      }
  }
  EXPECT_GT(checked, 20);
  EXPECT_LT(worst, 0.35) << "planted points are off in the destination crop";
}

TEST(PairGenerator, DestinationIsTheWarpedImage) {
  // Without photometric change and antialiasing, dst(x) = src(H x) wherever H x lies in src.
  PairGeneratorOptions o;
  o.photometric = false;
  o.antialias = false;
  const cv::Mat img = TexturedImage(600, 500, 3);
  std::mt19937_64 rng(5);
  TrainingPair pair;
  ASSERT_TRUE(GeneratePair(img, o, false, &rng, &pair));
  cv::Mat srcf;
  pair.src.convertTo(srcf, CV_32F);
  double err = 0;
  int n = 0;
  for (int y = 0; y < 192; y += 3)
    for (int x = 0; x < 192; x += 3) {
      const cv::Point2d q = Apply(pair.dst_to_src, {double(x), double(y)});
      if (q.x < 1 || q.y < 1 || q.x > 190 || q.y > 190) continue;
      cv::Mat patch;
      cv::getRectSubPix(srcf, {1, 1}, cv::Point2f(q.x, q.y), patch);
      err += std::abs(patch.at<float>(0, 0) - pair.dst.at<uint8_t>(y, x));
      ++n;
    }
  ASSERT_GT(n, 100);
  // Both crops are bilinear resamplings of the same image: they agree up to the second
  // interpolation's smoothing.
  EXPECT_LT(err / n, 12.0);
  // A wrong homography (its transpose) would not agree.
  Homography wrong = pair.dst_to_src;
  std::swap(wrong[1], wrong[3]);
  std::swap(wrong[2], wrong[5]);
  double err_wrong = 0;
  int nw = 0;
  for (int y = 0; y < 192; y += 3)
    for (int x = 0; x < 192; x += 3) {
      const cv::Point2d q = Apply(wrong, {double(x), double(y)});
      if (q.x < 1 || q.y < 1 || q.x > 190 || q.y > 190) continue;
      cv::Mat patch;
      cv::getRectSubPix(srcf, {1, 1}, cv::Point2f(q.x, q.y), patch);
      err_wrong += std::abs(patch.at<float>(0, 0) - pair.dst.at<uint8_t>(y, x));
      ++nw;
    }
  ASSERT_GT(nw, 100);
  EXPECT_GT(err_wrong / nw, 2 * err / n);
}

TEST(PairGenerator, IlluminationPairsHaveIdentityGeometryAndChangedIntensity) {
  PairGeneratorOptions o;
  const cv::Mat img = TexturedImage(400, 300, 9);
  std::mt19937_64 rng(11);
  TrainingPair pair;
  ASSERT_TRUE(GeneratePair(img, o, true, &rng, &pair));
  for (int i = 0; i < 9; ++i) EXPECT_NEAR(pair.dst_to_src[i], (i % 4 == 0) ? 1.0 : 0.0, 1e-12);
  EXPECT_GT(cv::norm(pair.src, pair.dst, cv::NORM_L1) / pair.src.total(), 2.0);
}

// blur_prob = 1 defocuses every destination (less gradient energy than its source);
// blur_prob = 0 leaves the options text, and so the cache key, as it was.
TEST(PairGenerator, BlurAugmentationDefocusesTheDestination) {
  const cv::Mat img = TexturedImage(500, 400, 5);
  auto gradient_ratio = [&](double blur_prob) {
    PairGeneratorOptions o;
    o.max_rotation_deg = 0;  // identity geometry: src and dst show the same pixels
    o.min_scale = o.max_scale = 1.0;
    o.max_skew = 0;
    o.photometric_prob = 0;  // no other change either
    o.blur_prob = blur_prob;
    o.max_blur_sigma = 2.0;
    o.min_textured_fraction = 0.01;
    std::mt19937_64 rng(3);
    TrainingPair pair;
    EXPECT_TRUE(GeneratePair(img, o, false, &rng, &pair));
    auto energy = [](const cv::Mat& g) {
      cv::Mat f, gx;
      g.convertTo(f, CV_32F);
      cv::Sobel(f, gx, CV_32F, 1, 0);
      return cv::norm(gx, cv::NORM_L1);
    };
    return energy(pair.dst) / energy(pair.src);
  };
  EXPECT_GT(gradient_ratio(0.0), 0.95);
  EXPECT_LT(gradient_ratio(1.0), 0.8);
  PairGeneratorOptions o;
  const std::string plain = o.ToText();
  EXPECT_EQ(plain.find("blur"), std::string::npos);
  o.blur_prob = 0.3;
  EXPECT_NE(o.ToText().find("blur_prob = "), std::string::npos);
  o.blur_prob = 1.5;
  EXPECT_THROW(o.Check(), Error);
}

TEST(PairGenerator, RejectsTexturelessAndTooSmallImages) {
  PairGeneratorOptions o;
  std::mt19937_64 rng(1);
  TrainingPair pair;
  const cv::Mat flat(400, 400, CV_8UC3, cv::Scalar(128, 128, 128));
  EXPECT_FALSE(GeneratePair(flat, o, false, &rng, &pair));
  const cv::Mat small = TexturedImage(100, 100, 2);
  EXPECT_FALSE(GeneratePair(small, o, false, &rng, &pair));
  EXPECT_LT(TexturedFraction(cv::Mat(64, 64, CV_8UC1, cv::Scalar(9)), 0.02), 1e-9);
}

TEST(PairGenerator, OptionsCheckNamesTheOption) {
  PairGeneratorOptions o;
  o.min_scale = 3.0;
  try {
    o.Check();
    FAIL() << "Check() accepted min_scale > max_scale";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("min_scale"), std::string::npos);
  }
  EXPECT_NO_THROW(PairGeneratorOptions::KeyNetRanges().Check());
  EXPECT_NE(PairGeneratorOptions().ToText(), PairGeneratorOptions::KeyNetRanges().ToText());
}

TEST(PairGenerator, EmptyMissingAndUnreadableFoldersGiveClearErrors) {
  const std::string empty = TmpDir("empty");
  try {
    ListImageFiles(empty);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(empty), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("no images"), std::string::npos);
  }
  try {
    ListImageFiles(empty + "/nope");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("does not exist"), std::string::npos);
  }
  const std::string bad = TmpDir("bad");
  std::ofstream(bad + "/broken.jpg") << "not a jpeg";
  try {
    GeneratePairDataset(bad, PairGeneratorOptions());
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("broken.jpg"), std::string::npos);
  }
  // Readable but textureless images only: the error says no pair could be made.
  const std::string flat = TmpDir("flat");
  cv::imwrite(flat + "/a.png", cv::Mat(300, 300, CV_8UC1, cv::Scalar(77)));
  try {
    GeneratePairDataset(flat, PairGeneratorOptions());
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no training pair"), std::string::npos);
  }
}

PairGeneratorOptions SmallOptions() {
  PairGeneratorOptions o;
  o.crop_size = 64;
  o.pairs_per_image = 2;
  o.val_pairs_per_image = 1;
  o.val_fraction = 0.25;
  return o;
}

std::string FolderOfImages(const std::string& name, int n) {
  const std::string dir = TmpDir(name);
  for (int i = 0; i < n; ++i) {
    cv::imwrite(dir + "/img" + std::to_string(i) + ".png", TexturedImage(200, 160, 100 + i));
  }
  return dir;
}

TEST(PairGenerator, DatasetIsSeededAndSplitByImage) {
  const std::string dir = FolderOfImages("split", 8);
  const PairGeneratorOptions o = SmallOptions();
  const PairDataset a = GeneratePairDataset(dir, o);
  const PairDataset b = GeneratePairDataset(dir, o);
  EXPECT_EQ(a.train.size(), 12u);  // 6 training images x 2
  EXPECT_EQ(a.validation.size(), 2u);  // 2 validation images x 1
  EXPECT_EQ(a.train.src, b.train.src);
  EXPECT_EQ(a.validation.dst, b.validation.dst);
  for (int ti : a.train.image_index)
    for (int vi : a.validation.image_index) EXPECT_NE(ti, vi);
  PairGeneratorOptions other = o;
  other.seed = 99;
  EXPECT_NE(GeneratePairDataset(dir, other).train.src, a.train.src);
}

TEST(PairGenerator, ParsesFolderListsWithWeights) {
  auto roots = ParseImageRoots("a");
  ASSERT_EQ(roots.size(), 1u);
  EXPECT_EQ(roots[0].dir, "a");
  EXPECT_EQ(roots[0].weight, 1);
  roots = ParseImageRoots(" a/b ; c@3;/x/user@host/d");
  ASSERT_EQ(roots.size(), 3u);
  EXPECT_EQ(roots[0].dir, "a/b");
  EXPECT_EQ(roots[1].dir, "c");
  EXPECT_EQ(roots[1].weight, 3);
  EXPECT_EQ(roots[2].dir, "/x/user@host/d");  // an '@' in a name is not a weight
  EXPECT_EQ(roots[2].weight, 1);
  for (const char* bad : {"", "a;;b", "a@0", "a@1000", "@2"}) {
    SCOPED_TRACE(bad);
    EXPECT_THROW(ParseImageRoots(bad), Error);
  }
}

// Several folders: each is split on its own, so the validation pairs hold out images of
// every source; the first folder's pairs are those it gives alone (a run that adds a
// folder keeps its first folder's pairs), a weight multiplies a folder's training pairs.
TEST(PairGenerator, FolderListSplitsEveryFolderAndKeepsTheFirstFoldersPairs) {
  const std::string d1 = FolderOfImages("roots_a", 8), d2 = FolderOfImages("roots_b", 4);
  const PairGeneratorOptions o = SmallOptions();
  const PairDataset alone = GeneratePairDataset(d1, o);
  const PairDataset both = GeneratePairDataset(d1 + ";" + d2 + "@2", o);
  ASSERT_EQ(both.image_files.size(), 12u);
  EXPECT_EQ(both.image_files[0], (fs::path(d1) / alone.image_files[0]).string());
  EXPECT_EQ(both.image_files[8].rfind(d2, 0), 0u) << both.image_files[8];
  EXPECT_EQ(both.train.size(), 12u + 3u * 2 * 2);   // 6 x 2, then 3 training images x 2 x 2
  EXPECT_EQ(both.validation.size(), 2u + 1u);       // 2 validation images, then 1
  const size_t n = alone.train.size() * 64 * 64;
  EXPECT_TRUE(std::equal(alone.train.src.begin(), alone.train.src.end(), both.train.src.begin()));
  EXPECT_GT(both.train.src.size(), n);
  std::set<int> val_roots, train_roots;
  for (int i : both.validation.image_index) val_roots.insert(i < 8 ? 0 : 1);
  for (int i : both.train.image_index) train_roots.insert(i < 8 ? 0 : 1);
  EXPECT_EQ(val_roots, (std::set<int>{0, 1}));
  EXPECT_EQ(train_roots, (std::set<int>{0, 1}));
  for (int ti : both.train.image_index)
    for (int vi : both.validation.image_index) EXPECT_NE(ti, vi);
  // A folder list has its own cache header; one folder keeps the header it always had.
  EXPECT_EQ(PairCacheHeader(d1, o).find("image_root"), std::string::npos);
  EXPECT_NE(PairCacheHeader(d1 + ";" + d2, o), PairCacheHeader(d1 + ";" + d2 + "@2", o));
  EXPECT_THROW(GeneratePairDataset(d1 + ";" + TmpDir("roots_empty"), o), Error);
}

TEST(PairGenerator, CacheRoundTripsAndRegeneratesOnChange) {
  const std::string dir = FolderOfImages("cache", 4);
  const std::string cache = TmpDir("cache_out") + "/pairs.bin";
  PairGeneratorOptions o = SmallOptions();
  const PairDataset first = LoadOrGeneratePairs(dir, o, cache);
  EXPECT_FALSE(first.from_cache);
  ASSERT_TRUE(fs::exists(cache));
  const PairDataset second = LoadOrGeneratePairs(dir, o, cache);
  EXPECT_TRUE(second.from_cache);
  EXPECT_EQ(second.train.src, first.train.src);
  EXPECT_EQ(second.train.dst, first.train.dst);
  EXPECT_EQ(second.validation.src_to_dst, first.validation.src_to_dst);
  EXPECT_EQ(second.image_files, first.image_files);

  // A changed option makes the cache stale and regenerates it.
  o.max_rotation_deg = 10;
  PairDataset tmp;
  EXPECT_EQ(ReadPairCache(cache, PairCacheHeader(dir, o), &tmp), CacheStatus::kStale);
  const PairDataset third = LoadOrGeneratePairs(dir, o, cache);
  EXPECT_FALSE(third.from_cache);
  EXPECT_TRUE(LoadOrGeneratePairs(dir, o, cache).from_cache);

  // A flipped byte is caught by the checksum.
  {
    std::fstream f(cache, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(-100, std::ios::end);
    char c = 0;
    f.read(&c, 1);
    f.seekp(-100, std::ios::end);
    c = static_cast<char>(c ^ 0x5a);
    f.write(&c, 1);
  }
  EXPECT_EQ(ReadPairCache(cache, PairCacheHeader(dir, o), &tmp), CacheStatus::kCorrupt);
  EXPECT_FALSE(LoadOrGeneratePairs(dir, o, cache).from_cache);
  // A changed folder (an extra image) is stale too.
  cv::imwrite(dir + "/extra.png", TexturedImage(200, 160, 999));
  EXPECT_EQ(ReadPairCache(cache, PairCacheHeader(dir, o), &tmp), CacheStatus::kStale);
}

}  // namespace
}  // namespace hddnet::training
