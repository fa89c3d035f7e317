#include "training/op_profile.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <ATen/record_function.h>

#include "nets/layers.h"

namespace hddnet::training {
namespace {

const OpTime* Find(const OpProfile& p, const std::string& name) {
  for (const auto& t : p.ops)
    if (t.name == name) return &t;
  return nullptr;
}

// The learned convolutions' FLOPs reach the scopes around them, exactly, and the FLOP
// markers are not listed as operators.
TEST(OpProfile, LearnedConvolutionFlopsReachTheirScopes) {
  torch::NoGradGuard no_grad;
  nets::ConvBlockImpl::Options o;
  o.in = 3;
  o.out = 8;
  o.kernel = 3;
  o.stride = 2;
  nets::ConvBlock conv(o);
  conv->eval();
  const auto x = torch::rand({1, 3, 20, 30});
  const OpProfile p = ProfileOps([&] {
    RECORD_USER_SCOPE("hddnet::outer");
    {
      RECORD_USER_SCOPE("hddnet::inner");
      conv->forward(x);
      conv->forward(x);
    }
    conv->forward(x);
  });
  // 10 x 15 outputs of 8 channels, each 3 x 3 x 3 multiply-adds.
  const double one = 2.0 * 8 * 10 * 15 * 3 * 3 * 3;
  const OpTime* outer = Find(p, "hddnet::outer");
  const OpTime* inner = Find(p, "hddnet::inner");
  ASSERT_NE(outer, nullptr);
  ASSERT_NE(inner, nullptr);
  EXPECT_EQ(inner->flops, 2 * one);
  EXPECT_EQ(outer->flops, 3 * one);
  for (const auto& t : p.ops) EXPECT_EQ(t.name.rfind(nets::kFlopScopePrefix, 0), std::string::npos) << t.name;
  const std::string md = p.ToMarkdown();
  EXPECT_NE(md.find("GFLOP/s"), std::string::npos);
  // Without a profiler nothing is recorded (and the convolution still runs).
  EXPECT_EQ(conv->forward(x).size(1), 8);
}

}  // namespace
}  // namespace hddnet::training
