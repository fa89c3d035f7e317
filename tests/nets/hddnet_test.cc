#include "nets/hddnet.h"

#include <gtest/gtest.h>

#include "test_images.h"

namespace hddnet::nets {
namespace {

// Folding batch-norm into the convolutions must not change the outputs.
TEST(HDDNet, FoldBatchNormKeepsOutputs) {
  torch::NoGradGuard g;
  HDDNet model(ModelConfig::Release());
  // Non-trivial running statistics: run a few batches in training mode first.
  model->train();
  for (int i = 0; i < 3; ++i) {
    model->detector->forward(testing::SmoothNoise(48, 48, 10 + i));
    model->descriptor->forward(testing::SmoothNoise(48, 48, 20 + i));
  }
  model->eval();
  auto x = testing::SmoothNoise(48, 64, 30);
  auto s0 = model->detector->forward(x);
  auto d0 = model->descriptor->forward(x);
  const int folded = FoldBatchNorm(model);
  // 3 detector blocks + 6 trunk convs + 2 fusion convs.
  EXPECT_EQ(folded, 11);
  auto s1 = model->detector->forward(x);
  auto d1 = model->descriptor->forward(x);
  EXPECT_LT((s0 - s1).abs().max().item<float>(), 1e-4 * (1 + s0.abs().max().item<float>()));
  EXPECT_LT((d0 - d1).abs().max().item<float>(), 1e-4 * (1 + d0.abs().max().item<float>()));
  EXPECT_EQ(FoldBatchNorm(model), 0);  // idempotent
}

}  // namespace
}  // namespace hddnet::nets
