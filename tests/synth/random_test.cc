#include "synth/random.h"

#include <gtest/gtest.h>

#include <set>

namespace hddnet {
namespace synth {
namespace {

TEST(SynthRandom, SameSeedSameStreamAndRangesHold) {
  Random a(42), b(42), c(43);
  bool differs = false;
  for (int i = 0; i < 1000; ++i) {
    const double x = a.Uniform();
    EXPECT_EQ(x, b.Uniform());
    differs |= x != c.Uniform();
    EXPECT_GE(x, 0.0);
    EXPECT_LT(x, 1.0);
  }
  EXPECT_TRUE(differs);
  std::set<int> seen;
  for (int i = 0; i < 2000; ++i) {
    const int v = a.UniformInt(-2, 3);
    EXPECT_GE(v, -2);
    EXPECT_LE(v, 3);
    seen.insert(v);
    const double l = a.LogUniform(2, 50);
    EXPECT_GE(l, 2);
    EXPECT_LE(l, 50);
  }
  EXPECT_EQ(seen.size(), 6u);  // every value of the inclusive range occurs
}

TEST(SynthRandom, MapsTheStandardEngineExplicitly) {
  // The stream is std::mt19937's (specified by the standard), mapped by our arithmetic,
  // not by an implementation-defined distribution.
  Random r(1234u);
  std::mt19937 reference(1234u);
  for (int i = 0; i < 10; ++i) EXPECT_EQ(r.Uniform(), reference() / 4294967296.0);
  EXPECT_EQ(r.UniformInt(0, 9), static_cast<int>(reference() / 4294967296.0 * 10));
}

TEST(SynthRandom, MixSeedSeparatesIndices) {
  std::set<uint32_t> seeds;
  for (uint32_t s = 0; s < 10; ++s) {
    for (uint64_t i = 0; i < 100; ++i) seeds.insert(MixSeed(s, i));
  }
  EXPECT_EQ(seeds.size(), 1000u);
  EXPECT_EQ(MixSeed(7, 3), MixSeed(7, 3));
}

}  // namespace
}  // namespace synth
}  // namespace hddnet
