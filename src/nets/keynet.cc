#include "nets/keynet.h"

#include <cmath>

#include "nets/batch_norm_relu.h"
#include "nets/detector_cpu.h"
#include "nets/layers.h"
#include "nets/small_conv_cpu.h"

namespace hddnet::nets {

namespace F = torch::nn::functional;

namespace {
// The image side needs no gradient: fused CPU kernels there (detector_cpu.h).
bool UseCpuKernel(const torch::Tensor& x) {
  return x.device().is_cpu() && x.scalar_type() == torch::kFloat32 && !x.requires_grad() &&
         x.size(1) == 1;
}
}  // namespace

torch::Tensor LocalNorm(const torch::Tensor& x, int k, double clip) {
  if (UseCpuKernel(x)) return LocalNormCpu(x, k, clip);
  return LocalNormGeneric(x, k, clip);
}

torch::Tensor LocalNormGeneric(const torch::Tensor& x, int k, double clip) {
  const int pad = k / 2;
  // Reflect padding needs more pixels than the pad; tiny inputs fall back to replicate.
  const bool reflect = x.size(2) > pad && x.size(3) > pad;
  F::PadFuncOptions::mode_t mode = torch::kReplicate;
  if (reflect) mode = torch::kReflect;
  auto xp = F::pad(x, F::PadFuncOptions({pad, pad, pad, pad}).mode(mode));
  // Box filter by cumulative sums: O(1) per pixel whatever k (avg_pool2d with a 65-wide
  // window was the detector's slowest op).
  auto box = [&](const torch::Tensor& t) {
    auto c = torch::nn::functional::pad(t.cumsum(2), F::PadFuncOptions({0, 0, 1, 0}));
    auto r = c.slice(2, k) - c.slice(2, 0, c.size(2) - k);
    c = torch::nn::functional::pad(r.cumsum(3), F::PadFuncOptions({1, 0, 0, 0}));
    return (c.slice(3, k) - c.slice(3, 0, c.size(3) - k)) / static_cast<double>(k * k);
  };
  auto mean = box(xp);
  auto mean2 = box(xp * xp);
  auto std = torch::sqrt(torch::abs(mean2 - mean * mean)) + 1e-10;
  auto y = (x - mean) / (1 + std);
  if (clip > 0) y = torch::clamp(y, -clip, clip);
  return y;
}

std::pair<int64_t, int64_t> PyramidLevelSize(int64_t h, int64_t w, int level, double factor) {
  const double s = std::pow(factor, level);
  return {std::max<int64_t>(static_cast<int64_t>(h / s), 1),
          std::max<int64_t>(static_cast<int64_t>(w / s), 1)};
}

torch::Tensor PyramidLevel(const torch::Tensor& x, int level, double factor, double sigma) {
  if (level == 0) return x;
  const auto [h, w] = PyramidLevelSize(x.size(2), x.size(3), level, factor);
  return ResizeBilinear(GaussianBlur(x, sigma), h, w);
}

torch::Tensor SobelFeatures(const torch::Tensor& x, const torch::Tensor& kx,
                            const torch::Tensor& ky) {
  if (UseCpuKernel(x)) return SobelFeaturesCpu(x);
  auto dx = torch::conv2d(x, kx, {}, 1, 1);
  auto dy = torch::conv2d(x, ky, {}, 1, 1);
  auto dxx = torch::conv2d(dx, kx, {}, 1, 1);
  auto dyy = torch::conv2d(dy, ky, {}, 1, 1);
  auto dxy = torch::conv2d(dx, ky, {}, 1, 1);
  return torch::cat({dx, dx * dx, dxx, dy, dy * dy, dyy, dx * dy, dxx * dyy, dxy, dxy * dxy},
                    1);
}

KeyNetImpl::KeyNetImpl(const DetectorConfig& config) : config_(config) {
  config_.Check();
  const auto kx = torch::tensor({-1.f, 0.f, 1.f, -2.f, 0.f, 2.f, -1.f, 0.f, 1.f}).view({1, 1, 3, 3});
  // "fixed_" buffers are derived from the configuration and not stored in model files.
  sobel_x_ = register_buffer("fixed_sobel_x", kx);
  sobel_y_ = register_buffer("fixed_sobel_y", kx.transpose(2, 3).contiguous());
  blocks_ = register_module("blocks", torch::nn::ModuleList());
  int in = 10;
  for (int b = 0; b < config_.num_blocks; ++b) {
    ConvBlockImpl::Options o;
    o.in = in;
    o.out = config_.num_filters;
    o.kernel = config_.kernel_size;
    o.bias = true;
    o.bn = true;
    o.bn_affine = true;
    o.bn_eps = config_.bn_eps;
    blocks_->push_back(ConvBlock(o));
    in = config_.num_filters;
  }
  const int cat = config_.num_filters * config_.num_levels;
  final_bn_ = register_module(
      "final_bn",
      torch::nn::BatchNorm2d(torch::nn::BatchNorm2dOptions(cat).eps(config_.bn_eps).momentum(0.01)));
  last_conv_ = register_module(
      "last_conv", torch::nn::Conv2d(torch::nn::Conv2dOptions(cat, 1, config_.kernel_size)
                                         .padding(config_.kernel_size / 2)
                                         .bias(true)));
}

int KeyNetImpl::Fold() {
  torch::NoGradGuard no_grad;  // the packed weights are inference's
  int folded = 0;
  std::vector<SmallConvLayer> chain;
  for (const auto& block : *blocks_) {
    auto* b = block->as<ConvBlockImpl>();
    folded += b->Fold() ? 1 : 0;
    if (b->options().stride == 1) chain.push_back({b->weight(), b->bias(), b->options().relu});
  }
  // Shapes only: an empty input with the first block's channels.
  if (chain.size() == blocks_->size() &&
      SmallConvChainSupported(torch::empty({0, chain[0].weight.size(1), 0, 0}), chain))
    folded_blocks_ = std::make_shared<const SmallConvChain>(chain);
  return folded;
}

torch::Tensor KeyNetImpl::Blocks(const torch::Tensor& f) {
  // Folded blocks at inference: one fused chain (small_conv_cpu.h), the intermediate maps
  // kept in cache.
  if (folded_blocks_ && folded_blocks_->Supports(f)) {
    RecordFlops(2 * f.size(0) * f.size(2) * f.size(3) * folded_blocks_->MacsPerPixel());
    return folded_blocks_->Run(f);
  }
  auto y = f;
  for (const auto& block : *blocks_) y = block->as<ConvBlockImpl>()->forward(y);
  return y;
}

torch::Tensor KeyNetImpl::forward(const torch::Tensor& image) {
  const int64_t h = image.size(2), w = image.size(3);
  std::vector<torch::Tensor> levels;
  torch::Tensor blurred;  // every level above the first resizes the same blurred input
  // Named scopes: the profile's per-stage rows (free when no profiler runs).
  for (int l = 0; l < config_.num_levels; ++l) {
    torch::Tensor f;
    {
      RECORD_USER_SCOPE("hddnet::detector.handcrafted");
      // HDD-Net's detector: normalised Gaussian sigma 1.5 on the full-resolution input
      // (PyramidLevel's definition).
      torch::Tensor level = image;
      if (l > 0) {
        if (!blurred.defined()) blurred = GaussianBlur(image, kDetectorPyramidSigma);
        const auto [lh, lw] = PyramidLevelSize(h, w, l, config_.level_factor);
        level = ResizeBilinear(blurred, lh, lw);
      }
      auto x = LocalNorm(level, config_.local_norm_size, 0.0);
      f = SobelFeatures(x, sobel_x_, sobel_y_);
    }
    {
      RECORD_USER_SCOPE("hddnet::detector.blocks");
      levels.push_back(Blocks(f));
    }
  }
  RECORD_USER_SCOPE("hddnet::detector.head");
  if (!torch::GradMode::is_enabled() && !final_bn_->is_training() &&
      SmallConvHeadSupported(levels, last_conv_->weight)) {
    // Resize, batch-norm and last conv fused, without the full-resolution map.
    const auto [scale, shift] = InferenceAffine(*final_bn_);
    auto score = SmallConvHeadCpu(levels, h, w, scale, shift, last_conv_->weight,
                                  last_conv_->bias, /*relu=*/true);
    RecordConvFlops(score, last_conv_->weight);
    return score;
  }
  for (auto& level : levels) level = ResizeBilinear(level, h, w);
  auto y = BatchNormReluOwned(torch::cat(levels, 1), *final_bn_, /*relu=*/false);
  torch::Tensor score;
  if (!torch::GradMode::is_enabled() && y.device().is_cpu() && y.scalar_type() == torch::kFloat32) {
    score = Conv2dSingleOutputCpu(y, last_conv_->weight, last_conv_->bias);
  } else {
    score = last_conv_->forward(y);
  }
  RecordConvFlops(score, last_conv_->weight);
  return torch::relu(score);
}

}  // namespace hddnet::nets
