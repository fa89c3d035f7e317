#include "util/hash.h"

#include <gtest/gtest.h>

namespace hddnet {
namespace {

TEST(Hash, KnownFnv1aValues) {
  // Reference values of 64-bit FNV-1a.
  EXPECT_EQ(HashString(""), "cbf29ce484222325");
  EXPECT_EQ(HashString("a"), "af63dc4c8601ec8c");
  EXPECT_NE(HashString("ab"), HashString("ba"));
}

}  // namespace
}  // namespace hddnet
