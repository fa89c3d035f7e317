#include "nets/batch_norm_relu.h"

#include <gtest/gtest.h>

#include <tuple>

namespace hddnet::nets {
namespace {

struct Case {
  bool channels_last, affine, relu, bf16;
};

torch::nn::BatchNorm2d MakeBn(int64_t c, bool affine) {
  torch::nn::BatchNorm2d bn(torch::nn::BatchNorm2dOptions(c).eps(1e-3).momentum(0.01).affine(affine));
  torch::NoGradGuard no_grad;
  bn->running_mean.uniform_(-1, 1);
  bn->running_var.uniform_(0.5, 2);
  if (affine) {
    bn->weight.uniform_(0.5, 1.5);
    bn->bias.uniform_(-0.5, 0.5);
  }
  return bn;
}

// Max |a - b| relative to max |b| (1 when b is all zero and a is not).
double RelErr(const torch::Tensor& a, const torch::Tensor& b) {
  const double scale = std::max(b.abs().max().item<double>(), 1e-12);
  return (a.to(torch::kFloat64) - b.to(torch::kFloat64)).abs().max().item<double>() / scale;
}

class BatchNormReluTest : public ::testing::TestWithParam<std::tuple<bool, bool, bool, bool>> {};

// Values, all three gradients and the running statistics equal BatchNorm2d + relu on the
// same data (a large mean offset checks the statistics for cancellation).
TEST_P(BatchNormReluTest, EqualsBatchNormThenRelu) {
  const auto [channels_last, affine, relu, bf16] = GetParam();
  torch::manual_seed(7);
  const int64_t c = 13;
  auto x0 = torch::randn({3, c, 17, 11}) * 2.0 + 40.0 * torch::rand({1, c, 1, 1});
  if (bf16) x0 = x0.to(torch::kBFloat16);
  if (channels_last) x0 = x0.contiguous(torch::MemoryFormat::ChannelsLast);
  auto fused_bn = MakeBn(c, affine);
  auto ref_bn = MakeBn(c, affine);
  {
    torch::NoGradGuard no_grad;
    for (auto& item : ref_bn->named_parameters()) item.value().copy_(fused_bn->named_parameters()[item.key()]);
    for (auto& item : ref_bn->named_buffers()) item.value().copy_(fused_bn->named_buffers()[item.key()]);
  }
  fused_bn->train();
  ref_bn->train();
  auto x_fused = x0.clone().requires_grad_(true);
  auto x_ref = x0.to(torch::kFloat32).clone().requires_grad_(true);
  auto y_fused = BatchNormRelu(x_fused, *fused_bn, relu);
  auto y_ref = ref_bn->forward(x_ref);
  if (relu) y_ref = torch::relu(y_ref);
  ASSERT_EQ(y_fused.sizes(), y_ref.sizes());
  EXPECT_EQ(y_fused.scalar_type(), x0.scalar_type());
  EXPECT_EQ(y_fused.is_contiguous(torch::MemoryFormat::ChannelsLast), channels_last);
  const double tol = bf16 ? 1e-2 : 1e-5;
  EXPECT_LT(RelErr(y_fused.to(torch::kFloat32), y_ref), tol);
  if (relu) {
    EXPECT_GT((y_ref == 0).sum().item<int64_t>(), 0);  // the mask matters here
  }

  auto g = torch::randn(y_ref.sizes());
  (y_fused.to(torch::kFloat32) * g).sum().backward();
  (y_ref * g).sum().backward();
  // bf16: the reference sees the bf16 input in float, so only the rounding of the
  // output and gradients differs.
  EXPECT_LT(RelErr(x_fused.grad().to(torch::kFloat32), x_ref.grad()), bf16 ? 3e-2 : 1e-4);
  if (affine) {
    EXPECT_LT(RelErr(fused_bn->weight.grad(), ref_bn->weight.grad()), bf16 ? 2e-2 : 1e-4);
    EXPECT_LT(RelErr(fused_bn->bias.grad(), ref_bn->bias.grad()), bf16 ? 2e-2 : 1e-4);
  }
  EXPECT_LT(RelErr(fused_bn->running_mean, ref_bn->running_mean), 1e-5);
  EXPECT_LT(RelErr(fused_bn->running_var, ref_bn->running_var), bf16 ? 1e-3 : 1e-5);
  EXPECT_EQ(fused_bn->num_batches_tracked.item<int64_t>(), ref_bn->num_batches_tracked.item<int64_t>());
}

INSTANTIATE_TEST_SUITE_P(Layouts, BatchNormReluTest,
                         ::testing::Combine(::testing::Bool(), ::testing::Bool(), ::testing::Bool(),
                                            ::testing::Bool()));

TEST(BatchNormRelu, EvalModeUsesTheRunningStatistics) {
  auto bn = MakeBn(4, true);
  bn->eval();
  auto x = torch::randn({2, 4, 5, 6});
  auto y = BatchNormRelu(x, *bn, true);
  auto expected = torch::relu(bn->forward(x));
  EXPECT_LT(RelErr(y, expected), 1e-6);
  EXPECT_EQ(bn->num_batches_tracked.item<int64_t>(), 0);
}

// The inference version: same values as BatchNorm2d + ReLU in evaluation mode, written
// into its argument (float and bf16, NCHW and channels-last, affine or not).
TEST(BatchNormRelu, InPlaceInferenceEqualsEvalModeModule) {
  for (bool affine : {true, false}) {
    for (bool relu : {true, false}) {
      for (bool bf16 : {false, true}) {
        for (bool cl : {false, true}) {
          auto bn = MakeBn(4, affine);
          {  // non-trivial running statistics
            torch::NoGradGuard g;
            bn->running_mean.copy_(torch::randn({4}));
            bn->running_var.copy_(torch::rand({4}) + 0.5);
          }
          bn->eval();
          torch::NoGradGuard g;
          auto x = torch::randn({2, 4, 5, 6});
          if (cl) x = x.contiguous(torch::MemoryFormat::ChannelsLast);
          if (bf16) x = x.to(torch::kBFloat16);
          auto expected = bn->forward(x.to(torch::kFloat32));
          if (relu) expected = torch::relu(expected);
          auto work = x.clone();
          auto y = BatchNormReluInPlace(work, *bn, relu);
          EXPECT_EQ(y.data_ptr(), work.data_ptr());  // really in place
          EXPECT_LT(RelErr(y.to(torch::kFloat32), expected), bf16 ? 2e-2 : 1e-6)
              << affine << relu << bf16 << cl;
        }
      }
    }
  }
  auto bn = MakeBn(4, true);  // training mode: refused, it would skip the batch statistics
  EXPECT_THROW(BatchNormReluInPlace(torch::randn({1, 4, 3, 3}), *bn, true), c10::Error);
  // BatchNormReluOwned picks: the autograd op in training mode (a new tensor), in place
  // in evaluation mode without autograd.
  auto x = torch::randn({2, 4, 5, 6});
  auto y = BatchNormReluOwned(x, *bn, true);
  EXPECT_NE(y.data_ptr(), x.data_ptr());
  EXPECT_EQ(bn->num_batches_tracked.item<int64_t>(), 1);
  bn->eval();
  torch::NoGradGuard g;
  auto expected = torch::relu(bn->forward(x));
  auto z = BatchNormReluOwned(x, *bn, true);
  EXPECT_EQ(z.data_ptr(), x.data_ptr());
  EXPECT_LT(RelErr(z, expected), 1e-6);
}

}  // namespace
}  // namespace hddnet::nets
