#include "nets/batch_norm_relu.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <mutex>
#include <vector>

#include "util/isa_dispatch.h"

namespace hddnet::nets {

namespace {

using torch::Tensor;
using torch::autograd::AutogradContext;
using torch::autograd::tensor_list;

// Element access for float and bfloat16 (round to nearest even, as c10::BFloat16).
inline float Load(const float* p, int64_t i) { return p[i]; }
inline float Load(const uint16_t* p, int64_t i) {
  // __builtin_bit_cast, not memcpy: GCC vectorises only the former here.
  return __builtin_bit_cast(float, static_cast<uint32_t>(p[i]) << 16);
}
inline void Store(float* p, int64_t i, float v) { p[i] = v; }
inline void Store(uint16_t* p, int64_t i, float v) {
  uint32_t bits = __builtin_bit_cast(uint32_t, v);
  bits += 0x7FFFu + ((bits >> 16) & 1u);
  p[i] = static_cast<uint16_t>(bits >> 16);
}

// Layout of a 4-D activation as rows x channels x inner: channels-last is (N*H*W) x C x 1,
// NCHW is N x C x (H*W).
struct Layout {
  int64_t rows, channels, inner;
  bool channels_last;
};

Layout LayoutOf(const Tensor& x) {
  const int64_t n = x.size(0), c = x.size(1), hw = x.size(2) * x.size(3);
  if (x.is_contiguous(torch::MemoryFormat::ChannelsLast) && !x.is_contiguous())
    return {n * hw, c, 1, true};
  return {n, c, hw, false};
}

// Rows are summed in float over blocks this long, then in double: float speed, double
// accuracy over millions of elements.
constexpr int64_t kBlock = 64;

// The element kernels, each compiled for AVX-512, AVX2 and baseline x86-64
// (HDDNET_ISA_DISPATCH). A "row" is one channels-last pixel (C channels, per-channel
// constants); a "run" is `n` consecutive NCHW elements of one channel (scalar constants).

// acc_s[c] += sum (x - k), acc_q[c] += sum (x - k)^2 over `rows` rows.
template <typename T>
__attribute__((always_inline)) inline void StatsRowsT(const T* __restrict x, int64_t rows, int64_t c,
                                                      const float* __restrict k, float* __restrict acc_s,
                                                      float* __restrict acc_q) {
  for (int64_t r = 0; r < rows; ++r, x += c)
    for (int64_t i = 0; i < c; ++i) {
      const float v = Load(x, i) - k[i];
      acc_s[i] += v;
      acc_q[i] += v * v;
    }
}
template <typename T>
__attribute__((always_inline)) inline void StatsRunT(const T* __restrict x, int64_t n, float k, float* s,
                                                     float* q) {
  float a = 0, b = 0;
  for (int64_t i = 0; i < n; ++i) {
    const float v = Load(x, i) - k;
    a += v;
    b += v * v;
  }
  *s += a;
  *q += b;
}
// y = max(lo, x scale + shift).
template <typename T>
__attribute__((always_inline)) inline void ForwardRowsT(const T* __restrict x, T* __restrict y, int64_t rows,
                                                        int64_t c, const float* __restrict a,
                                                        const float* __restrict b, float lo) {
  for (int64_t r = 0; r < rows; ++r, x += c, y += c)
    for (int64_t i = 0; i < c; ++i) Store(y, i, std::max(lo, Load(x, i) * a[i] + b[i]));
}
template <typename T>
__attribute__((always_inline)) inline void ForwardRunT(const T* __restrict x, T* __restrict y, int64_t n,
                                                       float a, float b, float lo) {
  for (int64_t i = 0; i < n; ++i) Store(y, i, std::max(lo, Load(x, i) * a + b));
}
// acc_g += sum gm, acc_gx += sum gm xhat, gm = g where x scale + shift > lo (lo = -inf:
// no ReLU), xhat = (x - mean) invstd.
template <typename T>
__attribute__((always_inline)) inline void GradSumsRowsT(const T* __restrict x, const T* __restrict g,
                                                         int64_t rows, int64_t c, const float* __restrict a,
                                                         const float* __restrict b, const float* __restrict m,
                                                         const float* __restrict is, float lo,
                                                         float* __restrict acc_g, float* __restrict acc_gx) {
  for (int64_t r = 0; r < rows; ++r, x += c, g += c)
    for (int64_t i = 0; i < c; ++i) {
      const float xv = Load(x, i);
      const float gv = Load(g, i);  // unconditional: vectorises for bf16 too
      const float gm = xv * a[i] + b[i] > lo ? gv : 0.f;
      acc_g[i] += gm;
      acc_gx[i] += gm * ((xv - m[i]) * is[i]);
    }
}
template <typename T>
__attribute__((always_inline)) inline void GradSumsRunT(const T* __restrict x, const T* __restrict g, int64_t n,
                                                        float a, float b, float m, float is, float lo,
                                                        float* sg, float* sgx) {
  float s0 = 0, s1 = 0;
  for (int64_t i = 0; i < n; ++i) {
    const float xv = Load(x, i);
    const float gv = Load(g, i);
    const float gm = xv * a + b > lo ? gv : 0.f;
    s0 += gm;
    s1 += gm * ((xv - m) * is);
  }
  *sg += s0;
  *sgx += s1;
}
// dx = gain (gm - k_g - xhat k_gx).
template <typename T>
__attribute__((always_inline)) inline void GradInputRowsT(const T* __restrict x, const T* __restrict g,
                                                          T* __restrict dx, int64_t rows, int64_t c,
                                                          const float* __restrict a, const float* __restrict b,
                                                          const float* __restrict m, const float* __restrict is,
                                                          float lo, const float* __restrict kg,
                                                          const float* __restrict kgx) {
  for (int64_t r = 0; r < rows; ++r, x += c, g += c, dx += c)
    for (int64_t i = 0; i < c; ++i) {
      const float xv = Load(x, i);
      const float gv = Load(g, i);  // unconditional: vectorises for bf16 too
      const float gm = xv * a[i] + b[i] > lo ? gv : 0.f;
      Store(dx, i, a[i] * (gm - kg[i] - (xv - m[i]) * is[i] * kgx[i]));
    }
}
template <typename T>
__attribute__((always_inline)) inline void GradInputRunT(const T* __restrict x, const T* __restrict g,
                                                         T* __restrict dx, int64_t n, float a, float b, float m,
                                                         float is, float lo, float kg, float kgx) {
  for (int64_t i = 0; i < n; ++i) {
    const float xv = Load(x, i);
    const float gv = Load(g, i);
    const float gm = xv * a + b > lo ? gv : 0.f;
    Store(dx, i, a * (gm - kg - (xv - m) * is * kgx));
  }
}

// One dispatched set per element type; overloads, so the callers below pick by pointer type.
#define HDDNET_KERNELS(T)                                                                          \
  HDDNET_ISA_DISPATCH(StatsRows, StatsRowsT,                                                       \
                      (const T* x, int64_t rows, int64_t c, const float* k, float* s, float* q),   \
                      (x, rows, c, k, s, q))                                                       \
  HDDNET_ISA_DISPATCH(StatsRun, StatsRunT, (const T* x, int64_t n, float k, float* s, float* q),   \
                      (x, n, k, s, q))                                                             \
  HDDNET_ISA_DISPATCH(ForwardRows, ForwardRowsT,                                                   \
                      (const T* x, T* y, int64_t rows, int64_t c, const float* a, const float* b,  \
                       float lo),                                                                  \
                      (x, y, rows, c, a, b, lo))                                                   \
  HDDNET_ISA_DISPATCH(ForwardRun, ForwardRunT,                                                     \
                      (const T* x, T* y, int64_t n, float a, float b, float lo),                   \
                      (x, y, n, a, b, lo))                                                         \
  HDDNET_ISA_DISPATCH(GradSumsRows, GradSumsRowsT,                                                 \
                      (const T* x, const T* g, int64_t rows, int64_t c, const float* a,            \
                       const float* b, const float* m, const float* is, float lo, float* sg,       \
                       float* sgx),                                                                \
                      (x, g, rows, c, a, b, m, is, lo, sg, sgx))                                   \
  HDDNET_ISA_DISPATCH(GradSumsRun, GradSumsRunT,                                                   \
                      (const T* x, const T* g, int64_t n, float a, float b, float m, float is,     \
                       float lo, float* sg, float* sgx),                                           \
                      (x, g, n, a, b, m, is, lo, sg, sgx))                                         \
  HDDNET_ISA_DISPATCH(GradInputRows, GradInputRowsT,                                               \
                      (const T* x, const T* g, T* dx, int64_t rows, int64_t c, const float* a,     \
                       const float* b, const float* m, const float* is, float lo, const float* kg, \
                       const float* kgx),                                                          \
                      (x, g, dx, rows, c, a, b, m, is, lo, kg, kgx))                               \
  HDDNET_ISA_DISPATCH(GradInputRun, GradInputRunT,                                                 \
                      (const T* x, const T* g, T* dx, int64_t n, float a, float b, float m,        \
                       float is, float lo, float kg, float kgx),                                   \
                      (x, g, dx, n, a, b, m, is, lo, kg, kgx))
HDDNET_KERNELS(float)
HDDNET_KERNELS(uint16_t)
#undef HDDNET_KERNELS

// Per-channel sums of two terms: rows(x_offset, rows, acc0, acc1) over channels-last
// blocks of rows (threads split the rows), run(offset, n, channel, s0, s1) over NCHW runs
// (threads split the channels). Returns 2C doubles: term 0 for every channel, then term 1.
template <typename Rows, typename Run>
std::vector<double> ChannelSums(const Layout& l, Rows rows, Run run) {
  const int64_t c = l.channels;
  std::vector<double> sums(2 * c, 0.0);
  if (l.channels_last) {
    std::mutex mu;
    at::parallel_for(0, l.rows, kBlock, [&](int64_t begin, int64_t end) {
      std::vector<double> local(2 * c, 0.0);
      std::vector<float> block(2 * c);
      for (int64_t r0 = begin; r0 < end; r0 += kBlock) {
        std::fill(block.begin(), block.end(), 0.f);
        rows(r0 * c, std::min(kBlock, end - r0), block.data(), block.data() + c);
        for (int64_t k = 0; k < 2 * c; ++k) local[k] += block[k];
      }
      std::lock_guard<std::mutex> lock(mu);
      for (int64_t k = 0; k < 2 * c; ++k) sums[k] += local[k];
    });
    return sums;
  }
  constexpr int64_t kRun = 1024;
  at::parallel_for(0, c, 1, [&](int64_t begin, int64_t end) {
    for (int64_t ch = begin; ch < end; ++ch)
      for (int64_t r = 0; r < l.rows; ++r)
        for (int64_t i0 = 0; i0 < l.inner; i0 += kRun) {
          float s0 = 0, s1 = 0;
          run((r * c + ch) * l.inner + i0, std::min(kRun, l.inner - i0), ch, &s0, &s1);
          sums[ch] += s0;
          sums[c + ch] += s1;
        }
  });
  return sums;
}

// Elementwise pass: rows(offset, rows) over channels-last rows, run(offset, channel) over
// NCHW planes.
template <typename Rows, typename Run>
void ForEach(const Layout& l, Rows rows, Run run) {
  if (l.channels_last) {
    at::parallel_for(0, l.rows, kBlock, [&](int64_t begin, int64_t end) {
      for (int64_t r0 = begin; r0 < end; r0 += kBlock) rows(r0 * l.channels, std::min(kBlock, end - r0));
    });
    return;
  }
  at::parallel_for(0, l.rows * l.channels, 1, [&](int64_t begin, int64_t end) {
    for (int64_t rc = begin; rc < end; ++rc) run(rc * l.inner, rc % l.channels);
  });
}

template <typename T>
std::vector<double> Stats(const T* x, const Layout& l, const float* k) {
  return ChannelSums(
      l, [&](int64_t o, int64_t rows, float* s, float* q) { StatsRows(x + o, rows, l.channels, k, s, q); },
      [&](int64_t o, int64_t n, int64_t ch, float* s, float* q) { StatsRun(x + o, n, k[ch], s, q); });
}

template <typename T>
void Forward(const T* x, T* y, const Layout& l, const float* a, const float* b, float lo) {
  ForEach(
      l, [&](int64_t o, int64_t rows) { ForwardRows(x + o, y + o, rows, l.channels, a, b, lo); },
      [&](int64_t o, int64_t ch) { ForwardRun(x + o, y + o, l.inner, a[ch], b[ch], lo); });
}

template <typename T>
std::vector<double> GradSums(const T* x, const T* g, const Layout& l, const float* a, const float* b,
                             const float* m, const float* is, float lo) {
  return ChannelSums(
      l,
      [&](int64_t o, int64_t rows, float* sg, float* sgx) {
        GradSumsRows(x + o, g + o, rows, l.channels, a, b, m, is, lo, sg, sgx);
      },
      [&](int64_t o, int64_t n, int64_t ch, float* sg, float* sgx) {
        GradSumsRun(x + o, g + o, n, a[ch], b[ch], m[ch], is[ch], lo, sg, sgx);
      });
}

template <typename T>
void GradInput(const T* x, const T* g, T* dx, const Layout& l, const float* a, const float* b, const float* m,
               const float* is, float lo, const float* kg, const float* kgx) {
  ForEach(
      l,
      [&](int64_t o, int64_t rows) {
        GradInputRows(x + o, g + o, dx + o, rows, l.channels, a, b, m, is, lo, kg, kgx);
      },
      [&](int64_t o, int64_t ch) {
        GradInputRun(x + o, g + o, dx + o, l.inner, a[ch], b[ch], m[ch], is[ch], lo, kg[ch], kgx[ch]);
      });
}

bool IsBf16(const Tensor& t) { return t.scalar_type() == torch::kBFloat16; }

// The two per-channel terms of ChannelSums as double tensors of C.
std::pair<Tensor, Tensor> SumTensors(const std::vector<double>& sums, int64_t c) {
  auto first = torch::empty({c}, torch::kFloat64), second = torch::empty({c}, torch::kFloat64);
  std::copy(sums.begin(), sums.begin() + c, first.data_ptr<double>());
  std::copy(sums.begin() + c, sums.end(), second.data_ptr<double>());
  return {first, second};
}
template <typename T>
T* Ptr(const Tensor& t) {
  return reinterpret_cast<T*>(t.data_ptr());
}

// A tensor laid out like x (same memory format).
Tensor EmptyLike(const Tensor& x, const Layout& l) {
  return torch::empty_like(x, l.channels_last ? torch::MemoryFormat::ChannelsLast
                                              : torch::MemoryFormat::Contiguous);
}

// Per-channel float vectors of the affine map: y = x scale + shift.
void AffineOf(const Tensor& mean, const Tensor& invstd, const Tensor& weight, const Tensor& bias,
              Tensor* scale, Tensor* shift) {
  *scale = invstd * weight.to(torch::kFloat32);
  *shift = bias.to(torch::kFloat32) - mean * *scale;
  *scale = scale->contiguous();
  *shift = shift->contiguous();
}

class BatchNormReluFunction : public torch::autograd::Function<BatchNormReluFunction> {
 public:
  // mean, invstd: the batch statistics (float, C), computed by the caller.
  static Tensor forward(AutogradContext* ctx, const Tensor& x, const Tensor& weight, const Tensor& bias,
                        const Tensor& mean, const Tensor& invstd, bool relu) {
    const Layout l = LayoutOf(x);
    Tensor scale, shift;
    AffineOf(mean, invstd, weight, bias, &scale, &shift);
    Tensor y = EmptyLike(x, l);
    const float lo = relu ? 0.f : -INFINITY;
    if (IsBf16(x)) {
      Forward(Ptr<uint16_t>(x), Ptr<uint16_t>(y), l, scale.data_ptr<float>(), shift.data_ptr<float>(), lo);
    } else {
      Forward(x.data_ptr<float>(), y.data_ptr<float>(), l, scale.data_ptr<float>(), shift.data_ptr<float>(), lo);
    }
    // scale = gamma invstd and shift are all backward needs of gamma and beta.
    ctx->save_for_backward({x, scale, shift, mean, invstd});
    ctx->saved_data["relu"] = relu;
    return y;
  }

  static tensor_list backward(AutogradContext* ctx, tensor_list grad_outputs) {
    const auto saved = ctx->get_saved_variables();
    const Tensor& x = saved[0];
    const Tensor &scale = saved[1], &shift = saved[2], &mean = saved[3], &invstd = saved[4];
    const bool relu = ctx->saved_data["relu"].toBool();
    const Layout l = LayoutOf(x);
    Tensor g = grad_outputs[0];
    // The gradient must share x's layout and type for the flat indexing.
    g = g.to(x.scalar_type()).contiguous(l.channels_last ? torch::MemoryFormat::ChannelsLast
                                                         : torch::MemoryFormat::Contiguous);
    const float* a = scale.data_ptr<float>();
    const float* b = shift.data_ptr<float>();
    const float* m = mean.data_ptr<float>();
    const float* is = invstd.data_ptr<float>();
    const float lo = relu ? 0.f : -INFINITY;
    const std::vector<double> sums =
        IsBf16(x) ? GradSums(Ptr<uint16_t>(x), Ptr<uint16_t>(g), l, a, b, m, is, lo)
                  : GradSums(x.data_ptr<float>(), g.data_ptr<float>(), l, a, b, m, is, lo);
    const double count = static_cast<double>(x.numel() / l.channels);
    const auto [sum_g, sum_gx] = SumTensors(sums, l.channels);
    Tensor dx;
    if (ctx->needs_input_grad(0)) {
      auto k_g = (sum_g / count).to(torch::kFloat32).contiguous();
      auto k_gx = (sum_gx / count).to(torch::kFloat32).contiguous();
      dx = EmptyLike(x, l);
      if (IsBf16(x)) {
        GradInput(Ptr<uint16_t>(x), Ptr<uint16_t>(g), Ptr<uint16_t>(dx), l, a, b, m, is, lo,
                  k_g.data_ptr<float>(), k_gx.data_ptr<float>());
      } else {
        GradInput(x.data_ptr<float>(), g.data_ptr<float>(), dx.data_ptr<float>(), l, a, b, m, is, lo,
                  k_g.data_ptr<float>(), k_gx.data_ptr<float>());
      }
    }
    Tensor d_weight, d_bias;
    if (ctx->needs_input_grad(1)) d_weight = sum_gx.to(torch::kFloat32);
    if (ctx->needs_input_grad(2)) d_bias = sum_g.to(torch::kFloat32);
    return {dx, d_weight, d_bias, Tensor(), Tensor(), Tensor()};
  }
};

}  // namespace

Tensor BatchNormRelu(const Tensor& x_in, torch::nn::BatchNorm2dImpl& bn, bool relu) {
  const bool fused = bn.is_training() && x_in.device().is_cpu() && x_in.dim() == 4 &&
                     (x_in.scalar_type() == torch::kFloat32 || IsBf16(x_in)) && x_in.numel() > 0 &&
                     bn.options.track_running_stats() && bn.options.momentum().has_value();
  if (!fused) {
    auto y = bn.forward(x_in);
    return relu ? torch::relu(y) : y;
  }
  Tensor x = x_in;
  if (!x.is_contiguous() && !x.is_contiguous(torch::MemoryFormat::ChannelsLast))
    x = x.contiguous(torch::MemoryFormat::ChannelsLast);
  const Layout l = LayoutOf(x);
  const int64_t c = l.channels;
  Tensor mean, invstd;
  {
    torch::NoGradGuard no_grad;
    // Sums of (x - k) and (x - k)^2 with k the first element of each channel: no
    // cancellation when the mean is large against the spread.
    auto first = x.select(0, 0).select(1, 0).select(1, 0).to(torch::kFloat32).contiguous();
    const std::vector<double> sums = IsBf16(x) ? Stats(Ptr<uint16_t>(x), l, first.data_ptr<float>())
                                               : Stats(x.data_ptr<float>(), l, first.data_ptr<float>());
    const double count = static_cast<double>(x.numel() / c);
    const auto [s, q] = SumTensors(sums, c);
    auto shifted_mean = s / count;
    auto var = torch::clamp(q / count - shifted_mean * shifted_mean, 0.0);  // biased
    auto mean64 = shifted_mean + first.to(torch::kFloat64);
    mean = mean64.to(torch::kFloat32);
    invstd = torch::rsqrt(var + bn.options.eps()).to(torch::kFloat32);
    // Running statistics as BatchNorm2d: momentum, unbiased variance.
    const double momentum = bn.options.momentum().value();
    bn.num_batches_tracked += 1;
    auto unbiased = var * (count / std::max(count - 1.0, 1.0));
    bn.running_mean.mul_(1.0 - momentum).add_(mean64.to(bn.running_mean.scalar_type()), momentum);
    bn.running_var.mul_(1.0 - momentum).add_(unbiased.to(bn.running_var.scalar_type()), momentum);
  }
  // Function::apply takes no undefined tensors: identity affine map without gradient.
  Tensor weight = bn.options.affine() ? bn.weight : torch::ones({c});
  Tensor bias = bn.options.affine() ? bn.bias : torch::zeros({c});
  return BatchNormReluFunction::apply(x, weight, bias, mean, invstd, relu);
}

std::pair<Tensor, Tensor> InferenceAffine(const torch::nn::BatchNorm2dImpl& bn) {
  auto scale = torch::rsqrt(bn.running_var + bn.options.eps());
  auto shift = -bn.running_mean * scale;
  if (bn.options.affine()) {
    scale = scale * bn.weight;
    shift = shift * bn.weight + bn.bias;
  }
  return {scale, shift};
}

Tensor BatchNormReluInPlace(Tensor x, torch::nn::BatchNorm2dImpl& bn, bool relu) {
  TORCH_CHECK(!bn.is_training() && !torch::GradMode::is_enabled(),
              "BatchNormReluInPlace is for inference: evaluation mode, no autograd");
  const auto [scale, shift] = InferenceAffine(bn);
  if (x.scalar_type() == torch::kFloat32 && x.is_contiguous() && x.device().is_cpu()) {
    // One pass per channel plane (the detector's and hand-crafted block's NCHW maps).
    const auto a = scale.to(torch::kFloat32).contiguous(), b = shift.to(torch::kFloat32).contiguous();
    const float* pa = a.data_ptr<float>();
    const float* pb = b.data_ptr<float>();
    float* p = x.data_ptr<float>();
    const int64_t c = x.size(1), plane = x.numel() / std::max<int64_t>(1, x.size(0) * c);
    at::parallel_for(0, x.size(0) * c, 1, [&](int64_t begin, int64_t end) {
      for (int64_t i = begin; i < end; ++i) {
        const float m = pa[i % c], o = pb[i % c];
        float* q = p + i * plane;
        if (relu) {
          for (int64_t j = 0; j < plane; ++j) q[j] = std::max(q[j] * m + o, 0.f);
        } else {
          for (int64_t j = 0; j < plane; ++j) q[j] = q[j] * m + o;
        }
      }
    });
    return x;
  }
  const auto shape = std::vector<int64_t>{1, -1, 1, 1};
  x.mul_(scale.view(shape).to(x.scalar_type())).add_(shift.view(shape).to(x.scalar_type()));
  return relu ? x.relu_() : x;
}

Tensor BatchNormReluOwned(Tensor x, torch::nn::BatchNorm2dImpl& bn, bool relu) {
  if (!torch::GradMode::is_enabled() && !bn.is_training()) return BatchNormReluInPlace(x, bn, relu);
  return BatchNormRelu(x, bn, relu);
}

}  // namespace hddnet::nets
