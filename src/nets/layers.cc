#include "nets/layers.h"

#include <cmath>

#include "nets/batch_norm_relu.h"
#include "nets/detector_cpu.h"

namespace hddnet::nets {

namespace F = torch::nn::functional;

ConvBlockImpl::ConvBlockImpl(const Options& o) : options_(o) {
  weight_ = register_parameter("weight", torch::empty({o.out, o.in, o.kernel, o.kernel}));
  // He (fan-in) initialisation, as the release's variance_scaling_initializer.
  torch::nn::init::kaiming_normal_(weight_, 0.0, torch::kFanIn, torch::kReLU);
  if (o.bias) bias_ = register_parameter("bias", torch::zeros({o.out}));
  if (o.bn) {
    bn_ = register_module(
        "bn", torch::nn::BatchNorm2d(
                  torch::nn::BatchNorm2dOptions(o.out).eps(o.bn_eps).momentum(0.01).affine(
                      o.bn_affine)));
  }
}

void RecordFlops(int64_t flops) {
  // An empty scope; its name is only built while a profiler is active.
  RECORD_USER_SCOPE(kFlopScopePrefix + std::to_string(flops));
}

void RecordConvFlops(const torch::Tensor& y, const torch::Tensor& weight) {
  RecordFlops(2 * y.numel() * weight.size(1) * weight.size(2) * weight.size(3));
}

torch::Tensor ConvBlockImpl::forward(const torch::Tensor& x) {
  const int pad = options_.kernel / 2;
  torch::Tensor y = torch::conv2d(x, weight_, bias_, options_.stride, pad);
  RecordConvFlops(y, weight_);
  if (bn_ && !folded_) return BatchNormRelu(y, *bn_, options_.relu);
  if (!options_.relu) return y;
  // In place without autograd: no second full-size activation per layer at inference.
  return torch::GradMode::is_enabled() ? torch::relu(y) : y.relu_();
}

bool ConvBlockImpl::Fold() {
  if (!bn_ || folded_) return false;
  torch::NoGradGuard no_grad;
  const auto inv_std = torch::rsqrt(bn_->running_var + options_.bn_eps);
  auto scale = inv_std;
  auto shift = -bn_->running_mean * inv_std;
  if (options_.bn_affine) {
    scale = scale * bn_->weight;
    shift = shift * bn_->weight + bn_->bias;
  }
  torch::Tensor new_bias = shift.clone();
  if (bias_.defined()) new_bias += bias_ * scale;
  weight_.mul_(scale.view({-1, 1, 1, 1}));
  if (bias_.defined()) {
    bias_.copy_(new_bias);
  } else {
    bias_ = register_parameter("bias", new_bias, /*requires_grad=*/false);
  }
  folded_ = true;
  return true;
}

torch::Tensor GaussianBlur(const torch::Tensor& x, double sigma) {
  const int radius = static_cast<int>(std::ceil(2 * sigma));  // 7 taps for sigma 1.5
  std::vector<float> taps;
  double sum = 0;
  for (int i = -radius; i <= radius; ++i) {
    taps.push_back(static_cast<float>(std::exp(-i * i / (2 * sigma * sigma))));
    sum += taps.back();
  }
  for (auto& t : taps) t = static_cast<float>(t / sum);
  // The image side needs no gradient: a fused kernel (LibTorch's depthwise convolution
  // took ~3 ms a 640x480 plane).
  if (x.device().is_cpu() && x.scalar_type() == torch::kFloat32 && !x.requires_grad())
    return SeparableBlurCpu(x, taps);
  const auto k = torch::tensor(taps, x.options());
  const int64_t n = static_cast<int64_t>(taps.size());
  const int64_t c = x.size(1);
  auto kv = k.view({1, 1, n, 1}).expand({c, 1, n, 1}).contiguous();
  auto kh = k.view({1, 1, 1, n}).expand({c, 1, 1, n}).contiguous();
  auto y = torch::conv2d(x, kv, {}, 1, torch::IntArrayRef{radius, 0}, 1, c);
  return torch::conv2d(y, kh, {}, 1, torch::IntArrayRef{0, radius}, 1, c);
}

torch::Tensor ResizeBilinear(const torch::Tensor& x_in, int64_t h, int64_t w) {
  if (x_in.size(2) == h && x_in.size(3) == w) return x_in;
  // bfloat16 (training under autocast) resizes in float: LibTorch 1.13's bf16 bilinear
  // backward on the CPU is ~8x slower than float's.
  const auto x = x_in.scalar_type() == torch::kBFloat16 ? x_in.to(torch::kFloat32) : x_in;
  return F::interpolate(x, F::InterpolateFuncOptions()
                               .size(std::vector<int64_t>{h, w})
                               .mode(torch::kBilinear)
                               .align_corners(true));
}

}  // namespace hddnet::nets
