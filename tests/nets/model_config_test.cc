#include "nets/model_config.h"

#include <gtest/gtest.h>

#include "util/error.h"

namespace hddnet::nets {
namespace {

TEST(ModelConfig, TextRoundTrip) {
  for (const auto& c : {ModelConfig::Release(), ModelConfig::Paper()}) {
    const auto back = ModelConfig::FromText(c.ToText());
    EXPECT_EQ(back.ToText(), c.ToText());
  }
  EXPECT_EQ(ModelConfig::Paper().descriptor.dim, 256);
  EXPECT_EQ(ModelConfig::Release().descriptor.dim, 128);
}

TEST(ModelConfig, HandcraftedChannelCounts) {
  EXPECT_EQ(DescriptorConfig::Release().NumHandcraftedChannels(), 40);  // 8 groups x 5
  EXPECT_EQ(DescriptorConfig::Paper().NumHandcraftedChannels(), 24);    // 8 pooled x 3
}

TEST(ModelConfig, RejectsBadText) {
  const std::string good = ModelConfig::Release().ToText();
  EXPECT_THROW(ModelConfig::FromText(good + "descriptor.extra = 1\n"), Error);
  std::string missing = good.substr(good.find('\n') + 1);  // drop the first key
  EXPECT_THROW(ModelConfig::FromText(missing), Error);
  std::string bad_variant = good;
  bad_variant.replace(bad_variant.find("= release"), 9, "= foo");
  EXPECT_THROW(ModelConfig::FromText(bad_variant), Error);
}

TEST(ModelConfig, CheckRejectsInconsistentOrientations) {
  auto c = ModelConfig::Paper();
  c.descriptor.num_orientations = 14;  // not a multiple of 4: 90 deg would not be exact
  EXPECT_THROW(c.Check(), Error);
  c = ModelConfig::Release();
  c.detector.kernel_size = 4;
  EXPECT_THROW(c.Check(), Error);
}

}  // namespace
}  // namespace hddnet::nets
