#include "nets/descriptor.h"

#include <cmath>

#include "nets/batch_norm_relu.h"
#include "nets/handcrafted_cpu.h"
#include "nets/keynet.h"
#include "nets/layers.h"
#include "util/error.h"

namespace hddnet::nets {

namespace F = torch::nn::functional;
using torch::indexing::None;
using torch::indexing::Slice;

namespace {

constexpr double kPi = 3.14159265358979323846;

// Farid's 7-tap derivative (d) and prefilter (p), as in the release.
const float kFaridP[7] = {0.004711f, 0.069321f, 0.245410f, 0.361117f,
                          0.245410f, 0.069321f, 0.004711f};
const float kFaridD[7] = {0.018708f, 0.125376f, 0.193091f, 0.f,
                          -0.193091f, -0.125376f, -0.018708f};

// Rotates a k x k kernel by phi0 in [-45, 45) degrees about its centre, output pixel
// (x, y) reading the input at R(phi0) (p - c) + c (TF's contrib.image.rotate mapping).
torch::Tensor RotateSmall(const torch::Tensor& k, double phi0_deg, bool nearest) {
  const int n = static_cast<int>(k.size(0));
  const double c = (n - 1) / 2.0;
  const double a = phi0_deg * kPi / 180.0;
  const double ca = std::cos(a), sa = std::sin(a);
  auto acc = k.accessor<float, 2>();
  auto out = torch::zeros_like(k);
  auto o = out.accessor<float, 2>();
  auto at = [&](int r, int col) -> double {
    return (r < 0 || r >= n || col < 0 || col >= n) ? 0.0 : acc[r][col];
  };
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) {
      const double xi = ca * (x - c) - sa * (y - c) + c;
      const double yi = sa * (x - c) + ca * (y - c) + c;
      double v;
      if (nearest) {
        v = at(static_cast<int>(std::round(yi)), static_cast<int>(std::round(xi)));
      } else {
        const int x0 = static_cast<int>(std::floor(xi)), y0 = static_cast<int>(std::floor(yi));
        const double fx = xi - x0, fy = yi - y0;
        v = (1 - fy) * ((1 - fx) * at(y0, x0) + fx * at(y0, x0 + 1)) +
            fy * ((1 - fx) * at(y0 + 1, x0) + fx * at(y0 + 1, x0 + 1));
      }
      o[y][x] = static_cast<float>(v);
    }
  }
  return out;
}

// Any angle: reduce to [-45, 45) plus quarter turns, so that rotations 90 degrees apart
// are exact rot90s of each other (pixel-exact rotation equivariance by construction).
torch::Tensor Rotate(const torch::Tensor& k, double phi_deg, bool nearest) {
  const int q = static_cast<int>(std::floor((phi_deg + 45.0) / 90.0));
  const double phi0 = phi_deg - 90.0 * q;
  auto r = RotateSmall(k, phi0, nearest);
  const int turns = ((q % 4) + 4) % 4;
  return turns ? torch::rot90(r, turns, {0, 1}).contiguous() : r;
}

torch::Tensor CircularMask(int n) {
  auto m = torch::zeros({n, n});
  const double c = (n - 1) / 2.0, r = n / 2.0;
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x)
      if (std::hypot(x - c, y - c) <= r) m[y][x] = 1.f;
  return m;
}

// Orientation angles in degrees. Release: 8 groups x 5 rotations, 4.5 deg apart,
// -4.5..171 deg; paper: R angles 360/R apart.
std::vector<double> Angles(const DescriptorConfig& c) {
  std::vector<double> a;
  if (c.variant == DescriptorVariant::kRelease) {
    const double step = 180.0 / c.num_orientations;
    for (int j = 0; j < c.num_orientations; ++j) a.push_back((j - 1) * step);
  } else {
    const double step = 360.0 / c.num_orientations;
    for (int j = 0; j < c.num_orientations; ++j) a.push_back(j * step);
  }
  return a;
}

// Release's second bank: the orthogonal filter rotate(K, theta) per orientation.
torch::Tensor OrthogonalFilterBank(const DescriptorConfig& c) {
  const auto base = BaseFilter(c);
  const auto mask = CircularMask(c.hc_kernel_size);
  std::vector<torch::Tensor> fs;
  for (double a : Angles(c)) fs.push_back(Rotate(base, a, /*nearest=*/true) * mask);
  return torch::stack(fs).unsqueeze(1);
}

}  // namespace

torch::Tensor BaseFilter(const DescriptorConfig& c) {
  const int n = c.hc_kernel_size;
  auto k = torch::zeros({n, n});
  if (c.variant == DescriptorVariant::kRelease) {
    HDDNET_CHECK(n == 7, "release descriptor: the Farid kernel is 7x7 (hc_kernel_size = ", n, ")");
    for (int i = 0; i < 7; ++i)
      for (int j = 0; j < 7; ++j) k[i][j] = kFaridD[i] * kFaridP[j];
    return k;
  }
  // Odd-symmetric Gabor: carrier across rows (positive when the top is brighter, like
  // the Farid kernel), envelope elongated along the edge by 1/gamma, L1-normalised.
  const double cc = (n - 1) / 2.0;
  const double s2 = 2 * c.gabor_sigma * c.gabor_sigma;
  double l1 = 0;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      const double y = i - cc, x = j - cc;
      const double g = std::exp(-(y * y + c.gabor_gamma * c.gabor_gamma * x * x) / s2) *
                       std::sin(-2 * kPi * y / c.gabor_lambda);
      k[i][j] = static_cast<float>(g);
      l1 += std::abs(g);
    }
  }
  return k / static_cast<float>(l1);
}

torch::Tensor OrientedFilterBank(const DescriptorConfig& c) {
  const auto base = BaseFilter(c);
  const auto mask = CircularMask(c.hc_kernel_size);
  const bool release = c.variant == DescriptorVariant::kRelease;
  std::vector<torch::Tensor> fs;
  for (double a : Angles(c)) {
    // Release: the main filter is rotate(K, theta - 90), nearest neighbour as in TF;
    // paper: bilinear rotation of the Gabor.
    fs.push_back(release ? Rotate(base, a - 90.0, true) * mask : Rotate(base, a, false) * mask);
  }
  return torch::stack(fs).unsqueeze(1);
}

HybridDescriptorImpl::HybridDescriptorImpl(const DescriptorConfig& config) : config_(config) {
  config_.Check();
  auto bank = OrientedFilterBank(config_);
  if (config_.variant == DescriptorVariant::kRelease) {
    // Interleave per group: [main x pool_size, orthogonal x pool_size] so that one
    // grouped slice of the bank serves one group.
    auto orth = OrthogonalFilterBank(config_);
    const int groups = config_.num_orientations / config_.pool_size;
    std::vector<torch::Tensor> parts;
    for (int g = 0; g < groups; ++g) {
      parts.push_back(bank.slice(0, g * config_.pool_size, (g + 1) * config_.pool_size));
      parts.push_back(orth.slice(0, g * config_.pool_size, (g + 1) * config_.pool_size));
    }
    bank = torch::cat(parts, 0);
  }
  filters_ = register_buffer("fixed_filters", bank.contiguous());
  filter_taps_ = filters_.ne(0).sum().item<int64_t>();
  const int hc = config_.NumHandcraftedChannels();
  hc_bn_ = register_module(
      "hc_bn", torch::nn::BatchNorm2d(
                   torch::nn::BatchNorm2dOptions(hc).eps(config_.bn_eps).momentum(0.01).affine(false)));
  trunk_ = register_module("trunk", torch::nn::Sequential());
  const int strides[6] = {1, 1, 2, 1, 2, 1};
  int in = 1 + hc;
  for (int i = 0; i < 6; ++i) {
    ConvBlockImpl::Options o;
    o.in = in;
    o.out = config_.trunk_channels[i];
    o.kernel = 3;
    o.stride = strides[i];
    o.bn_eps = config_.bn_eps;
    trunk_->push_back(ConvBlock(o));
    in = o.out;
  }
  fusion_ = register_module("fusion", torch::nn::Sequential());
  in = config_.trunk_channels.back() * config_.num_levels;
  for (int c : config_.fusion_channels) {
    ConvBlockImpl::Options o;
    o.in = in;
    o.out = c;
    o.bn_eps = config_.bn_eps;
    fusion_->push_back(ConvBlock(o));
    in = c;
  }
  ConvBlockImpl::Options last;
  last.in = in;
  last.out = config_.dim;
  last.bn = false;
  last.relu = false;
  fusion_->push_back(ConvBlock(last));
}

namespace {

// torch::cat along the rows (dim 2). LibTorch 1.13 concatenates quantized tensors in
// place only along the channels; along the rows it dequantizes and quantizes again
// (0.23 s per 1600x1200 image), so int8 strips are joined as their integers.
torch::Tensor CatRows(const std::vector<torch::Tensor>& parts) {
  if (!parts.front().is_quantized()) return torch::cat(parts, 2);
  std::vector<torch::Tensor> ints;
  for (const auto& p : parts) ints.push_back(p.int_repr());
  const auto& q = parts.front();
  return at::_make_per_tensor_quantized_tensor(
      torch::cat(ints, 2).contiguous(torch::MemoryFormat::ChannelsLast), q.q_scale(),
      q.q_zero_point());
}

// The hand-crafted block's FLOPs for the profile: 2 per non-zero filter tap and pixel (the
// pooling's comparisons are not counted).
void RecordHandcraftedFlops(const torch::Tensor& x, int64_t filter_taps) {
  RecordFlops(2 * x.size(0) * x.size(2) * x.size(3) * filter_taps);
}

}  // namespace

torch::Tensor HybridDescriptorImpl::HandcraftedFeatures(const torch::Tensor& x) {
  RecordHandcraftedFlops(x, filter_taps_);
  if (x.device().is_cpu() && x.scalar_type() == torch::kFloat32 && !x.requires_grad())
    return HandcraftedFeaturesCpu(x, filters_, config_);
  return HandcraftedFeaturesGeneric(x);
}

torch::Tensor HybridDescriptorImpl::HandcraftedFeaturesGeneric(const torch::Tensor& x) {
  const int pad = config_.hc_kernel_size / 2;
  if (config_.variant == DescriptorVariant::kRelease) {
    // Two groups per convolution: few large ops, peak memory 4 x pool_size maps.
    const int p = config_.pool_size;
    const int groups = config_.num_orientations / p;
    constexpr int kGroupsPerChunk = 2;
    std::vector<torch::Tensor> out;
    for (int g0 = 0; g0 < groups; g0 += kGroupsPerChunk) {
      const int ng = std::min(kGroupsPerChunk, groups - g0);
      auto r = torch::conv2d(x, filters_.slice(0, 2 * p * g0, 2 * p * (g0 + ng)), {}, 1, pad);
      // r: [main x p, orthogonal x p] per group.
      r = r.view({r.size(0), ng, 2, p, r.size(2), r.size(3)});
      auto f = r.select(2, 0), o = r.select(2, 1);  // B x ng x p x H x W
      std::vector<torch::Tensor> types;
      for (const auto& t : {f, o * f, f * f, torch::relu(f), torch::relu(-f)})
        types.push_back(t.amax(2));  // max over the group's rotations
      out.push_back(torch::stack(types, 2).flatten(1, 2));  // [f, g*f, f^2, f+, f-] per group
    }
    return torch::cat(out, 1);
  }
  // Paper: h_r, split into [h, h+, -h-], cyclic max over pool_size neighbouring
  // orientations centred on every pool_stride-th one.
  auto h = torch::conv2d(x, filters_, {}, 1, pad);
  const int half = config_.pool_size / 2;
  std::vector<torch::Tensor> types;
  for (const auto& t : {h, torch::relu(h), torch::relu(-h)}) {
    auto m = t;
    for (int s = 1; s <= half; ++s)
      m = torch::max(m, torch::max(torch::roll(t, {s}, {1}), torch::roll(t, {-s}, {1})));
    types.push_back(m.index({Slice(), Slice(None, None, config_.pool_stride)}));
  }
  auto st = torch::stack(types, 2);  // B x O x 3 x H x W, orientation-major
  return st.flatten(1, 2);
}

torch::Tensor HybridDescriptorImpl::TrunkOn(const torch::Tensor& x) {
  const bool inference = !torch::GradMode::is_enabled() && !hc_bn_->is_training();
  torch::Tensor input;
  {
    RECORD_USER_SCOPE("hddnet::descriptor.handcrafted");
    if (inference && x.device().is_cpu() && x.scalar_type() == torch::kFloat32) {
      RecordHandcraftedFlops(x, filter_taps_);
      const auto [scale, shift] = InferenceAffine(*hc_bn_);
      if (qtrunk_) {
        input = HandcraftedTrunkInputQuantizedCpu(x, filters_, config_, scale, shift,
                                                  qtrunk_->scale());
      } else {
        input = HandcraftedTrunkInputCpu(x, filters_, config_, scale, shift);
      }
    } else {
      auto hc = BatchNormReluOwned(HandcraftedFeatures(x), *hc_bn_, /*relu=*/true);
      // Channels-last convolutions are 1.1-2x faster on this CPU (oneDNN's blocked layout).
      // Concatenated straight into a channels-last tensor: no third full-size copy.
      input = torch::empty({x.size(0), x.size(1) + hc.size(1), x.size(2), x.size(3)},
                           hc.options().memory_format(torch::MemoryFormat::ChannelsLast));
      torch::cat_out(input, {x, hc}, 1);
      // The int8 trunk's input from the same values (any device but the fused kernel's).
      if (qtrunk_ && inference) {
        input = QuantizeNonNegative(
            torch::cat({torch::relu(input.slice(1, 0, 1)), torch::relu(-input.slice(1, 0, 1)),
                        input.slice(1, 1)}, 1),
            qtrunk_->scale());
      }
    }
  }
  RECORD_USER_SCOPE("hddnet::descriptor.trunk");
  // int8: a quint8 map, which the levels' resize and concatenation keep (one scale).
  if (qtrunk_ && inference) return qtrunk_->Run(input);
  return trunk_->forward(input);
}

void HybridDescriptorImpl::EnableInt8(double clip) {
  std::vector<QuantizedConvLayer> trunk, fusion;
  for (size_t i = 0; i < trunk_->size(); ++i)
    trunk.push_back(QuantizedConvLayer::FromBlock(*trunk_[i]->as<ConvBlockImpl>()));
  trunk[0] = SplitSignedFirstChannel(trunk[0]);
  for (size_t i = 0; i + 1 < fusion_->size(); ++i)
    fusion.push_back(QuantizedConvLayer::FromBlock(*fusion_[i]->as<ConvBlockImpl>()));
  qtrunk_ = std::make_shared<QuantizedConvChain>(trunk, clip);
  qfusion_ = std::make_shared<QuantizedConvChain>(fusion, clip);
}

torch::Tensor HybridDescriptorImpl::Fusion(const torch::Tensor& x) {
  if (!x.is_quantized()) return fusion_->forward(x);
  // int8: the ReLU layers in int8, the last (signed output) in float or bf16.
  auto y = DequantizeNonNegative(qfusion_->Run(x));
  return fusion_[fusion_->size() - 1]->as<ConvBlockImpl>()->forward(y);
}

torch::Tensor HybridDescriptorImpl::Level(const torch::Tensor& image, int level) {
  auto x = PyramidLevel(image, level, config_.level_factor, config_.level_sigma);
  x = LocalNorm(x, config_.local_norm_size, config_.local_norm_clip);
  const int64_t h = x.size(2), w = x.size(3);
  const int64_t max_rows =
      std::max<int64_t>(kStripMinRows, strip_pixels_ / std::max<int64_t>(w, 1) / 4 * 4);
  if (torch::GradMode::is_enabled() || strip_pixels_ <= 0 || h <= max_rows + 2 * kStripHalo)
    return TrunkOn(x);
  // Inference on a large level: the hand-crafted block and the trunk run on horizontal
  // strips, so that their full-resolution activations (41 + 32 + 32 channels, ~1 GB at
  // 1600x1200) are strip-sized. Each strip reads kStripHalo rows beyond its own on
  // each side, more than the block's and trunk's receptive-field radius (3 + 11 px),
  // and starts on a multiple of the trunk's stride (4), so the strips' rows equal the
  // whole level's exactly (tested). Local normalisation runs on the whole level first:
  // its window (31 px) is larger than the halo.
  const int64_t n = (h + max_rows - 1) / max_rows;
  const int64_t rows = ((h + n - 1) / n + kStride - 1) / kStride * kStride;
  std::vector<torch::Tensor> parts;
  for (int64_t r0 = 0; r0 < h; r0 += rows) {
    const int64_t r1 = std::min(h, r0 + rows);
    const int64_t a = std::max<int64_t>(0, r0 - kStripHalo), b = std::min(h, r1 + kStripHalo);
    auto y = TrunkOn(x.slice(2, a, b));
    // Output row i is centred on input row a + 4 i; this strip owns input rows [r0, r1).
    const int64_t i0 = (r0 - a) / kStride, i1 = i0 + (r1 - r0 + kStride - 1) / kStride;
    parts.push_back(y.slice(2, i0, i1));
  }
  return CatRows(parts);
}

torch::Tensor HybridDescriptorImpl::forward(const torch::Tensor& image) {
  const int64_t h = image.size(2) / DescriptorConfig::kStride;
  const int64_t w = image.size(3) / DescriptorConfig::kStride;
  std::vector<torch::Tensor> levels;
  for (int l = 0; l < config_.num_levels; ++l) levels.push_back(ResizeBilinear(Level(image, l), h, w));
  RECORD_USER_SCOPE("hddnet::descriptor.fusion");
  const int64_t max_rows =
      std::max<int64_t>(kFusionStripMinRows, strip_pixels_ / kFusionStripDivisor / std::max<int64_t>(w, 1));
  if (torch::GradMode::is_enabled() || strip_pixels_ <= 0 || h <= max_rows + 2 * kFusionStripHalo)
    return Fusion(torch::cat(levels, 1));
  // Inference: the fusion on horizontal strips too. Its input, the levels' concatenation
  // (3 x 128 channels), and its activations would otherwise be ~0.4 GB at 1600x1200. Its
  // three 3x3 convolutions see 3 rows either side; the halo is larger, so strips equal the
  // whole map (tested).
  const int64_t n = (h + max_rows - 1) / max_rows;
  const int64_t rows = (h + n - 1) / n;
  std::vector<torch::Tensor> parts;
  for (int64_t r0 = 0; r0 < h; r0 += rows) {
    const int64_t r1 = std::min(h, r0 + rows);
    const int64_t a = std::max<int64_t>(0, r0 - kFusionStripHalo);
    const int64_t b = std::min(h, r1 + kFusionStripHalo);
    std::vector<torch::Tensor> strip;
    for (const auto& level : levels) strip.push_back(level.slice(2, a, b));
    parts.push_back(Fusion(torch::cat(strip, 1)).slice(2, r0 - a, r1 - a));
  }
  return torch::cat(parts, 2);
}

torch::Tensor SampleDescriptors(const torch::Tensor& map, const torch::Tensor& points,
                                int stride) {
  const auto h = map.size(2), w = map.size(3);
  // Cell (i, j) sits on pixel (stride * i, stride * j): cell coordinate = pixel / stride,
  // normalised for grid_sample with align_corners = true.
  auto u = points.select(2, 0) / stride;
  auto v = points.select(2, 1) / stride;
  auto gx = w > 1 ? u * (2.0 / (w - 1)) - 1.0 : torch::zeros_like(u);
  auto gy = h > 1 ? v * (2.0 / (h - 1)) - 1.0 : torch::zeros_like(v);
  auto grid = torch::stack({gx, gy}, 2).unsqueeze(2).to(map.dtype());  // B x N x 1 x 2
  auto d = F::grid_sample(map, grid, F::GridSampleFuncOptions()
                                         .mode(torch::kBilinear)
                                         .padding_mode(torch::kBorder)
                                         .align_corners(true));
  d = d.squeeze(3).permute({0, 2, 1});  // B x N x D
  return F::normalize(d, F::NormalizeFuncOptions().p(2).dim(2).eps(1e-12));
}

}  // namespace hddnet::nets
