#include "nets/quantized_conv.h"

#include <gtest/gtest.h>

#include "nets/descriptor.h"
#include "nets/hddnet.h"
#include "nets/layers.h"
#include "test_images.h"

namespace hddnet::nets {
namespace {

// Per-position cosine similarity of two N x C x H x W maps (over C).
torch::Tensor Cosine(const torch::Tensor& a, const torch::Tensor& b) {
  namespace F = torch::nn::functional;
  return F::cosine_similarity(a, b, F::CosineSimilarityFuncOptions().dim(1).eps(1e-12));
}

TEST(QuantizeNonNegative, RoundsSaturatesAndKeepsTheLayout) {
  torch::NoGradGuard g;
  torch::manual_seed(3);
  const double scale = 0.05;
  auto x = (torch::rand({1, 5, 7, 9}) * 16 - 2).contiguous(torch::MemoryFormat::ChannelsLast);
  for (auto dtype : {torch::kFloat32, torch::kBFloat16}) {
    auto xi = x.to(dtype);
    auto q = QuantizeNonNegative(xi, scale);
    ASSERT_EQ(q.scalar_type(), torch::kQUInt8);
    EXPECT_DOUBLE_EQ(q.q_scale(), scale);
    EXPECT_EQ(q.q_zero_point(), 0);
    EXPECT_TRUE(q.is_contiguous(torch::MemoryFormat::ChannelsLast));
    // Expected: round(x / scale) in [0, 255] (halves up; ties do not occur here).
    auto expect = (xi.to(torch::kFloat32) / scale + 0.5).floor().clamp(0, 255);
    EXPECT_TRUE(torch::equal(q.int_repr().to(torch::kFloat32), expect)) << dtype;
    EXPECT_GT(expect.eq(0).sum().item<int64_t>(), 0);    // negatives clipped to 0
    EXPECT_GT(expect.eq(255).sum().item<int64_t>(), 0);  // above the range saturated
  }
}

// Random folded conv + ReLU blocks (batch-norm statistics made up, then folded): the int8
// chain follows the float chain within its quantization error.
TEST(QuantizedConvChain, FollowsTheFloatChain) {
  if (!QuantizedConvChain::Available()) GTEST_SKIP() << "no oneDNN quantized engine";
  torch::NoGradGuard g;
  torch::manual_seed(5);
  std::vector<ConvBlock> blocks;
  const int channels[4] = {8, 16, 16, 32};
  const int strides[3] = {1, 2, 1};
  for (int i = 0; i < 3; ++i) {
    ConvBlockImpl::Options o;
    o.in = channels[i];
    o.out = channels[i + 1];
    o.stride = strides[i];
    ConvBlock b(o);
    b->eval();
    blocks.push_back(b);
  }
  auto x = torch::relu(torch::randn({1, 8, 40, 56})).contiguous(torch::MemoryFormat::ChannelsLast);
  // Make each block's batch-norm standardise its pre-activations on this input, as
  // training leaves it, then fold.
  auto y = x;
  for (auto& b : blocks) {
    auto pre = torch::conv2d(y, b->weight(), {}, b->options().stride, 1);
    auto* bn = b->named_children()[0].value()->as<torch::nn::BatchNorm2dImpl>();
    ASSERT_NE(bn, nullptr);
    bn->running_mean.copy_(pre.mean({0, 2, 3}));
    bn->running_var.copy_(pre.var({0, 2, 3}));
    y = b->forward(y);
  }
  for (auto& b : blocks) ASSERT_TRUE(b->Fold());
  auto ref = x;
  for (auto& b : blocks) ref = b->forward(ref);
  std::vector<QuantizedConvLayer> layers;
  for (auto& b : blocks) layers.push_back(QuantizedConvLayer::FromBlock(*b));
  const double clip = 8.0;
  QuantizedConvChain chain(layers, clip);
  EXPECT_DOUBLE_EQ(chain.scale(), clip / 255);
  auto out = DequantizeNonNegative(chain.Run(QuantizeNonNegative(x, chain.scale())));
  ASSERT_EQ(out.sizes(), ref.sizes());
  EXPECT_EQ(out.scalar_type(), torch::kFloat32);
  // Unit-variance activations on a 8/255 grid: errors of a few steps at most, and the
  // maps agree in direction.
  EXPECT_LT((out - ref).abs().mean().item<float>(), 0.05f);
  EXPECT_GT(Cosine(out, ref).mean().item<float>(), 0.99f);
  // An input at another scale is refused.
  EXPECT_THROW(chain.Run(QuantizeNonNegative(x, 1.0 / 255)), std::exception);
}

// A signed first channel given as relu(v), relu(-v) with split weights: the same layer.
TEST(QuantizedConvChain, SplitSignedFirstChannelIsTheSameLayer) {
  torch::NoGradGuard g;
  torch::manual_seed(9);
  QuantizedConvLayer l;
  l.weight = torch::randn({4, 3, 3, 3});
  l.bias = torch::randn({4});
  auto x = torch::randn({1, 3, 10, 12});
  auto split = SplitSignedFirstChannel(l);
  ASSERT_EQ(split.weight.size(1), 4);
  auto x2 = torch::cat({torch::relu(x.slice(1, 0, 1)), torch::relu(-x.slice(1, 0, 1)), x.slice(1, 1)}, 1);
  auto a = torch::conv2d(x, l.weight, l.bias, 1, 1);
  auto b = torch::conv2d(x2, split.weight, split.bias, 1, 1);
  EXPECT_LT((a - b).abs().max().item<float>(), 1e-5f);
}

TEST(DequantizeNonNegative, EqualsTensorDequantize) {
  torch::NoGradGuard g;
  torch::manual_seed(4);
  auto x = (torch::rand({2, 3, 5, 7}) * 4).contiguous(torch::MemoryFormat::ChannelsLast);
  auto q = QuantizeNonNegative(x, 4.0 / 255);
  auto d = DequantizeNonNegative(q);
  EXPECT_TRUE(d.is_contiguous(torch::MemoryFormat::ChannelsLast));
  EXPECT_TRUE(torch::allclose(d, q.dequantize(), 0, 1e-6));
  EXPECT_LT((d - x).abs().max().item<float>(), 0.5 * 4.0 / 255 + 1e-6);
}

// The descriptor with int8 convolutions gives nearly the float descriptors; the strips
// still equal the whole levels.
TEST(HybridDescriptor, Int8FollowsFloat) {
  if (!QuantizedConvChain::Available()) GTEST_SKIP() << "no oneDNN quantized engine";
  torch::NoGradGuard g;
  for (const auto& cfg : {DescriptorConfig::Release(), DescriptorConfig::Paper()}) {
    HybridDescriptor net(cfg);
    auto image = testing::SmoothNoise(200, 64, 11);
    // Batch-norm statistics from this image, as training leaves them (unit-variance
    // pre-activations, which the clip assumes): one training-mode pass at momentum 1.
    for (const auto& m : net->modules(false))
      if (auto* bn = m->as<torch::nn::BatchNorm2dImpl>()) bn->options.momentum(1.0);
    net->train();
    net->forward(image);
    net->eval();
    for (const auto& m : net->modules(false))
      if (auto* b = m->as<ConvBlockImpl>()) b->Fold();
    auto ref = net->forward(image);
    net->EnableInt8(8.0);
    ASSERT_TRUE(net->int8());
    auto q = net->forward(image);
    ASSERT_EQ(q.sizes(), ref.sizes());
    auto cos = Cosine(q, ref);
    EXPECT_GT(cos.mean().item<float>(), 0.99f) << DescriptorVariantName(cfg.variant);
    EXPECT_GT(cos.min().item<float>(), 0.9f) << DescriptorVariantName(cfg.variant);
    net->set_strip_pixels(64 * 64);  // strips on the 200-row level
    auto strips = net->forward(image);
    EXPECT_LT((strips - q).abs().max().item<float>(), 1e-4 * q.abs().max().item<float>());
  }
}

}  // namespace
}  // namespace hddnet::nets
