#include "nets/keynet.h"

#include <gtest/gtest.h>

#include "nets/layers.h"
#include "test_images.h"

namespace hddnet::nets {
namespace {

TEST(KeyNet, ScoreMapShapeAndSign) {
  torch::NoGradGuard g;
  KeyNet net(DetectorConfig{});
  net->eval();
  auto img = testing::SmoothNoise(67, 90, 1);
  auto s = net->forward(img);
  ASSERT_EQ(s.sizes(), img.sizes());
  EXPECT_GE(s.min().item<float>(), 0.f);  // ReLU score map
}

TEST(KeyNet, LocalNormIsInvariantToGainAndOffset) {
  auto img = testing::SmoothNoise(80, 80, 2);
  auto a = LocalNorm(img, 65, 0.0);
  // (x - mean) / (1 + std): an offset cancels exactly.
  auto b = LocalNorm(img + 0.3, 65, 0.0);
  EXPECT_LT((a - b).abs().max().item<float>(), 1e-4);
  // Mean of the normalised image over a window is ~0.
  EXPECT_LT(a.mean().abs().item<float>(), 0.05);
  auto c = LocalNorm(img * 50, 31, 6.0);
  EXPECT_LE(c.abs().max().item<float>(), 6.0f + 1e-6f);
}

TEST(KeyNet, SobelChannelsOnARamp) {
  // I(y, x) = x: dx = 8 inside (unnormalised Sobel), dy = 0, second derivatives 0.
  auto ramp = torch::arange(20, torch::kFloat32).view({1, 1, 1, 20}).expand({1, 1, 20, 20});
  const auto kx = torch::tensor({-1.f, 0.f, 1.f, -2.f, 0.f, 2.f, -1.f, 0.f, 1.f}).view({1, 1, 3, 3});
  auto f = SobelFeatures(ramp.contiguous(), kx, kx.transpose(2, 3).contiguous());
  ASSERT_EQ(f.size(1), 10);
  EXPECT_FLOAT_EQ(f[0][0][10][10].item<float>(), 8.f);   // dx
  EXPECT_FLOAT_EQ(f[0][1][10][10].item<float>(), 64.f);  // dx^2
  EXPECT_FLOAT_EQ(f[0][2][10][10].item<float>(), 0.f);   // dxx
  EXPECT_FLOAT_EQ(f[0][3][10][10].item<float>(), 0.f);   // dy
}

TEST(KeyNet, FusedCpuKernelsEqualTensorOps) {
  auto img = torch::cat({testing::SmoothNoise(45, 70, 4), testing::SmoothNoise(45, 70, 5)});
  for (auto [k, clip] : {std::pair{65, 0.0}, std::pair{31, 6.0}, std::pair{5, 0.0}}) {
    auto a = LocalNorm(img, k, clip);  // fused (no grad needed)
    auto b = LocalNormGeneric(img, k, clip);
    EXPECT_LT((a - b).abs().max().item<float>(), 1e-4) << k;
  }
  auto tiny = testing::SmoothNoise(20, 24, 6);  // smaller than the pad: replicate
  EXPECT_LT((LocalNorm(tiny, 65, 0) - LocalNormGeneric(tiny, 65, 0)).abs().max().item<float>(), 1e-4);
  const auto kx = torch::tensor({-1.f, 0.f, 1.f, -2.f, 0.f, 2.f, -1.f, 0.f, 1.f}).view({1, 1, 3, 3});
  const auto ky = kx.transpose(2, 3).contiguous();
  auto fused = SobelFeatures(img, kx, ky);
  auto generic = SobelFeatures(img.clone().requires_grad_(true), kx, ky).detach();
  EXPECT_LT((fused - generic).abs().max().item<float>(), 1e-4);
  // The pyramid's blur: fused against the depthwise convolutions, 1 and 3 channels, images
  // smaller than its 7 taps.
  for (auto shape : {std::vector<int64_t>{2, 1, 45, 70}, std::vector<int64_t>{1, 3, 20, 33},
                     std::vector<int64_t>{1, 1, 2, 5}, std::vector<int64_t>{1, 2, 1, 1}}) {
    auto t = torch::rand(shape);
    auto a = GaussianBlur(t, 1.5);
    auto b = GaussianBlur(t.clone().requires_grad_(true), 1.5).detach();
    ASSERT_EQ(a.sizes(), b.sizes());
    EXPECT_LT((a - b).abs().max().item<float>(), 1e-5) << t.sizes();
  }
  // Images without interior pixels in a direction: the fused kernel's border path alone.
  for (auto [h, w] : {std::pair{1, 1}, std::pair{2, 5}, std::pair{3, 3}, std::pair{6, 2}}) {
    auto small = torch::rand({1, 1, h, w});
    auto a = SobelFeatures(small, kx, ky);
    auto b = SobelFeatures(small.clone().requires_grad_(true), kx, ky).detach();
    EXPECT_LT((a - b).abs().max().item<float>(), 1e-4) << h << "x" << w;
  }
  // The detector with and without grad mode (fused last conv) agrees.
  KeyNet net(DetectorConfig{});
  net->eval();
  auto with_grad = net->forward(img).detach();
  torch::NoGradGuard g;
  auto without = net->forward(img);
  EXPECT_LT((with_grad - without).abs().max().item<float>(), 1e-4 * (1 + with_grad.abs().max().item<float>()));
}

TEST(KeyNet, GradientsReachEveryParameter) {
  KeyNet net(DetectorConfig{});
  net->train();
  auto s = net->forward(testing::SmoothNoise(48, 48, 3));
  s.sum().backward();
  for (const auto& p : net->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_GT(p.value().grad().abs().sum().item<float>(), 0.f) << p.key();
  }
}

}  // namespace
}  // namespace hddnet::nets
