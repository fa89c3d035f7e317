#include "nets/quantized_conv.h"

#include <ATen/Context.h>
#include <ATen/Parallel.h>
#include <ATen/core/dispatch/Dispatcher.h>
#include <ATen/native/quantized/PackedParams.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "nets/layers.h"
#include "util/error.h"
#include "util/isa_dispatch.h"

namespace hddnet::nets {

namespace {

using PackedPtr = c10::intrusive_ptr<ConvPackedParamsBase<2>>;

// LibTorch 1.13's operator schemas (aten/src/ATen/native/quantized/library.cpp).
PackedPtr Prepack(const torch::Tensor& qweight, const torch::Tensor& bias, int64_t stride,
                  int64_t pad) {
  static const auto op =
      c10::Dispatcher::singleton()
          .findSchemaOrThrow("quantized::conv2d_prepack", "")
          .typed<PackedPtr(torch::Tensor, c10::optional<torch::Tensor>, torch::List<int64_t>,
                           torch::List<int64_t>, torch::List<int64_t>, int64_t)>();
  return op.call(qweight, bias, torch::List<int64_t>({stride, stride}),
                 torch::List<int64_t>({pad, pad}), torch::List<int64_t>({1, 1}), 1);
}

torch::Tensor ConvRelu(const torch::Tensor& qx, const PackedPtr& packed, double scale) {
  static const auto op = c10::Dispatcher::singleton()
                             .findSchemaOrThrow("quantized::conv2d_relu", "new")
                             .typed<torch::Tensor(torch::Tensor, const PackedPtr&, double, int64_t)>();
  return op.call(qx, packed, scale, 0);
}

__attribute__((always_inline)) inline void QuantizeRowImpl(const float* __restrict src, int64_t n,
                                                            float inv, uint8_t* __restrict dst) {
  for (int64_t i = 0; i < n; ++i)
    dst[i] = static_cast<uint8_t>(static_cast<int>(std::min(std::max(src[i] * inv + 0.5f, 0.f), 255.f)));
}

bool OneDnnEngine() {
  const auto engines = at::globalContext().supportedQEngines();
  return std::find(engines.begin(), engines.end(), at::QEngine::ONEDNN) != engines.end();
}

}  // namespace

HDDNET_ISA_DISPATCH(QuantizeRowNonNegative, QuantizeRowImpl, (const float* src, int64_t n, float inv_scale, uint8_t* dst), (src, n, inv_scale, dst))

struct QuantizedConvChain::Packed {
  PackedPtr packed;
  int64_t flops_per_output = 0;  // 2 x C x kh x kw, for the profile
};

QuantizedConvLayer QuantizedConvLayer::FromBlock(const ConvBlockImpl& b) {
  HDDNET_CHECK(b.IsPlainConv() && b.options().relu, "int8: a block is not a folded conv + ReLU");
  QuantizedConvLayer l;
  l.weight = b.weight().detach().to(torch::kFloat32).contiguous();
  l.bias = b.bias().defined() ? b.bias().detach().to(torch::kFloat32).contiguous()
                              : torch::zeros({l.weight.size(0)});
  l.stride = b.options().stride;
  return l;
}

QuantizedConvLayer SplitSignedFirstChannel(const QuantizedConvLayer& layer) {
  QuantizedConvLayer l = layer;
  const auto w0 = layer.weight.slice(1, 0, 1);
  l.weight = torch::cat({w0, -w0, layer.weight.slice(1, 1)}, 1).contiguous();
  return l;
}

bool QuantizedConvChain::Available() {
  static const bool available = OneDnnEngine();
  return available;
}

QuantizedConvChain::QuantizedConvChain(const std::vector<QuantizedConvLayer>& layers,
                                       double clip)
    : scale_(clip / 255.0) {
  HDDNET_CHECK(Available(), "int8 convolutions need LibTorch's oneDNN quantized engine");
  HDDNET_CHECK(clip > 0, "int8: the clip must be positive");
  // The engine is process-wide; only this code quantizes.
  at::globalContext().setQEngine(at::QEngine::ONEDNN);
  torch::NoGradGuard no_grad;
  for (const auto& l : layers) {
    const auto w = l.weight.to(torch::kFloat32).contiguous();
    const auto out = w.size(0);
    const auto wscale = (w.abs().flatten(1).amax(1).clamp_min(1e-12) / 127.0).to(torch::kDouble);
    const auto qw = torch::quantize_per_channel(w, wscale, torch::zeros({out}, torch::kLong), 0,
                                                torch::kQInt8);
    auto p = std::make_unique<Packed>();
    p->packed = Prepack(qw, l.bias.to(torch::kFloat32).contiguous(), l.stride, w.size(2) / 2);
    p->flops_per_output = 2 * w.size(1) * w.size(2) * w.size(3);
    layers_.push_back(std::move(p));
  }
}

QuantizedConvChain::~QuantizedConvChain() = default;

torch::Tensor QuantizedConvChain::Run(const torch::Tensor& q_in) const {
  HDDNET_CHECK(q_in.scalar_type() == torch::kQUInt8 && q_in.q_zero_point() == 0 &&
                   std::abs(q_in.q_scale() - scale_) <= 1e-9 * scale_,
               "QuantizedConvChain: the input is not quint8 at the chain's scale");
  torch::Tensor q = q_in;
  for (const auto& layer : layers_) {
    q = ConvRelu(q, layer->packed, scale_);
    RecordFlops(q.numel() * layer->flops_per_output);
  }
  return q;
}

torch::Tensor QuantizeNonNegative(const torch::Tensor& x_in, double scale) {
  const auto format = x_in.dim() == 4 ? torch::MemoryFormat::ChannelsLast
                                      : torch::MemoryFormat::Contiguous;
  const auto x = x_in.contiguous(format);
  HDDNET_CHECK(x.scalar_type() == torch::kFloat32 || x.scalar_type() == torch::kBFloat16,
               "QuantizeNonNegative: float or bf16 input");
  auto q = at::_empty_affine_quantized(x.sizes(), x.options().dtype(torch::kQUInt8), scale, 0,
                                       format);
  auto* out = reinterpret_cast<uint8_t*>(q.data_ptr());
  const int64_t n = x.numel();
  const float inv = static_cast<float>(1.0 / scale);
  const bool bf16 = x.scalar_type() == torch::kBFloat16;
  const void* in = x.data_ptr();
  at::parallel_for(0, n, 1 << 16, [&](int64_t b, int64_t e) {
    if (bf16) {
      // bf16 is the top half of a float: widen a block, then the float rule.
      const auto* s = static_cast<const uint16_t*>(in);
      float block[1024];
      for (int64_t i = b; i < e; i += 1024) {
        const int64_t m = std::min<int64_t>(1024, e - i);
        for (int64_t k = 0; k < m; ++k) {
          const uint32_t bits = static_cast<uint32_t>(s[i + k]) << 16;
          std::memcpy(&block[k], &bits, 4);
        }
        QuantizeRowNonNegative(block, m, inv, out + i);
      }
    } else {
      QuantizeRowNonNegative(static_cast<const float*>(in) + b, e - b, inv, out + b);
    }
  });
  return q;
}

torch::Tensor DequantizeNonNegative(const torch::Tensor& q_in) {
  HDDNET_CHECK(q_in.scalar_type() == torch::kQUInt8 && q_in.q_zero_point() == 0,
               "DequantizeNonNegative: quint8 with zero point 0");
  const auto format = q_in.dim() == 4 && q_in.is_contiguous(torch::MemoryFormat::ChannelsLast)
                          ? torch::MemoryFormat::ChannelsLast
                          : torch::MemoryFormat::Contiguous;
  const auto q = q_in.contiguous(format);
  auto x = torch::empty(q.sizes(), torch::TensorOptions().dtype(torch::kFloat32).memory_format(format));
  const auto* in = reinterpret_cast<const uint8_t*>(q.data_ptr());
  float* out = x.data_ptr<float>();
  const float scale = static_cast<float>(q.q_scale());
  at::parallel_for(0, q.numel(), 1 << 16, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) out[i] = static_cast<float>(in[i]) * scale;
  });
  return x;
}

}  // namespace hddnet::nets
