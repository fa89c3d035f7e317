#include "util/shard.h"

#include <gtest/gtest.h>

#include <string>

#include "util/error.h"

namespace hddnet {
namespace {

TEST(Shard, ParsesKOverNAndRejectsTheRest) {
  const Shard all = Shard::Parse("", "--shard");
  EXPECT_FALSE(all.Active());
  EXPECT_TRUE(all.OwnsImage("a.jpg"));
  const Shard s = Shard::Parse(" 2/5 ", "--shard");
  EXPECT_EQ(s.index, 2);
  EXPECT_EQ(s.count, 5);
  EXPECT_EQ(s.ToString(), "2/5");
  for (const char* bad : {"5/5", "-1/4", "1/0", "1", "a/b", "1/4x", "/4", "1/"}) {
    try {
      Shard::Parse(bad, "--shard");
      ADD_FAILURE() << bad << " parsed";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("--shard"), std::string::npos) << e.what();
    }
  }
}

// Every image and every pair in exactly one part, a pair whichever its order; and the
// parts are not all one (the hash spreads names that differ in one character).
TEST(Shard, PartsPartitionImagesAndPairs) {
  constexpr int kParts = 4;
  int sizes[kParts] = {};
  for (int i = 0; i < 200; ++i) {
    const std::string a = "img_" + std::to_string(i) + ".jpg";
    const std::string b = "img_" + std::to_string(i + 1) + ".jpg";
    int owners = 0, pair_owners = 0;
    for (int k = 0; k < kParts; ++k) {
      const Shard s{k, kParts};
      if (s.OwnsImage(a)) {
        ++owners;
        ++sizes[k];
      }
      EXPECT_EQ(s.OwnsPair(a, b), s.OwnsPair(b, a));
      pair_owners += s.OwnsPair(a, b);
    }
    EXPECT_EQ(owners, 1) << a;
    EXPECT_EQ(pair_owners, 1) << a << " " << b;
  }
  for (int k = 0; k < kParts; ++k) EXPECT_GT(sizes[k], 25) << "part " << k;
}

}  // namespace
}  // namespace hddnet
