#include "evaluation/homography_eval.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <numeric>
#include <random>

#include "evaluation/methods.h"
#include "synthetic_sequence.h"
#include "util/error.h"

namespace hddnet {
namespace {

using testing::Apply;
using testing::ColmapKeypoint;
using testing::RandomDescriptors;

const std::string kTmp = HDDNET_TEST_TMP_DIR "/homography_eval";

// n random OpenCV positions in [margin, w - margin) x [margin, h - margin).
std::vector<Eigen::Vector2d> RandomPoints(int n, int width, int height, double margin,
                                          uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(margin, width - margin), uy(margin, height - margin);
  std::vector<Eigen::Vector2d> p(n);
  for (auto& q : p) q = Eigen::Vector2d(ux(rng), uy(rng));
  return p;
}

// Image 1 features at `points`; image 2 features at H(points) + shift, in shuffled
// order, with the same descriptors (so mutual NN pairs exactly the true points).
void GroundTruthPair(const Eigen::Matrix3d& H, const std::vector<Eigen::Vector2d>& points,
                     const Eigen::Vector2d& shift, ImageFeatures* f1, ImageFeatures* f2,
                     uint32_t seed) {
  const int n = static_cast<int>(points.size());
  const FeatureDescriptors d = RandomDescriptors(n, 64, seed);
  std::vector<int> perm(n);
  std::iota(perm.begin(), perm.end(), 0);
  std::shuffle(perm.begin(), perm.end(), std::mt19937(seed + 1));
  f1->keypoints.clear();
  f2->keypoints.assign(n, FeatureKeypoint());
  f1->descriptors = d;
  f2->descriptors.resize(n, 64);
  for (int i = 0; i < n; ++i) {
    f1->keypoints.push_back(ColmapKeypoint(points[i], static_cast<float>(n - i)));
    f2->keypoints[perm[i]] = ColmapKeypoint(Apply(H, points[i]) + shift, static_cast<float>(n - i));
    f2->descriptors.row(perm[i]) = d.row(i);
  }
}

ImageFeatures Sized(int w, int h) {
  ImageFeatures f;
  f.width = w;
  f.height = h;
  return f;
}

TEST(HomographyEval, ColmapKeypointsAreShiftedToOpenCvPixels) {
  FeatureKeypoint k;
  k.x = 10.5f;
  k.y = 20.5f;
  EXPECT_EQ(ColmapToOpenCv(k), Eigen::Vector2d(10.0, 20.0));
  k.x = 0.5f;  // centre of the first pixel
  k.y = 0.0f;  // upper image edge
  EXPECT_EQ(ColmapToOpenCv(k), Eigen::Vector2d(0.0, -0.5));
}

// The sequence is written to disk in HPatches layout and read back, so the
// homography that scores the pair is the one parsed from H_1_2.
TEST(HomographyEval, PerfectMatcherScoresOneAtEveryThreshold) {
  const std::string dir = kTmp + "/v_perfect";
  const cv::Mat image1 = testing::RandomTexture(320, 240, 1);
  const Eigen::Matrix3d H_true = testing::MildHomography(320, 240, 10, 1.1, 2e-4);
  testing::WriteSequence(dir, image1, {H_true});
  HomographyDatasetOptions dataset_options;
  dataset_options.num_images = 2;
  const HomographySequence seq = ReadHomographySequence(dir, dataset_options);
  ASSERT_EQ(seq.num_images(), 2);
  EXPECT_TRUE(seq.homographies[1].isApprox(H_true, 1e-12));

  ImageFeatures f1 = Sized(seq.widths[0], seq.heights[0]);
  ImageFeatures f2 = Sized(seq.widths[1], seq.heights[1]);
  GroundTruthPair(H_true, RandomPoints(200, 320, 240, 60, 2), Eigen::Vector2d::Zero(), &f1, &f2, 3);

  const HomographyEvalOptions options;
  const PairMetrics m = EvaluatePair(seq.homographies[1], f1, f2, 200, options);
  EXPECT_EQ(m.num_matches, 200);
  ASSERT_EQ(m.mma.size(), 10u);
  for (size_t t = 0; t < 10; ++t) {
    EXPECT_DOUBLE_EQ(m.mma[t], 1.0) << "threshold " << options.thresholds[t];
    EXPECT_DOUBLE_EQ(m.paper_mma[t], 1.0) << "threshold " << options.thresholds[t];
    EXPECT_EQ(m.num_correct[t], 200);
  }
  EXPECT_EQ(m.num_common1, 200);
  EXPECT_EQ(m.num_common2, 200);
  EXPECT_DOUBLE_EQ(m.repeatability, 1.0);
}

TEST(HomographyEval, ShiftedMatcherScoresZeroBelowItsShiftAndOneAbove) {
  const Eigen::Matrix3d H = testing::MildHomography(320, 240, -15, 0.9, 0);
  ImageFeatures f1 = Sized(320, 240), f2 = Sized(320, 240);
  // A 12 px grid: after the 0.9 zoom no point lies within 3 px of a neighbour's shift.
  std::vector<Eigen::Vector2d> grid;
  for (int i = 0; i < 150; ++i) grid.emplace_back(60 + 12 * (i % 15), 60 + 12 * (i / 15));
  GroundTruthPair(H, grid, Eigen::Vector2d(3.5, 0), &f1, &f2, 5);
  const HomographyEvalOptions options;
  const PairMetrics m = EvaluatePair(H, f1, f2, 150, options);
  EXPECT_EQ(m.num_matches, 150);
  for (size_t t = 0; t < options.thresholds.size(); ++t) {
    const double expected = options.thresholds[t] < 3.5 ? 0.0 : 1.0;
    EXPECT_DOUBLE_EQ(m.mma[t], expected) << "threshold " << options.thresholds[t];
    EXPECT_DOUBLE_EQ(m.paper_mma[t], expected) << "threshold " << options.thresholds[t];
  }
  // 3.5 px is beyond the 3 px repeatability threshold too.
  EXPECT_EQ(m.num_repeated, 0);
  EXPECT_DOUBLE_EQ(m.repeatability, 0.0);
}

TEST(HomographyEval, RepeatabilityOfPlantedPoints) {
  const Eigen::Matrix3d H = testing::MildHomography(400, 300, 5, 1.0, 0);
  // 50 points on a 20 px grid (no two within 3 px of each other), all seen by both images.
  std::vector<Eigen::Vector2d> grid;
  for (int i = 0; i < 50; ++i) grid.emplace_back(100 + 20 * (i % 10), 100 + 20 * (i / 10));
  ImageFeatures f1 = Sized(400, 300), f2 = Sized(400, 300);
  f1.descriptors = RandomDescriptors(55, 32, 6);
  f2.descriptors = RandomDescriptors(50, 32, 7);
  for (int i = 0; i < 50; ++i) {
    f1.keypoints.push_back(ColmapKeypoint(grid[i], 1.0f));
    Eigen::Vector2d q = Apply(H, grid[i]);
    if (i % 5 == 0) q += Eigen::Vector2d(10, 10);  // 10 of them moved 14 px away
    f2.keypoints.push_back(ColmapKeypoint(q, 1.0f));
  }
  // 5 more in image 1 whose projection leaves image 2: outside the common region.
  for (int i = 0; i < 5; ++i) {
    f1.keypoints.push_back(ColmapKeypoint(Eigen::Vector2d(395 + 0.5 * i, 5 + 10 * i), 0.5f));
  }
  const Eigen::Matrix3d H_shift = (Eigen::Matrix3d() << 1, 0, 30, 0, 1, 0, 0, 0, 1).finished() * H;
  // Re-plant image 2 for H_shift so that the 5 extra points project past the right edge.
  for (int i = 0; i < 50; ++i) {
    Eigen::Vector2d q = Apply(H_shift, grid[i]);
    if (i % 5 == 0) q += Eigen::Vector2d(10, 10);
    f2.keypoints[i] = ColmapKeypoint(q, 1.0f);
  }
  const PairMetrics m = EvaluatePair(H_shift, f1, f2, 1000, HomographyEvalOptions());
  EXPECT_EQ(m.num_keypoints1, 55);
  EXPECT_EQ(m.num_common1, 50);
  EXPECT_EQ(m.num_common2, 50);
  EXPECT_EQ(m.num_repeated, 40);
  EXPECT_DOUBLE_EQ(m.repeatability, 0.8);
}

// Homographies act on OpenCV pixels; keypoints are COLMAP's (+0.5). Under a 3x zoom a
// missing conversion errs by 0.5 * (3 - 1) = 1 px per axis, 1.41 px in all.
TEST(HomographyEval, ColmapConventionIsConvertedBeforeTheHomography) {
  const Eigen::Matrix3d H = Eigen::Vector3d(3, 3, 1).asDiagonal();
  const std::vector<Eigen::Vector2d> points = RandomPoints(80, 100, 100, 5, 8);
  ImageFeatures f1 = Sized(100, 100), f2 = Sized(300, 300);
  GroundTruthPair(H, points, Eigen::Vector2d::Zero(), &f1, &f2, 9);
  HomographyEvalOptions options;
  options.thresholds = {1.0, 1.5};
  PairMetrics m = EvaluatePair(H, f1, f2, 80, options);
  EXPECT_DOUBLE_EQ(m.mma[0], 1.0);
  EXPECT_DOUBLE_EQ(m.mma[1], 1.0);

  // The same points written as if the homography acted on COLMAP coordinates.
  for (int i = 0; i < 80; ++i) {
    // f2 is shuffled; find the row whose descriptor equals f1's row i.
    for (size_t j = 0; j < f2.keypoints.size(); ++j) {
      if (f2.descriptors.row(j) == f1.descriptors.row(i)) {
        f2.keypoints[j].x = 3 * f1.keypoints[i].x;
        f2.keypoints[j].y = 3 * f1.keypoints[i].y;
      }
    }
  }
  m = EvaluatePair(H, f1, f2, 80, options);
  EXPECT_DOUBLE_EQ(m.mma[0], 0.0);  // 1.41 px off
  EXPECT_DOUBLE_EQ(m.mma[1], 1.0);
}

// D2-Net counts a match correct at distance <= t: exactly 3 px is correct at 3 px.
TEST(HomographyEval, ThresholdsAreInclusive) {
  std::vector<Eigen::Vector2d> grid;  // integer positions: every distance is exact
  for (int i = 0; i < 20; ++i) grid.emplace_back(10 + 10 * (i % 5), 10 + 10 * (i / 5));
  ImageFeatures f1 = Sized(100, 100), f2 = Sized(100, 100);
  GroundTruthPair(Eigen::Matrix3d::Identity(), grid, Eigen::Vector2d(3, 0), &f1, &f2, 17);
  HomographyEvalOptions options;
  options.thresholds = {2.5, 3, 3.5};
  const PairMetrics m = EvaluatePair(Eigen::Matrix3d::Identity(), f1, f2, 20, options);
  EXPECT_EQ(m.num_correct, (std::vector<int>{0, 20, 20}));
  EXPECT_EQ(m.num_repeated, 20);  // repeatability threshold 3 px, inclusive too
}

TEST(HomographyEval, TopNByScoreAndPaperMmaOverTheBudget) {
  const Eigen::Matrix3d H = testing::MildHomography(320, 240, 3, 1.0, 0);
  ImageFeatures f1 = Sized(320, 240), f2 = Sized(320, 240);
  GroundTruthPair(H, RandomPoints(100, 320, 240, 50, 10), Eigen::Vector2d::Zero(), &f1, &f2, 11);
  for (auto& k : f1.keypoints) k.score += 1000;  // the true points are the strongest
  for (auto& k : f2.keypoints) k.score += 1000;
  // 100 weak distractors in each image with unrelated descriptors and positions.
  const FeatureDescriptors extra1 = RandomDescriptors(100, 64, 12), extra2 = RandomDescriptors(100, 64, 13);
  const std::vector<Eigen::Vector2d> p1 = RandomPoints(100, 320, 240, 5, 14);
  const std::vector<Eigen::Vector2d> p2 = RandomPoints(100, 320, 240, 5, 15);
  // Interleave so that the cut cannot work by position in the list.
  ImageFeatures g1 = Sized(320, 240), g2 = Sized(320, 240);
  g1.descriptors.resize(200, 64);
  g2.descriptors.resize(200, 64);
  for (int i = 0; i < 100; ++i) {
    g1.keypoints.push_back(ColmapKeypoint(p1[i], static_cast<float>(i)));
    g1.descriptors.row(2 * i) = extra1.row(i);
    g1.keypoints.push_back(f1.keypoints[i]);
    g1.descriptors.row(2 * i + 1) = f1.descriptors.row(i);
    g2.keypoints.push_back(f2.keypoints[i]);
    g2.descriptors.row(2 * i) = f2.descriptors.row(i);
    g2.keypoints.push_back(ColmapKeypoint(p2[i], static_cast<float>(i)));
    g2.descriptors.row(2 * i + 1) = extra2.row(i);
  }
  const HomographyEvalOptions options;
  PairMetrics m = EvaluatePair(H, g1, g2, 100, options);
  EXPECT_EQ(m.num_returned1, 200);
  EXPECT_EQ(m.num_keypoints1, 100);
  EXPECT_EQ(m.num_keypoints2, 100);
  EXPECT_EQ(m.num_matches, 100);
  EXPECT_DOUBLE_EQ(m.mma[0], 1.0);
  EXPECT_DOUBLE_EQ(m.paper_mma[0], 1.0);

  // Budget 400 keeps everything: the 100 true pairs still match, over N = 400.
  m = EvaluatePair(H, g1, g2, 400, options);
  EXPECT_EQ(m.num_keypoints1, 200);
  EXPECT_GE(m.num_correct[0], 100);
  EXPECT_GT(m.num_matches, 100);
  EXPECT_LT(m.mma[0], 1.0);
  for (size_t t = 0; t < options.thresholds.size(); ++t) {
    EXPECT_DOUBLE_EQ(m.paper_mma[t], m.num_correct[t] / 400.0);
    EXPECT_DOUBLE_EQ(m.mma[t], static_cast<double>(m.num_correct[t]) / m.num_matches);
  }
}

TEST(HomographyEval, SelectTopKeypointsIsStableOnTies) {
  FeatureKeypoints k(5);
  const float scores[] = {1, 3, 3, 0, 2};
  for (int i = 0; i < 5; ++i) k[i].score = scores[i];
  EXPECT_EQ(SelectTopKeypoints(k, 3), (std::vector<int>{1, 2, 4}));
  EXPECT_EQ(SelectTopKeypoints(k, 10), (std::vector<int>{1, 2, 4, 0, 3}));
}

TEST(HomographyEval, PairWithoutMatchesScoresZeroNotNaN) {
  ImageFeatures f1 = Sized(100, 100), f2 = Sized(100, 100);
  f1.keypoints.push_back(ColmapKeypoint(Eigen::Vector2d(50, 50), 1));
  f1.descriptors = RandomDescriptors(1, 8, 16);
  const PairMetrics m =
      EvaluatePair(Eigen::Matrix3d::Identity(), f1, f2, 10, HomographyEvalOptions());
  EXPECT_EQ(m.num_matches, 0);
  EXPECT_EQ(m.mma[4], 0.0);
  EXPECT_EQ(m.paper_mma[4], 0.0);
  EXPECT_EQ(m.repeatability, 0.0);
}

TEST(HomographyEval, BadInputsAreErrors) {
  ImageFeatures f1 = Sized(100, 100), f2 = Sized(100, 100);
  const HomographyEvalOptions options;
  EXPECT_THROW(EvaluatePair(Eigen::Matrix3d::Identity(), f1, f2, 0, options), Error);
  f1.keypoints.resize(3);  // 3 keypoints, 0 descriptors
  EXPECT_THROW(EvaluatePair(Eigen::Matrix3d::Identity(), f1, f2, 10, options), Error);
  HomographyEvalOptions bad;
  bad.thresholds = {3, 2};
  try {
    bad.Check();
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("thresholds"), std::string::npos);
  }
  // The evaluation's default matcher is mutual NN without a ratio test.
  EXPECT_TRUE(options.matching.cross_check);
  EXPECT_EQ(options.matching.max_ratio, 1.0);
}

TEST(HomographyEval, GroupAndThresholdBookkeeping) {
  HomographyEvalOptions options;
  options.thresholds = {2, 5};
  std::vector<FeaturesPair> pairs;
  auto add = [&](const std::string& seq, const std::string& group, double shift, uint32_t seed) {
    FeaturesPair p;
    p.sequence = seq;
    p.group = group;
    p.image2 = static_cast<int>(pairs.size()) + 2;
    p.H_1_2 = testing::MildHomography(200, 200, seed, 1.0, 0);
    p.features1 = Sized(200, 200);
    p.features2 = Sized(200, 200);
    GroundTruthPair(p.H_1_2, RandomPoints(40, 200, 200, 40, seed), Eigen::Vector2d(shift, 0),
                    &p.features1, &p.features2, seed + 100);
    pairs.push_back(p);
  };
  add("x_one", "x", 0.0, 1);
  add("i_one", "illumination", 3.0, 2);  // wrong at 2 px, right at 5 px
  add("v_one", "viewpoint", 0.0, 3);
  add("v_two", "viewpoint", 3.0, 4);
  add("j_one", "JPEG", 0.0, 6);
  add("b_one", "blur", 0.0, 5);

  const HomographyEvalSummary s = EvaluateHomographyPairs(pairs, 40, options);
  ASSERT_EQ(s.pairs.size(), 6u);
  EXPECT_EQ(s.pairs[3].sequence, "v_two");
  EXPECT_EQ(s.pairs[3].image2, 5);
  std::vector<std::string> names;
  for (const auto& g : s.groups) names.push_back(g.group);
  EXPECT_EQ(names, (std::vector<std::string>{"viewpoint", "illumination", "blur", "JPEG", "x",
                                             "overall"}));
  EXPECT_EQ(s.FindGroup("viewpoint")->num_pairs, 2);
  EXPECT_EQ(s.overall().num_pairs, 6);
  EXPECT_EQ(s.FindGroup("nope"), nullptr);
  EXPECT_EQ(s.ThresholdIndex(5), 1);
  EXPECT_EQ(s.ThresholdIndex(3), -1);
  EXPECT_DOUBLE_EQ(s.FindGroup("viewpoint")->mma[0], 0.5);
  EXPECT_DOUBLE_EQ(s.FindGroup("viewpoint")->mma[1], 1.0);
  EXPECT_DOUBLE_EQ(s.FindGroup("illumination")->mma[0], 0.0);
  EXPECT_DOUBLE_EQ(s.FindGroup("x")->mma[0], 1.0);
  EXPECT_DOUBLE_EQ(s.overall().mma[0], 4.0 / 6.0);
  EXPECT_DOUBLE_EQ(s.overall().mma[1], 1.0);
  EXPECT_DOUBLE_EQ(s.overall().num_correct[0], 4 * 40 / 6.0);
  EXPECT_DOUBLE_EQ(s.overall().num_keypoints, 40);

  pairs[0].group = "overall";
  EXPECT_THROW(EvaluateHomographyPairs(pairs, 40, options), Error);
}

// A method that returns ground-truth keypoints for the generated sequences: the
// whole dataset path (reading, extraction, pairing, aggregation) must score 1.0.
class GroundTruthMethod : public LocalFeatureMethod {
 public:
  GroundTruthMethod(std::vector<Eigen::Vector2d> points, std::vector<Eigen::Matrix3d> H)
      : points_(std::move(points)), H_(std::move(H)),
        descriptors_(RandomDescriptors(static_cast<int>(points_.size()), 32, 77)) {}
  std::string name() const override { return "ground_truth"; }
  std::string description() const override { return "test"; }
  void Extract(const std::string& image_path, int max_features, FeatureKeypoints* keypoints,
               FeatureDescriptors* descriptors) override {
    const int k = std::stoi(std::filesystem::path(image_path).stem().string());
    keypoints->clear();
    for (size_t i = 0; i < points_.size(); ++i) {
      const Eigen::Vector2d q = k == 1 ? points_[i] : Apply(H_[k - 2], points_[i]);
      keypoints->push_back(ColmapKeypoint(q, static_cast<float>(i)));
    }
    *descriptors = descriptors_;
    ++calls;
  }
  int calls = 0;

 private:
  std::vector<Eigen::Vector2d> points_;
  std::vector<Eigen::Matrix3d> H_;
  FeatureDescriptors descriptors_;
};

TEST(HomographyEval, DatasetWithAGroundTruthMethodScoresOne) {
  const std::string root = kTmp + "/dataset";
  std::filesystem::remove_all(root);
  const std::vector<Eigen::Matrix3d> H = {testing::MildHomography(160, 120, 8, 1.05, 1e-4),
                                          testing::MildHomography(160, 120, -6, 0.95, 0)};
  testing::WriteSequence(root + "/v_synth", testing::RandomTexture(160, 120, 20), H, ".ppm");
  testing::WriteSequence(root + "/i_synth", testing::RandomTexture(160, 120, 21), H, ".jpg");
  GroundTruthMethod method(RandomPoints(60, 160, 120, 30, 22), H);

  DatasetEvalOptions options;
  options.dataset.num_images = 3;
  const HomographyEvalResult r = EvaluateDataset(root, {&method}, {30, 60}, options);
  ASSERT_EQ(r.sequences.size(), 2u);
  EXPECT_EQ(r.sequences[0].name, "i_synth");
  EXPECT_EQ(method.calls, 2 * 2 * 3);  // budgets x sequences x images
  ASSERT_EQ(r.runs.size(), 2u);
  EXPECT_EQ(r.runs[0].budget, 30);
  EXPECT_EQ(r.runs[1].budget, 60);
  for (const MethodRun& run : r.runs) {
    ASSERT_EQ(run.summary.pairs.size(), 4u);
    EXPECT_EQ(run.summary.pairs[1].sequence, "i_synth");
    EXPECT_EQ(run.summary.pairs[1].image2, 3);
    EXPECT_EQ(run.summary.groups.size(), 3u);
    EXPECT_EQ(run.summary.groups[0].group, "viewpoint");
    for (const auto& g : run.summary.groups) {
      for (double v : g.mma) EXPECT_DOUBLE_EQ(v, 1.0) << run.budget << " " << g.group;
      for (double v : g.paper_mma) EXPECT_DOUBLE_EQ(v, 1.0) << run.budget << " " << g.group;
      EXPECT_DOUBLE_EQ(g.num_keypoints, run.budget);
      EXPECT_DOUBLE_EQ(g.num_returned, 60);
    }
  }
}

}  // namespace
}  // namespace hddnet
