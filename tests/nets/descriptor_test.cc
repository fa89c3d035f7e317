#include "nets/descriptor.h"
#include "nets/handcrafted_cpu.h"

#include <gtest/gtest.h>

#include <cmath>

#include "nets/keynet.h"
#include "nets/quantized_conv.h"
#include "test_images.h"

namespace hddnet::nets {
namespace {

using torch::indexing::Slice;

torch::Tensor Rot90(const torch::Tensor& x) { return torch::rot90(x, 1, {2, 3}); }

TEST(OrientedFilterBank, QuarterTurnsAreExactRot90s) {
  for (const auto& c : {DescriptorConfig::Release(), DescriptorConfig::Paper()}) {
    const auto bank = OrientedFilterBank(c);
    ASSERT_EQ(bank.size(0), c.num_orientations);
    // Paper: 360 deg over R -> a quarter turn is R/4 steps; release: 180 deg -> R/2.
    const int q = c.variant == DescriptorVariant::kPaper ? c.num_orientations / 4
                                                          : c.num_orientations / 2;
    for (int r = 0; r + q < c.num_orientations; ++r) {
      auto rotated = torch::rot90(bank[r][0], 1, {0, 1});
      EXPECT_TRUE(torch::equal(rotated, bank[r + q][0])) << "orientation " << r;
    }
    // Filters are zero-mean-ish derivative / odd Gabor filters and non-trivial.
    EXPECT_GT(bank.abs().sum().item<float>(), 0.f);
  }
}

TEST(OrientedFilterBank, CircularMaskZeroesCorners) {
  const auto bank = OrientedFilterBank(DescriptorConfig::Paper());
  for (int r = 0; r < bank.size(0); ++r) EXPECT_EQ(bank[r][0][0][0].item<float>(), 0.f);
}

// Rotating the input by 90 degrees (pixel-exact) permutes the pooled channels.
TEST(HandcraftedBlock, PaperQuarterTurnIsACyclicPermutation) {
  torch::NoGradGuard g;
  const auto cfg = DescriptorConfig::Paper();
  HybridDescriptor net(cfg);
  auto x = testing::SmoothNoise(40, 40, 5);
  auto h0 = net->HandcraftedFeatures(x);
  auto h1 = net->HandcraftedFeatures(Rot90(x));
  const int pooled = cfg.num_orientations / cfg.pool_stride;  // 8
  const int shift = (cfg.num_orientations / 4) / cfg.pool_stride;  // 2 pooled steps
  ASSERT_EQ(h0.size(1), pooled * 3);
  for (int k = 0; k < pooled; ++k) {
    for (int t = 0; t < 3; ++t) {
      auto a = h1[0][((k + shift) % pooled) * 3 + t];
      auto b = torch::rot90(h0[0][k * 3 + t], 1, {0, 1});
      EXPECT_LT((a - b).abs().max().item<float>(), 1e-5) << "pooled " << k << " type " << t;
    }
  }
  // And it is not trivially constant across orientations.
  EXPECT_GT((h0[0][0] - h0[0][3]).abs().max().item<float>(), 1e-3);
}

TEST(HandcraftedBlock, ReleaseQuarterTurnPermutesGroups) {
  torch::NoGradGuard g;
  const auto cfg = DescriptorConfig::Release();
  HybridDescriptor net(cfg);
  auto x = testing::SmoothNoise(40, 40, 6);
  auto h0 = net->HandcraftedFeatures(x);
  auto h1 = net->HandcraftedFeatures(Rot90(x));
  const int groups = cfg.num_orientations / cfg.pool_size;  // 8 over 180 deg
  const int shift = groups / 2;                              // 90 deg = 4 groups
  auto ch = [](const torch::Tensor& h, int group, int type) { return h[0][group * 5 + type]; };
  for (int r = 0; r < groups; ++r) {
    const int src = (r - shift + groups) % groups;
    const bool wrapped = r < shift;  // crossed 180 deg: the filters flip sign
    for (int t = 1; t < 5; ++t) {
      // [f, g*f, f^2, f+, f-]: a sign flip keeps g*f and f^2 and swaps f+ and f-.
      int t_src = t;
      if (wrapped && t == 3) t_src = 4;
      if (wrapped && t == 4) t_src = 3;
      auto a = ch(h1, r, t);
      auto b = torch::rot90(ch(h0, src, t_src), 1, {0, 1});
      EXPECT_LT((a - b).abs().max().item<float>(), 1e-5) << "group " << r << " type " << t;
    }
    if (!wrapped) {
      auto a = ch(h1, r, 0);
      auto b = torch::rot90(ch(h0, src, 0), 1, {0, 1});
      EXPECT_LT((a - b).abs().max().item<float>(), 1e-5) << "group " << r << " type f";
    }
  }
}

// Small rotations change the pooled features smoothly: comparing the features of the
// rotated image with the rotated features of the original, the change grows with the
// angle and stays small for a few degrees.
TEST(HandcraftedBlock, SmallRotationsChangeFeaturesSmoothly) {
  torch::NoGradGuard g;
  namespace F = torch::nn::functional;
  for (const auto& cfg : {DescriptorConfig::Paper(), DescriptorConfig::Release()}) {
    HybridDescriptor net(cfg);
    auto x = testing::SmoothNoise(96, 96, 7, 2.0);
    auto rotate = [&](const torch::Tensor& t, double deg) {
      const double a = deg * M_PI / 180.0;
      auto theta = torch::tensor({std::cos(a), -std::sin(a), 0.0, std::sin(a), std::cos(a), 0.0},
                                 torch::kFloat32)
                       .view({1, 2, 3});
      auto grid = F::affine_grid(theta, {1, t.size(1), 96, 96}, true);
      return F::grid_sample(t, grid, F::GridSampleFuncOptions().align_corners(true));
    };
    auto yy = torch::arange(96).view({96, 1}).to(torch::kFloat32) - 47.5;
    auto xx = torch::arange(96).view({1, 96}).to(torch::kFloat32) - 47.5;
    auto disk = ((yy * yy + xx * xx) < 28.0 * 28.0).to(torch::kFloat32);
    auto features = [&](const torch::Tensor& img) {
      return net->HandcraftedFeatures(LocalNorm(img, 31, 6.0));
    };
    const auto h0 = features(x);
    auto change = [&](double deg) {
      auto a = features(rotate(x, deg)) * disk;
      auto b = rotate(h0, deg) * disk;
      return ((a - b).norm() / b.norm()).item<double>();
    };
    const double d1 = change(1), d4 = change(4), d10 = change(10), d20 = change(20);
    const std::string v = DescriptorVariantName(cfg.variant);
    EXPECT_LT(d1, d4) << v;
    EXPECT_LT(d4, d10) << v;
    EXPECT_LT(d10, d20 + 1e-6) << v;
    EXPECT_LT(d4, 0.5) << v;  // smooth: a few degrees is a fraction of the signal
  }
}

TEST(HandcraftedBlock, FusedCpuKernelEqualsTensorOps) {
  torch::NoGradGuard g;
  for (const auto& cfg : {DescriptorConfig::Release(), DescriptorConfig::Paper()}) {
    HybridDescriptor net(cfg);
    // Widths below, at and above the kernel's 32-pixel blocks.
    for (int w : {53, 64, 130}) {
      auto x = LocalNorm(torch::cat({testing::SmoothNoise(37, w, 11), testing::SmoothNoise(37, w, 12)}), 31, 6.0);
      auto fused = net->HandcraftedFeatures(x);
      auto generic = net->HandcraftedFeaturesGeneric(x);
      ASSERT_EQ(fused.sizes(), generic.sizes());
      EXPECT_LT((fused - generic).abs().max().item<float>(), 1e-5) << DescriptorVariantName(cfg.variant) << " w " << w;
      // Each kernel this CPU has (the AVX2 one on every CI machine), not only the best.
      const auto filters = net->named_buffers()["fixed_filters"];
      for (CpuIsa isa : {CpuIsa::kGeneric, CpuIsa::kAvx2, CpuIsa::kAvx512}) {
        if (!CpuIsaAllowed(isa)) continue;
        const auto got = HandcraftedFeaturesCpu(x, filters, cfg, isa);
        EXPECT_LT((got - generic).abs().max().item<float>(), 1e-5)
            << DescriptorVariantName(cfg.variant) << " w " << w << ", " << CpuIsaName(isa);
      }
    }
  }
}

// The trunk's input as inference builds it in one pass: [x, relu(features * scale +
// shift)], channels-last, for each kernel this CPU has.
TEST(HandcraftedBlock, FusedTrunkInputEqualsBatchNormAndConcatenation) {
  torch::NoGradGuard g;
  for (const auto& cfg : {DescriptorConfig::Release(), DescriptorConfig::Paper()}) {
    HybridDescriptor net(cfg);
    const auto filters = net->named_buffers()["fixed_filters"];
    const int c = cfg.NumHandcraftedChannels();
    const auto scale = torch::rand({c}) + 0.5, shift = torch::randn({c}) * 0.1;
    for (int w : {53, 130}) {
      auto x = LocalNorm(torch::cat({testing::SmoothNoise(29, w, 21), testing::SmoothNoise(29, w, 22)}), 31, 6.0);
      const auto hc = net->HandcraftedFeaturesGeneric(x);
      const auto expected =
          torch::cat({x, (hc * scale.view({1, -1, 1, 1}) + shift.view({1, -1, 1, 1})).relu()}, 1);
      for (CpuIsa isa : {CpuIsa::kGeneric, CpuIsa::kAvx2, CpuIsa::kAvx512}) {
        if (!CpuIsaAllowed(isa)) continue;
        const auto got = HandcraftedTrunkInputCpu(x, filters, cfg, scale, shift, isa);
        ASSERT_EQ(got.sizes(), expected.sizes());
        EXPECT_TRUE(got.is_contiguous(torch::MemoryFormat::ChannelsLast));
        EXPECT_LT((got - expected).abs().max().item<float>(), 1e-5)
            << DescriptorVariantName(cfg.variant) << " w " << w << ", " << CpuIsaName(isa);
        // The int8 trunk's input: the same values, the image split by sign, quantized.
        const double qscale = 8.0 / 255;
        const auto q = HandcraftedTrunkInputQuantizedCpu(x, filters, cfg, scale, shift, qscale, isa);
        const auto split = torch::cat({expected.slice(1, 0, 1).relu(),
                                       (-expected.slice(1, 0, 1)).relu(), expected.slice(1, 1)}, 1);
        ASSERT_EQ(q.sizes(), split.sizes());
        EXPECT_TRUE(q.is_contiguous(torch::MemoryFormat::ChannelsLast));
        EXPECT_TRUE(torch::equal(q.int_repr(), QuantizeNonNegative(split, qscale).int_repr()))
            << DescriptorVariantName(cfg.variant) << " w " << w << ", " << CpuIsaName(isa);
      }
    }
  }
}

TEST(HybridDescriptor, OutputShapeForBothVariants) {
  torch::NoGradGuard g;
  for (const auto& cfg : {DescriptorConfig::Release(), DescriptorConfig::Paper()}) {
    HybridDescriptor net(cfg);
    net->eval();
    auto y = net->forward(testing::SmoothNoise(64, 96, 8));
    EXPECT_EQ(y.sizes(), torch::IntArrayRef({1, cfg.dim, 16, 24}));
  }
}

// Inference on strips (memory-bounded) gives the whole level's map: strip starts on the
// trunk's stride, halos beyond its receptive field; heights not multiples of 4 included
// (the internal levels are 1/1.2 and 1/1.44 of the input).
TEST(HybridDescriptor, StripsEqualWholeLevels) {
  torch::NoGradGuard g;
  for (const auto& cfg : {DescriptorConfig::Release(), DescriptorConfig::Paper()}) {
    HybridDescriptor net(cfg);
    net->eval();
    for (int h : {300, 212}) {
      auto image = testing::SmoothNoise(h, 48, 21);
      net->set_strip_pixels(0);
      auto whole = net->forward(image);
      net->set_strip_pixels(64 * 48);  // 64-row strips: 3-5 strips per level
      auto strips = net->forward(image);
      ASSERT_EQ(whole.sizes(), strips.sizes());
      const float scale = whole.abs().max().item<float>();
      EXPECT_LT((whole - strips).abs().max().item<float>(), 1e-5 * scale + 1e-6)
          << DescriptorVariantName(cfg.variant) << " h " << h;
      // Gradients (training) never take the strip path: same result with autograd on.
      torch::GradMode::set_enabled(true);
      auto trained = net->forward(image);
      torch::GradMode::set_enabled(false);
      EXPECT_LT((whole - trained).abs().max().item<float>(), 1e-5 * scale + 1e-6);
    }
  }
}

TEST(SampleDescriptors, CellCentresReadTheMapAndAreNormalised) {
  auto map = torch::randn({1, 8, 5, 7});
  // Pixel (4j, 4i) is cell (i, j) exactly; a midpoint averages two cells.
  auto pts = torch::tensor({{{8.f, 4.f}, {10.f, 4.f}}});
  auto d = SampleDescriptors(map, pts, 4);
  ASSERT_EQ(d.sizes(), torch::IntArrayRef({1, 2, 8}));
  auto expect0 = map.index({0, Slice(), 1, 2});
  EXPECT_LT((d[0][0] - expect0 / expect0.norm()).abs().max().item<float>(), 1e-5);
  auto mid = (map.index({0, Slice(), 1, 2}) + map.index({0, Slice(), 1, 3})) / 2;
  EXPECT_LT((d[0][1] - mid / mid.norm()).abs().max().item<float>(), 1e-5);
  EXPECT_NEAR(d[0][1].norm().item<float>(), 1.f, 1e-5);
}

}  // namespace
}  // namespace hddnet::nets
