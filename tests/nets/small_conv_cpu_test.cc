#include "nets/small_conv_cpu.h"

#include <gtest/gtest.h>

#include <tuple>
#include <vector>

#include "nets/hddnet.h"
#include "nets/keynet.h"
#include "nets/layers.h"
#include "test_images.h"

namespace hddnet::nets {
namespace {

// Relative to the largest output: the kernel sums the taps in another order.
double MaxRelativeError(const torch::Tensor& a, const torch::Tensor& b) {
  return ((a - b).abs().max() / (1 + b.abs().max())).item<double>();
}

// The kernels this CPU can run (AVX2 on every CI machine, AVX-512 where there is one):
// each is checked against LibTorch, and the two against each other.
std::vector<CpuIsa> KernelIsas() {
  std::vector<CpuIsa> isas;
  for (CpuIsa isa : {CpuIsa::kAvx2, CpuIsa::kAvx512})
    if (CpuIsaAllowed(isa)) isas.push_back(isa);
  return isas;
}

TEST(SmallConv, EqualsConv2dOverShapesAndBorders) {
  torch::NoGradGuard no_grad;
  torch::manual_seed(3);
  if (!SmallConvSupported(torch::zeros({1, 1, 4, 4}), torch::zeros({8, 1, 3, 3})))
    GTEST_SKIP() << "no AVX2 on this CPU: the networks use LibTorch's convolution";
  // Widths below, at and past one 48-pixel chunk and a pad; heights below the kernel.
  for (auto [b, c, o, k, h, w] : {std::tuple{1, 10, 8, 5, 37, 101}, std::tuple{2, 8, 8, 5, 9, 48},
                                  std::tuple{1, 8, 16, 3, 20, 50}, std::tuple{1, 1, 8, 7, 3, 5},
                                  std::tuple{1, 3, 8, 1, 6, 97}, std::tuple{1, 8, 8, 5, 1, 1},
                                  std::tuple{1, 10, 8, 5, 64, 200}, std::tuple{1, 24, 1, 5, 41, 133},
                                  std::tuple{2, 24, 1, 5, 5, 40}, std::tuple{1, 3, 1, 3, 2, 17}}) {
    const auto x = torch::randn({b, c, h, w});
    const auto wt = torch::randn({o, c, k, k});
    const auto bias = torch::randn({o});
    for (bool relu : {false, true}) {
      auto expected = torch::conv2d(x, wt, bias, 1, k / 2);
      if (relu) expected = expected.relu();
      torch::Tensor first;
      for (CpuIsa isa : KernelIsas()) {
        const auto got = SmallConvCpu(x, wt, bias, relu, isa);
        ASSERT_EQ(got.sizes(), expected.sizes());
        EXPECT_LT(MaxRelativeError(got, expected), 1e-5)
            << CpuIsaName(isa) << ": " << b << "x" << c << "x" << h << "x" << w << " -> " << o
            << ", k " << k << ", relu " << relu;
        if (first.defined()) {
          EXPECT_LT(MaxRelativeError(got, first), 1e-5) << "avx512 vs avx2";
        }
        first = got;
      }
    }
  }
  // No bias; a non-contiguous input.
  const auto x = torch::randn({1, 20, 8, 30}).slice(1, 0, 20, 2);
  const auto wt = torch::randn({8, 10, 5, 5});
  for (CpuIsa isa : KernelIsas())
    EXPECT_LT(MaxRelativeError(SmallConvCpu(x, wt, {}, false, isa), torch::conv2d(x, wt, {}, 1, 2)),
              1e-5)
        << CpuIsaName(isa);
}

TEST(SmallConv, ChainEqualsTheLayersOneAfterAnother) {
  torch::NoGradGuard no_grad;
  torch::manual_seed(4);
  if (!SmallConvSupported(torch::zeros({1, 1, 4, 4}), torch::zeros({8, 1, 3, 3})))
    GTEST_SKIP() << "no AVX2 on this CPU: the networks use LibTorch's convolution";
  const int threads = at::get_num_threads();
  // Heights below the chain's halo, one row, odd widths; 1 and 3 threads (bands whose
  // halos overlap, and bands that cross from one image of the batch to the next).
  for (auto [b, h, w] : {std::tuple{1, 53, 70}, std::tuple{2, 7, 49}, std::tuple{1, 1, 1},
                         std::tuple{3, 20, 130}, std::tuple{1, 3, 17}}) {
    for (int t : {1, 3}) {
      at::set_num_threads(t);
      std::vector<SmallConvLayer> chain = {
          {torch::randn({8, 10, 5, 5}), torch::randn({8}), true},
          {torch::randn({16, 8, 3, 3}), {}, true},
          {torch::randn({8, 16, 5, 5}), torch::randn({8}), false}};
      const auto x = torch::randn({b, 10, h, w});
      auto expected = x;
      for (const auto& l : chain) {
        expected = torch::conv2d(expected, l.weight, l.bias, 1, l.weight.size(2) / 2);
        if (l.relu) expected = expected.relu();
      }
      ASSERT_TRUE(SmallConvChainSupported(x, chain));
      for (CpuIsa isa : KernelIsas()) {
        const auto got = SmallConvChainCpu(x, chain, isa);
        ASSERT_EQ(got.sizes(), expected.sizes());
        EXPECT_LT(MaxRelativeError(got, expected), 1e-5)
            << CpuIsaName(isa) << ": " << b << "x" << h << "x" << w << ", " << t;
      }
    }
  }
  at::set_num_threads(threads);
  const auto x = torch::zeros({1, 10, 8, 8});
  EXPECT_FALSE(SmallConvChainSupported(x, {}));
  EXPECT_FALSE(SmallConvChainSupported(x, {{torch::zeros({8, 10, 5, 5}), {}, true},
                                           {torch::zeros({1, 8, 5, 5}), {}, true}}));  // 1 output
  EXPECT_FALSE(SmallConvChainSupported(x, {{torch::zeros({8, 10, 5, 5}), {}, true},
                                           {torch::zeros({8, 10, 5, 5}), {}, true}}));  // 8 != 10
}

TEST(SmallConv, HeadEqualsResizeCatAffineConv) {
  torch::NoGradGuard no_grad;
  torch::manual_seed(6);
  if (!SmallConvSupported(torch::zeros({1, 1, 4, 4}), torch::zeros({8, 1, 3, 3})))
    GTEST_SKIP() << "no AVX2 on this CPU: the networks use LibTorch's convolution";
  const int threads = at::get_num_threads();
  // Output sizes below and above one pass of rows; maps at the output's size, smaller,
  // and a single row or column.
  for (auto [b, h, w] : {std::tuple{1, 47, 91}, std::tuple{2, 5, 30}, std::tuple{1, 1, 1},
                         std::tuple{3, 13, 50}}) {
    for (int t : {1, 3}) {
      at::set_num_threads(t);
      const std::vector<torch::Tensor> maps = {
          torch::randn({b, 8, h, w}), torch::randn({b, 8, std::max(1, h * 5 / 6), std::max(1, w * 5 / 6)}),
          torch::randn({b, 3, 1, std::max(1, w / 2)}), torch::randn({b, 5, std::max(1, h / 3), 1})};
      const auto weight = torch::randn({1, 24, 5, 5}), bias = torch::randn({1});
      const auto scale = torch::rand({24}) + 0.5, shift = torch::randn({24});
      std::vector<torch::Tensor> resized;
      for (const auto& m : maps) resized.push_back(ResizeBilinear(m, h, w));
      const auto cat = torch::cat(resized, 1) * scale.view({1, -1, 1, 1}) + shift.view({1, -1, 1, 1});
      const auto expected = torch::conv2d(cat, weight, bias, 1, 2).relu();
      ASSERT_TRUE(SmallConvHeadSupported(maps, weight));
      for (CpuIsa isa : KernelIsas()) {
        const auto got = SmallConvHeadCpu(maps, h, w, scale, shift, weight, bias, true, isa);
        ASSERT_EQ(got.sizes(), expected.sizes());
        EXPECT_LT(MaxRelativeError(got, expected), 1e-5)
            << CpuIsaName(isa) << ": " << b << "x" << h << "x" << w << ", " << t;
      }
    }
  }
  at::set_num_threads(threads);
  const std::vector<torch::Tensor> maps = {torch::zeros({1, 8, 4, 4}), torch::zeros({1, 8, 3, 3})};
  EXPECT_FALSE(SmallConvHeadSupported(maps, torch::zeros({8, 16, 5, 5})));  // one output only
  EXPECT_FALSE(SmallConvHeadSupported(maps, torch::zeros({1, 24, 5, 5})));  // 16 channels
  EXPECT_FALSE(SmallConvHeadSupported({torch::zeros({1, 8, 4, 4}), torch::zeros({2, 8, 4, 4})},
                                      torch::zeros({1, 16, 5, 5})));  // batch sizes differ
}

TEST(SmallConv, RefusesWhatItCannotRun) {
  const auto x = torch::zeros({1, 8, 10, 10});
  EXPECT_FALSE(SmallConvSupported(x, torch::zeros({4, 8, 5, 5})));   // neither 1 nor 8k
  EXPECT_FALSE(SmallConvSupported(x, torch::zeros({8, 8, 4, 4})));   // even kernel
  EXPECT_FALSE(SmallConvSupported(x, torch::zeros({8, 8, 9, 9})));   // wider than 7
  EXPECT_FALSE(SmallConvSupported(x, torch::zeros({8, 6, 5, 5})));   // channels differ
  EXPECT_FALSE(SmallConvSupported(x.to(torch::kBFloat16), torch::zeros({8, 8, 5, 5})));
  EXPECT_FALSE(SmallConvSupported(x.clone().requires_grad_(true), torch::zeros({8, 8, 5, 5})));
  EXPECT_THROW(SmallConvCpu(x, torch::zeros({4, 8, 5, 5}), {}, true), std::exception);
}

TEST(SmallConv, FoldedDetectorEqualsTrainingDefinition) {
  // The detector as inference runs it (folded blocks through the packed chain) against the
  // module as trained, on the same weights with non-trivial batch-norm statistics.
  torch::manual_seed(5);
  DetectorConfig config;
  KeyNet trained(config);
  {
    torch::NoGradGuard no_grad;
    for (auto& item : trained->named_buffers()) {
      if (item.key().find("running_mean") != std::string::npos) item.value().uniform_(-0.5, 0.5);
      if (item.key().find("running_var") != std::string::npos) item.value().uniform_(0.5, 2.0);
    }
  }
  trained->eval();
  auto img = torch::cat({testing::SmoothNoise(61, 130, 7), testing::SmoothNoise(61, 130, 8)});
  const auto expected = trained->forward(img).detach();  // grad mode: LibTorch's convolutions
  KeyNet inference(config);
  torch::NoGradGuard no_grad;
  for (auto& item : inference->named_parameters())
    item.value().copy_(trained->named_parameters()[item.key()]);
  for (auto& item : inference->named_buffers())
    item.value().copy_(trained->named_buffers()[item.key()]);
  inference->eval();
  EXPECT_EQ(inference->Fold(), config.num_blocks);
  EXPECT_EQ(inference->Fold(), 0);  // idempotent
  const auto got = inference->forward(img);
  EXPECT_LT(MaxRelativeError(got, expected), 1e-4);
}

}  // namespace
}  // namespace hddnet::nets
