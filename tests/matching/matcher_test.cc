#include "matching/matcher.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <string>

#include "util/error.h"

namespace hddnet {
namespace {

using Matches = std::vector<std::pair<uint32_t, uint32_t>>;

FeatureDescriptors RandomUnitRows(int n, int d, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> normal;
  FeatureDescriptors m(n, d);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < d; ++j) m(i, j) = normal(rng);
    m.row(i).normalize();
  }
  return m;
}

// Components k/16, |k| <= 4: every dot product is exact in float whatever the
// summation order, so the blocked SIMD kernels and a plain loop must agree bit for bit,
// ties included.
FeatureDescriptors ExactRows(int n, int d, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> k(-4, 4);
  FeatureDescriptors m(n, d);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < d; ++j) m(i, j) = k(rng) / 16.0f;
  return m;
}

// Reference: plain loops over every pair, the same rules spelled out directly.
Matches BruteForce(const FeatureDescriptors& d1, const FeatureDescriptors& d2,
                   const MatchingOptions& o) {
  auto dot = [&](int i, int j) {
    float s = 0;
    for (int k = 0; k < d1.cols(); ++k) s += d1(i, k) * d2(j, k);
    return s;
  };
  Matches out;
  for (int i = 0; i < d1.rows(); ++i) {
    int best = -1;
    float best_dot = 0, second_dot = -1e30f;
    for (int j = 0; j < d2.rows(); ++j) {
      const float v = dot(i, j);
      if (best < 0 || v > best_dot) {
        if (best >= 0) second_dot = best_dot;
        best_dot = v;
        best = j;
      } else if (v > second_dot) {
        second_dot = v;
      }
    }
    const double bd = DescriptorDistance(best_dot);
    if (o.max_distance >= 0 && bd > o.max_distance) continue;
    if (o.max_ratio < 1 && d2.rows() > 1 && bd >= o.max_ratio * DescriptorDistance(second_dot))
      continue;
    if (o.cross_check) {
      int back = -1;
      float back_dot = 0;
      for (int r = 0; r < d1.rows(); ++r) {
        const float v = dot(r, best);
        if (back < 0 || v > back_dot) {
          back_dot = v;
          back = r;
        }
      }
      if (back != i) continue;
    }
    out.emplace_back(i, best);
  }
  return out;
}

TEST(Matcher, MutualNearestNeighboursRecoverAPermutation) {
  const FeatureDescriptors d1 = RandomUnitRows(300, 128, 1);
  std::vector<int> perm(300);
  std::iota(perm.begin(), perm.end(), 0);
  std::shuffle(perm.begin(), perm.end(), std::mt19937(7));
  FeatureDescriptors d2(300, 128);
  for (int i = 0; i < 300; ++i) d2.row(perm[i]) = d1.row(i);  // d1 row i is d2 row perm[i]

  MatchingOptions options;
  options.max_ratio = 1.0;
  options.block_size = 64;  // several blocks in both directions
  const Matches m = MatchDescriptors(d1, d2, options);
  ASSERT_EQ(m.size(), 300u);
  for (size_t i = 0; i < m.size(); ++i) {
    EXPECT_EQ(m[i].first, i);
    EXPECT_EQ(m[i].second, static_cast<uint32_t>(perm[i]));
  }
}

TEST(Matcher, RatioTestRejectsAmbiguousRows) {
  FeatureDescriptors d2 = RandomUnitRows(10, 32, 2);
  // u: a unit direction orthogonal to d2 row 0, so that angles in the plane are exact.
  Eigen::RowVectorXf u = d2.row(5) - d2.row(5).dot(d2.row(0)) * d2.row(0);
  u.normalize();
  // d2 row 1 lies 11.3 deg from row 0; the query lies 5.1 deg from row 0 and 6.2 deg
  // from row 1: nearest / second nearest = 0.83, ambiguous at max_ratio 0.8.
  d2.row(1) = (d2.row(0) + 0.2f * u).normalized();
  FeatureDescriptors d1(2, 32);
  d1.row(0) = (d2.row(0) + 0.09f * u).normalized();
  d1.row(1) = d2.row(7);  // unique
  MatchingOptions options;
  options.cross_check = false;
  options.max_ratio = 0.8;
  EXPECT_EQ(MatchDescriptors(d1, d2, options), (Matches{{1, 7}}));
  options.max_ratio = 1.0;  // disabled: both rows match their nearest neighbour
  EXPECT_EQ(MatchDescriptors(d1, d2, options), (Matches{{0, 0}, {1, 7}}));
}

TEST(Matcher, CrossCheckKeepsOnlyMutualPairs) {
  FeatureDescriptors d2 = RandomUnitRows(5, 16, 3);
  FeatureDescriptors d1(2, 16);
  d1.row(0) = (d2.row(2) + 0.05f * d2.row(4)).normalized();
  d1.row(1) = (d2.row(2) + 0.30f * d2.row(4)).normalized();  // also nearest to d2 row 2, but farther
  MatchingOptions options;
  options.max_ratio = 1.0;
  options.cross_check = false;
  EXPECT_EQ(MatchDescriptors(d1, d2, options), (Matches{{0, 2}, {1, 2}}));
  options.cross_check = true;
  EXPECT_EQ(MatchDescriptors(d1, d2, options), (Matches{{0, 2}}));
}

TEST(Matcher, MaxDistanceRejectsFarMatches) {
  const FeatureDescriptors d2 = RandomUnitRows(4, 8, 4);
  FeatureDescriptors d1(2, 8);
  d1.row(0) = d2.row(1);                                      // distance 0
  d1.row(1) = (d2.row(3) + 0.8f * d2.row(0)).normalized();  // clearly above 0.1
  MatchingOptions options;
  options.max_ratio = 1.0;
  options.cross_check = false;
  options.max_distance = 0.1;
  const Matches m = MatchDescriptors(d1, d2, options);
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m[0], (std::pair<uint32_t, uint32_t>{0, 1}));
}

TEST(Matcher, BlockedEqualsBruteForceWhateverBlocksAndThreads) {
  const FeatureDescriptors d1 = ExactRows(157, 16, 5);
  const FeatureDescriptors d2 = ExactRows(211, 16, 6);
  for (bool cross_check : {false, true}) {
    for (double ratio : {1.0, 0.9}) {
      MatchingOptions options;
      options.cross_check = cross_check;
      options.max_ratio = ratio;
      const Matches expected = BruteForce(d1, d2, options);
      ASSERT_FALSE(expected.empty());
      for (int block : {1, 7, 64, 4096}) {
        for (int threads : {1, 3}) {
          options.block_size = block;
          options.num_threads = threads;
          EXPECT_EQ(MatchDescriptors(d1, d2, options), expected)
              << "cross_check " << cross_check << " ratio " << ratio << " block " << block
              << " threads " << threads;
        }
      }
    }
  }
}

// ---------------------------------------------------------------------------------------
// The SIMD kernels against a reference that shares no code with them: the full matrix of
// dot products, then for each row the first column of largest dot, the second best as the
// largest dot of every other column, and for each column the first row of largest dot.

// Every kernel this CPU runs (the generic one always).
std::vector<MatcherSimd> SupportedKernels() {
  std::vector<MatcherSimd> out;
  for (auto k : {MatcherSimd::kGeneric, MatcherSimd::kAvx2, MatcherSimd::kAvx512}) {
    if (MatcherSimdSupported(k)) out.push_back(k);
  }
  return out;
}

enum class DotOrder { kFused, kSeparate };

// Sum over k in increasing order from 0, as the kernels do: std::fma (AVX2, AVX-512) or a
// rounded product then a sum (volatile keeps the compiler from fusing them).
Eigen::MatrixXf DotMatrix(const FeatureDescriptors& d1, const FeatureDescriptors& d2,
                          DotOrder order) {
  Eigen::MatrixXf dots(d1.rows(), d2.rows());
  for (int i = 0; i < d1.rows(); ++i) {
    for (int j = 0; j < d2.rows(); ++j) {
      float s = 0;
      for (int k = 0; k < d1.cols(); ++k) {
        if (order == DotOrder::kFused) {
          s = std::fma(d1(i, k), d2(j, k), s);
        } else {
          volatile float p = d1(i, k) * d2(j, k);
          s = s + p;
        }
      }
      dots(i, j) = s;
    }
  }
  return dots;
}

Matches ReferenceMatches(const Eigen::MatrixXf& dots, const MatchingOptions& o) {
  Matches out;
  const int n1 = static_cast<int>(dots.rows()), n2 = static_cast<int>(dots.cols());
  for (int i = 0; i < n1; ++i) {
    int best = 0;
    for (int j = 1; j < n2; ++j) {
      if (dots(i, j) > dots(i, best)) best = j;
    }
    float second = -std::numeric_limits<float>::infinity();
    for (int j = 0; j < n2; ++j) {
      if (j != best) second = std::max(second, dots(i, j));
    }
    const double best_dist = DescriptorDistance(dots(i, best));
    if (o.max_distance >= 0 && best_dist > o.max_distance) continue;
    if (o.max_ratio < 1 && n2 > 1 && best_dist >= o.max_ratio * DescriptorDistance(second)) continue;
    if (o.cross_check) {
      int back = 0;
      for (int r = 1; r < n1; ++r) {
        if (dots(r, best) > dots(back, best)) back = r;
      }
      if (back != i) continue;
    }
    out.emplace_back(i, best);
  }
  return out;
}

// Pairs of equal rows in image 2 (ties for a row's best) at distances that put the two in
// the same SIMD vector, the next vector of the same lane, the next panel and other blocks;
// image-1 rows copied from image 2 (clear nearest neighbours, so that matches exist, some
// of them tied); and pairs of equal rows in image 1 (ties for a column's best).
void PlantTies(FeatureDescriptors* d1, FeatureDescriptors* d2) {
  const int n1 = static_cast<int>(d1->rows()), n2 = static_cast<int>(d2->rows());
  for (auto [from, to] : std::vector<std::pair<int, int>>{
           {0, 1}, {5, 21}, {10, 74}, {15, 16}, {20, n2 - 1}, {25, 130}, {30, 31}, {35, 99}}) {
    if (to < n2) d2->row(to) = d2->row(from);
  }
  for (int i = 0; i < n1 / 2; ++i) d1->row(i) = d2->row((5 * i) % n2);
  for (auto [from, to] : std::vector<std::pair<int, int>>{
           {1, 2}, {3, 9}, {4, n1 - 1}, {6, 70}, {7, 8}, {11, 140}}) {
    if (to < n1) d1->row(to) = d1->row(from);
  }
}

std::string Describe(MatcherSimd k, const MatchingOptions& o) {
  return std::string(MatcherSimdName(k)) + " cross_check " + std::to_string(o.cross_check) +
         " max_ratio " + std::to_string(o.max_ratio) + " max_distance " +
         std::to_string(o.max_distance) + " block " + std::to_string(o.block_size) +
         " threads " + std::to_string(o.num_threads);
}

TEST(Matcher, KernelsEqualReferenceWithPlantedTies) {
  // Exact dot products (ExactRows), so every kernel must agree with the reference bit for
  // bit: the planted ties are real ties for all of them.
  FeatureDescriptors d1 = ExactRows(157, 16, 11);
  FeatureDescriptors d2 = ExactRows(203, 16, 12);
  PlantTies(&d1, &d2);
  const Eigen::MatrixXf dots = DotMatrix(d1, d2, DotOrder::kSeparate);
  ASSERT_TRUE(dots == DotMatrix(d1, d2, DotOrder::kFused));  // exact: order cannot matter

  for (bool cross_check : {false, true}) {
    for (double ratio : {1.0, 0.9}) {
      for (double max_distance : {-1.0, 0.9}) {
        MatchingOptions options;
        options.cross_check = cross_check;
        options.max_ratio = ratio;
        options.max_distance = max_distance;
        const Matches expected = ReferenceMatches(dots, options);
        ASSERT_FALSE(expected.empty());
        if (max_distance >= 0) {  // the option must matter here
          MatchingOptions off = options;
          off.max_distance = -1;
          ASSERT_NE(expected, ReferenceMatches(dots, off));
        }
        for (MatcherSimd kernel : SupportedKernels()) {
          for (int block : {1, 5, 6, 7, 64, 65, 256, 4096}) {
            for (int threads : {1, 2, 3}) {
              options.block_size = block;
              options.num_threads = threads;
              EXPECT_EQ(MatchDescriptors(d1, d2, options, kernel), expected)
                  << Describe(kernel, options);
            }
          }
        }
      }
    }
  }
}

TEST(Matcher, PlantedTiesGoToTheSmallerIndex) {
  // The reference's tie rules, spelled out on the planted pairs (so that a reference with
  // the wrong rule cannot pass the test above unnoticed).
  FeatureDescriptors d1 = ExactRows(157, 16, 11);
  FeatureDescriptors d2 = ExactRows(203, 16, 12);
  PlantTies(&d1, &d2);
  // The planted copies are the nearest neighbours (the rows are not unit vectors, so check).
  const Eigen::MatrixXf dots = DotMatrix(d1, d2, DotOrder::kSeparate);
  ASSERT_EQ(dots(0, 0), dots.row(0).maxCoeff());
  ASSERT_EQ(dots(0, 1), dots(0, 0));
  ASSERT_EQ(dots(1, 5), dots.row(1).maxCoeff());
  ASSERT_EQ(dots(1, 21), dots(1, 5));
  ASSERT_EQ(dots(2, 5), dots.col(5).maxCoeff());
  ASSERT_EQ(dots(1, 5), dots(2, 5));
  MatchingOptions options;
  options.max_ratio = 1.0;
  options.cross_check = false;
  const Matches m = MatchDescriptors(d1, d2, options);
  auto match_of = [&](uint32_t i) {
    for (const auto& p : m) {
      if (p.first == i) return static_cast<int64_t>(p.second);
    }
    return int64_t{-1};
  };
  // d1 row 0 = d2 rows 0 and 1; d1 row 1 = d2 rows 5 and 21; d1 row 2 = d1 row 1.
  EXPECT_EQ(match_of(0), 0);
  EXPECT_EQ(match_of(1), 5);
  EXPECT_EQ(match_of(2), 5);
  options.cross_check = true;
  const Matches mutual = MatchDescriptors(d1, d2, options);
  EXPECT_NE(std::find(mutual.begin(), mutual.end(), std::pair<uint32_t, uint32_t>{1, 5}),
            mutual.end());
  for (const auto& p : mutual) EXPECT_NE(p.first, 2u);  // column 5 goes to row 1
  options.max_ratio = 0.99;  // a tied best is its own second best: rejected
  for (const auto& p : MatchDescriptors(d1, d2, options)) {
    EXPECT_NE(p.first, 0u);
    EXPECT_NE(p.first, 1u);
  }
}

// Near-ties decided by the last bits of the dot products: the first `twins` rows of image 2
// come in pairs that differ by noise far below their rounding error, and image-1 rows are
// noisy copies of image-2 rows. A kernel summing in another order than the reference would
// pick the other twin somewhere.
void PlantNearTies(FeatureDescriptors* d1, FeatureDescriptors* d2, int twins, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.f, 1e-7f);
  for (int j = 1; j < twins; j += 2) {
    for (int k = 0; k < d2->cols(); ++k) (*d2)(j, k) = (*d2)(j - 1, k) + noise(rng);
  }
  for (int i = 0; i < d1->rows() / 2; ++i) {
    d1->row(i) = d2->row((3 * i) % d2->rows());
    for (int k = 0; k < d1->cols(); ++k) (*d1)(i, k) += 100 * noise(rng);
  }
}

TEST(Matcher, InexactDotsSameResultWhateverBlocksAndThreads) {
  // Inexact floats: the kernels must compute every dot product as the same ordered sum, so
  // the result is the same for all block sizes and thread counts; the fused kernels must
  // equal a reference that uses std::fma in that order.
  FeatureDescriptors d1 = RandomUnitRows(300, 64, 21);
  FeatureDescriptors d2 = RandomUnitRows(350, 64, 22);
  PlantNearTies(&d1, &d2, 200, 23);
  const Eigen::MatrixXf fused = DotMatrix(d1, d2, DotOrder::kFused);
  const Eigen::MatrixXf separate = DotMatrix(d1, d2, DotOrder::kSeparate);
  for (bool cross_check : {false, true}) {
    for (double ratio : {1.0, 0.8}) {
      MatchingOptions options;
      options.cross_check = cross_check;
      options.max_ratio = ratio;
      const Matches fused_expected = ReferenceMatches(fused, options);
      ASSERT_GT(fused_expected.size(), 20u);
      // The near-ties are real: the other summation order changes the nearest neighbours.
      if (ratio == 1.0) {
        ASSERT_NE(fused_expected, ReferenceMatches(separate, options));
      }
      for (MatcherSimd kernel : SupportedKernels()) {
        options.block_size = 256;
        options.num_threads = 1;
        const Matches first = MatchDescriptors(d1, d2, options, kernel);
        if (kernel != MatcherSimd::kGeneric) {
          EXPECT_EQ(first, fused_expected) << Describe(kernel, options);
        }
        for (int block : {1, 7, 64, 100, 4096}) {
          for (int threads : {1, 2, 3}) {
            options.block_size = block;
            options.num_threads = threads;
            EXPECT_EQ(MatchDescriptors(d1, d2, options, kernel), first) << Describe(kernel, options);
          }
        }
      }
    }
  }
}

TEST(Matcher, ColumnTiesAcrossThreadsGoToTheSmallerRow) {
  // Rows 5 and 2995 are both copies of image-2 row 0: the column's best is tied between the
  // first and the last strip, which two threads usually share out (dynamic scheduling, so
  // this is checked over several runs rather than in one).
  FeatureDescriptors d2 = RandomUnitRows(1000, 64, 51);
  FeatureDescriptors d1 = RandomUnitRows(3000, 64, 52);
  d1.row(5) = d2.row(0);
  d1.row(2995) = d2.row(0);
  MatchingOptions options;
  options.max_ratio = 1.0;
  options.block_size = 64;
  options.num_threads = 2;
  for (int run = 0; run < 10; ++run) {
    const Matches m = MatchDescriptors(d1, d2, options);
    EXPECT_NE(std::find(m.begin(), m.end(), std::pair<uint32_t, uint32_t>{5, 0}), m.end());
    EXPECT_EQ(std::find(m.begin(), m.end(), std::pair<uint32_t, uint32_t>{2995, 0}), m.end());
  }
}

TEST(Matcher, AllDotsNegative) {
  // Image 2 in the positive orthant, image 1 in the negative one: every dot product is
  // negative, so the zero padding past the last column (70 is no multiple of any panel)
  // must never be taken for a best or second best.
  FeatureDescriptors d2 = RandomUnitRows(70, 8, 41).cwiseAbs();
  FeatureDescriptors d1 = -RandomUnitRows(9, 8, 42).cwiseAbs();
  for (int i = 0; i < 9; ++i) d1.row(i) = -d2.row(7 * i);
  d1.row(2) = -d1.row(2).cwiseAbs();
  const Eigen::MatrixXf dots = DotMatrix(d1, d2, DotOrder::kSeparate);
  ASSERT_LT(dots.maxCoeff(), 0.f);
  for (MatcherSimd kernel : SupportedKernels()) {
    for (bool cross_check : {false, true}) {
      for (double ratio : {1.0, 0.999}) {
        MatchingOptions options;
        options.cross_check = cross_check;
        options.max_ratio = ratio;
        const Matches expected = ReferenceMatches(dots, options);
        ASSERT_FALSE(expected.empty());
        EXPECT_EQ(MatchDescriptors(d1, d2, options, kernel), expected) << Describe(kernel, options);
      }
    }
  }
}

TEST(Matcher, NaNDescriptorsAreNeverNearest) {
  // As in a scalar loop with strict comparisons: a NaN dot product never becomes a best,
  // second best or column best.
  FeatureDescriptors d2 = RandomUnitRows(70, 8, 31);
  d2.row(3).setConstant(std::numeric_limits<float>::quiet_NaN());
  FeatureDescriptors d1(4, 8);
  d1.row(0) = d2.row(3);  // all NaN: no match
  d1.row(1) = d2.row(10);
  d1.row(2) = d2.row(69);  // the last column, in the padded panel
  d1.row(3) = d2.row(0);
  for (MatcherSimd kernel : SupportedKernels()) {
    MatchingOptions options;
    EXPECT_EQ(MatchDescriptors(d1, d2, options, kernel), (Matches{{1, 10}, {2, 69}, {3, 0}}))
        << MatcherSimdName(kernel);
  }
}

TEST(Matcher, KernelNamesAndBestKernel) {
  EXPECT_TRUE(MatcherSimdSupported(MatcherSimd::kGeneric));
  EXPECT_TRUE(MatcherSimdSupported(BestMatcherSimd()));
  EXPECT_STREQ(MatcherSimdName(MatcherSimd::kAvx512), "avx512");
  EXPECT_STREQ(MatcherSimdName(MatcherSimd::kAvx2), "avx2");
  EXPECT_STREQ(MatcherSimdName(MatcherSimd::kGeneric), "generic");
  // The widest supported kernel is the default.
  if (MatcherSimdSupported(MatcherSimd::kAvx512)) {
    EXPECT_EQ(BestMatcherSimd(), MatcherSimd::kAvx512);
  }
}

TEST(Matcher, EmptyInputsAndDimensionMismatch) {
  const FeatureDescriptors d = RandomUnitRows(5, 8, 8);
  const FeatureDescriptors empty;
  MatchingOptions options;
  EXPECT_TRUE(MatchDescriptors(empty, d, options).empty());
  EXPECT_TRUE(MatchDescriptors(d, empty, options).empty());
  EXPECT_TRUE(MatchDescriptors(FeatureDescriptors(0, 128), d, options).empty());
  // A single candidate has no second nearest: the ratio test cannot reject it.
  EXPECT_EQ(MatchDescriptors(d.topRows(1), d.topRows(1), options), (Matches{{0, 0}}));
  const FeatureDescriptors other = RandomUnitRows(5, 16, 9);
  try {
    MatchDescriptors(d, other, options);
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("8"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("16"), std::string::npos) << e.what();
  }
}

TEST(Matcher, CheckNamesTheBadOption) {
  MatchingOptions options;
  options.max_ratio = 1.5;
  try {
    options.Check();
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("max_ratio"), std::string::npos);
  }
  options = MatchingOptions();
  options.num_threads = 0;
  EXPECT_THROW(options.Check(), Error);
  options = MatchingOptions();
  options.block_size = 0;
  EXPECT_THROW(options.Check(), Error);
  EXPECT_NO_THROW(MatchingOptions().Check());
}

}  // namespace
}  // namespace hddnet
