#include "matching/matcher.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <numeric>
#include <random>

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
// summation order, so a blocked GEMM and a plain loop must agree bit for bit,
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
