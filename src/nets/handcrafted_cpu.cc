#include "nets/handcrafted_cpu.h"

#include <ATen/Parallel.h>
#include <immintrin.h>

#include <algorithm>
#include <vector>

#include "nets/quantized_conv.h"
#include "util/cpu_isa.h"
#include "util/isa_dispatch.h"
#include "util/error.h"

namespace hddnet::nets {

namespace {

// resp[k][x] = sum_{dy,dx} w[k][dy][dx] * in(y + dy - pad, x + dx - pad), zero outside.
// Compiled for AVX-512, AVX2 and baseline x86-64, picked by HDDNET_MAX_ISA-capped level.
__attribute__((always_inline)) inline void FilterRowImpl(const float* img, int64_t h, int64_t w, int64_t y, const float* filters, int nk,
               int ks, float* resp) {
  const int pad = ks / 2;
  std::fill(resp, resp + nk * w, 0.f);
  for (int dy = 0; dy < ks; ++dy) {
    const int64_t yy = y + dy - pad;
    if (yy < 0 || yy >= h) continue;
    const float* row = img + yy * w;
    for (int dx = 0; dx < ks; ++dx) {
      const int64_t shift = dx - pad;
      const int64_t x0 = std::max<int64_t>(0, -shift), x1 = std::min<int64_t>(w, w - shift);
      const float* src = row + shift;
      for (int k = 0; k < nk; ++k) {
        const float c = filters[(k * ks + dy) * ks + dx];
        if (c == 0.f) continue;  // masked corners
        float* r = resp + k * w;
        for (int64_t x = x0; x < x1; ++x) r[x] += c * src[x];
      }
    }
  }
}
HDDNET_ISA_DISPATCH(FilterRow, FilterRowImpl, (const float* img, int64_t h, int64_t w, int64_t y, const float* filters, int nk, int ks, float* resp), (img, h, w, y, filters, nk, ks, resp))

// The same responses, register-blocked for AVX-512: 8 filters x 32 pixels of
// accumulators stay in registers over all taps, so each tap costs 2 loads and 16 FMAs
// (the loop above streams the 80 x W response rows through the cache for every tap).
// resp has row stride `rs` (W rounded up to 32). `rows` holds the ks input rows around y,
// each zero-padded by `pad` on the left and to rs + ks + 32 floats in all; `live` marks the
// taps that are non-zero in at least one filter (the circular mask's corners are not).
constexpr int kFilterBlock = 8;
constexpr int kPixelBlock = 32;

__attribute__((target("avx512f")))
void FilterRowBlocked(const float* const* rows, const float* filters, int nk, int ks, const uint8_t* live,
                      int64_t rs, float* resp) {
  for (int k0 = 0; k0 < nk; k0 += kFilterBlock) {
    for (int64_t x0 = 0; x0 < rs; x0 += kPixelBlock) {
      __m512 acc[kFilterBlock][2];
      for (int f = 0; f < kFilterBlock; ++f) acc[f][0] = acc[f][1] = _mm512_setzero_ps();
      for (int dy = 0; dy < ks; ++dy) {
        const float* row = rows[dy];
        if (!row) continue;  // outside the image: zero
        for (int dx = 0; dx < ks; ++dx) {
          if (!live[dy * ks + dx]) continue;
          const __m512 v0 = _mm512_loadu_ps(row + x0 + dx);
          const __m512 v1 = _mm512_loadu_ps(row + x0 + dx + 16);
          const float* c = filters + static_cast<int64_t>(k0) * ks * ks + dy * ks + dx;
          for (int f = 0; f < kFilterBlock; ++f) {
            const __m512 cf = _mm512_set1_ps(c[f * ks * ks]);
            acc[f][0] = _mm512_fmadd_ps(cf, v0, acc[f][0]);
            acc[f][1] = _mm512_fmadd_ps(cf, v1, acc[f][1]);
          }
        }
      }
      for (int f = 0; f < kFilterBlock; ++f) {
        float* out = resp + (k0 + f) * rs + x0;
        _mm512_storeu_ps(out, acc[f][0]);
        _mm512_storeu_ps(out + 16, acc[f][1]);
      }
    }
  }
}

// The same for AVX2 + FMA: 8 filters x 8 pixels of accumulators (8 of its 16 registers),
// each tap 1 load and 8 FMAs; the 32-pixel blocks of the layout above run as four.
__attribute__((target("avx2,fma")))
void FilterRowBlockedAvx2(const float* const* rows, const float* filters, int nk, int ks,
                          const uint8_t* live, int64_t rs, float* resp) {
  for (int k0 = 0; k0 < nk; k0 += kFilterBlock) {
    for (int64_t x0 = 0; x0 < rs; x0 += 8) {
      __m256 acc[kFilterBlock];
      for (int f = 0; f < kFilterBlock; ++f) acc[f] = _mm256_setzero_ps();
      for (int dy = 0; dy < ks; ++dy) {
        const float* row = rows[dy];
        if (!row) continue;  // outside the image: zero
        for (int dx = 0; dx < ks; ++dx) {
          if (!live[dy * ks + dx]) continue;
          const __m256 v = _mm256_loadu_ps(row + x0 + dx);
          const float* c = filters + static_cast<int64_t>(k0) * ks * ks + dy * ks + dx;
          for (int f = 0; f < kFilterBlock; ++f)
            acc[f] = _mm256_fmadd_ps(_mm256_set1_ps(c[f * ks * ks]), v, acc[f]);
        }
      }
      for (int f = 0; f < kFilterBlock; ++f) _mm256_storeu_ps(resp + (k0 + f) * rs + x0, acc[f]);
    }
  }
}

// Release pooling of one group (rows f_0..f_p-1, then the orthogonal o_0..o_p-1, stride
// rs): the max over its rotations of f, o f and f^2, relu(max f) and relu(-min f). Loops
// run along the row so that they vectorise; `tmp` holds the running min.
__attribute__((always_inline)) inline void PoolReleaseGroupImpl(const float* resp, int p, int64_t rs, int64_t w, float* __restrict o_f,
                      float* __restrict o_gf, float* __restrict o_f2, float* __restrict o_pos,
                      float* __restrict o_neg, float* __restrict tmp) {
  const float* f0 = resp;
  const float* g0 = resp + p * rs;
  for (int64_t x = 0; x < w; ++x) {
    o_f[x] = tmp[x] = f0[x];
    o_gf[x] = g0[x] * f0[x];
    o_f2[x] = f0[x] * f0[x];
  }
  for (int r = 1; r < p; ++r) {
    const float* fr = resp + r * rs;
    const float* gr = resp + (p + r) * rs;
    for (int64_t x = 0; x < w; ++x) {
      const float f = fr[x];
      o_f[x] = std::max(o_f[x], f);
      tmp[x] = std::min(tmp[x], f);
      o_gf[x] = std::max(o_gf[x], gr[x] * f);
      o_f2[x] = std::max(o_f2[x], f * f);
    }
  }
  // max relu(f) = relu(max f); max relu(-f) = relu(-min f).
  for (int64_t x = 0; x < w; ++x) {
    o_pos[x] = std::max(o_f[x], 0.f);
    o_neg[x] = std::max(-tmp[x], 0.f);
  }
}
HDDNET_ISA_DISPATCH(PoolReleaseGroup, PoolReleaseGroupImpl, (const float* resp, int p, int64_t rs, int64_t w, float* __restrict o_f, float* __restrict o_gf, float* __restrict o_f2, float* __restrict o_pos, float* __restrict o_neg, float* __restrict tmp), (resp, p, rs, w, o_f, o_gf, o_f2, o_pos, o_neg, tmp))

// Paper pooling: max and min over the n (cyclically neighbouring) response rows.
__attribute__((always_inline)) inline void PoolPaperImpl(const float* const* src, int n, int64_t w, float* __restrict o_h, float* __restrict o_pos,
               float* __restrict o_neg, float* __restrict tmp) {
  for (int64_t x = 0; x < w; ++x) o_h[x] = tmp[x] = src[0][x];
  for (int i = 1; i < n; ++i) {
    const float* r = src[i];
    for (int64_t x = 0; x < w; ++x) {
      o_h[x] = std::max(o_h[x], r[x]);
      tmp[x] = std::min(tmp[x], r[x]);
    }
  }
  for (int64_t x = 0; x < w; ++x) {
    o_pos[x] = std::max(o_h[x], 0.f);
    o_neg[x] = std::max(-tmp[x], 0.f);
  }
}
HDDNET_ISA_DISPATCH(PoolPaper, PoolPaperImpl, (const float* const* src, int n, int64_t w, float* __restrict o_h, float* __restrict o_pos, float* __restrict o_neg, float* __restrict tmp), (src, n, w, o_h, o_pos, o_neg, tmp))

bool UseBlockedKernel(int nk, CpuIsa isa) {
  return (isa == CpuIsa::kAvx2 || isa == CpuIsa::kAvx512) && nk % kFilterBlock == 0;
}

}  // namespace

namespace {

// The block's features of x: NCHW (affine null), or, with the affine (per-channel scale
// and shift, then ReLU: an inference batch-norm), the trunk's input: channels-last
// [x, relu(features * scale + shift)], written per row from a row buffer, without the
// full-size NCHW features, their batch-norm pass and the transposing concatenation.
// With qscale > 0 as well, that input quantized for the int8 trunk: quint8
// [relu(x), relu(-x), relu(features * scale + shift)] / qscale, rounded and saturated.
torch::Tensor Handcrafted(const torch::Tensor& x_in, const torch::Tensor& filters_in,
                          const DescriptorConfig& c, CpuIsa isa, const float* scale,
                          const float* shift, double qscale = 0) {
  const auto x = x_in.contiguous();
  const auto filters = filters_in.contiguous();
  const int64_t b = x.size(0), h = x.size(2), w = x.size(3);
  const int nk = static_cast<int>(filters.size(0));
  const int ks = static_cast<int>(filters.size(2));
  const int out_c = c.NumHandcraftedChannels();
  const bool fused = scale != nullptr;
  const bool quantized = fused && qscale > 0;
  torch::Tensor out;
  if (quantized) {
    out = at::_empty_affine_quantized({b, out_c + 2, h, w}, x.options().dtype(torch::kQUInt8),
                                      qscale, 0, torch::MemoryFormat::ChannelsLast);
  } else if (fused) {
    out = torch::empty({b, out_c + 1, h, w},
                       x.options().memory_format(torch::MemoryFormat::ChannelsLast));
  } else {
    out = torch::empty({b, out_c, h, w}, x.options());
  }
  const float* xp = x.data_ptr<float>();
  const float* fp = filters.data_ptr<float>();
  float* op = quantized ? nullptr : out.data_ptr<float>();
  auto* qp = quantized ? reinterpret_cast<uint8_t*>(out.data_ptr()) : nullptr;
  const float qinv = quantized ? static_cast<float>(1.0 / qscale) : 0.f;
  const bool release = c.variant == DescriptorVariant::kRelease;
  HDDNET_CHECK(CpuIsaAllowed(isa), "HandcraftedFeaturesCpu: instruction set '", CpuIsaName(isa),
               "' is not available here");
  const bool blocked = UseBlockedKernel(nk, isa);
  const bool avx512 = isa == CpuIsa::kAvx512;
  // Taps that are non-zero in some filter (the circular mask zeroes the corners).
  std::vector<uint8_t> live(ks * ks, 0);
  for (int k = 0; k < nk; ++k)
    for (int t = 0; t < ks * ks; ++t) live[t] |= fp[k * ks * ks + t] != 0.f;
  const int pad = ks / 2;
  // Response row stride: W, or W rounded up to the blocked kernel's pixel block.
  const int64_t rs = blocked ? (w + kPixelBlock - 1) / kPixelBlock * kPixelBlock : w;
  at::parallel_for(0, b * h, 1, [&](int64_t begin, int64_t end) {
    std::vector<float> resp(static_cast<size_t>(nk) * rs);
    // Blocked kernel: the ks input rows of the current output row, zero-padded.
    const int64_t padded = rs + ks + kPixelBlock;
    std::vector<float> row_buf(blocked ? ks * padded : 0, 0.f);
    std::vector<const float*> rows(ks);
    std::vector<float> scratch(w);
    std::vector<const float*> sources(c.pool_size);
    std::vector<float> features(fused ? static_cast<size_t>(out_c) * w : 0);
    std::vector<float> qrow(quantized ? static_cast<size_t>(out_c + 2) * w : 0);
    for (int64_t i = begin; i < end; ++i) {
      const int64_t bi = i / h, y = i % h;
      const float* img = xp + bi * h * w;
      if (blocked) {
        for (int dy = 0; dy < ks; ++dy) {
          const int64_t yy = y + dy - pad;
          if (yy < 0 || yy >= h) {
            rows[dy] = nullptr;
            continue;
          }
          float* dst = row_buf.data() + dy * padded;
          std::copy(img + yy * w, img + (yy + 1) * w, dst + pad);  // the zeros around stay
          rows[dy] = dst;
        }
        if (avx512) {
          FilterRowBlocked(rows.data(), fp, nk, ks, live.data(), rs, resp.data());
        } else {
          FilterRowBlockedAvx2(rows.data(), fp, nk, ks, live.data(), rs, resp.data());
        }
      } else {
        FilterRow(img, h, w, y, fp, nk, ks, resp.data());
      }
      auto out_row = [&](int ch) {
        return fused ? features.data() + ch * w : op + ((bi * out_c + ch) * h + y) * w;
      };
      if (release) {
        const int p = c.pool_size, groups = c.num_orientations / p;
        for (int g = 0; g < groups; ++g) {
          PoolReleaseGroup(resp.data() + g * 2 * p * rs, p, rs, w, out_row(g * 5 + 0), out_row(g * 5 + 1),
                           out_row(g * 5 + 2), out_row(g * 5 + 3), out_row(g * 5 + 4), scratch.data());
        }
      } else {
        const int half = c.pool_size / 2, pooled = c.num_orientations / c.pool_stride;
        for (int k = 0; k < pooled; ++k) {
          for (int s = -half; s <= half; ++s) {
            const int r = ((k * c.pool_stride + s) % nk + nk) % nk;  // cyclic
            sources[s + half] = resp.data() + r * rs;
          }
          PoolPaper(sources.data(), 2 * half + 1, w, out_row(k * 3 + 0), out_row(k * 3 + 1),
                    out_row(k * 3 + 2), scratch.data());
        }
      }
      if (quantized) {
        // The row in float first, then quantized in one linear pass that vectorises
        // (quantizing while transposing did not: 2.6x the block's time). The ReLUs are
        // the quantization's saturation at 0.
        const int64_t pc = out_c + 2;
        float* row = qrow.data();
        for (int64_t xx = 0; xx < w; ++xx, row += pc) {
          const float v = img[y * w + xx];
          row[0] = v;
          row[1] = -v;
          for (int ch = 0; ch < out_c; ++ch) row[2 + ch] = features[ch * w + xx] * scale[ch] + shift[ch];
        }
        QuantizeRowNonNegative(qrow.data(), w * pc, qinv, qp + (bi * h + y) * w * pc);
      } else if (fused) {
        const int64_t pc = out_c + 1;
        float* dst = op + (bi * h + y) * w * pc;
        for (int64_t xx = 0; xx < w; ++xx, dst += pc) {
          dst[0] = img[y * w + xx];
          for (int ch = 0; ch < out_c; ++ch)
            dst[1 + ch] = std::max(features[ch * w + xx] * scale[ch] + shift[ch], 0.f);
        }
      }
    }
  });
  return out;
}

}  // namespace

torch::Tensor HandcraftedFeaturesCpu(const torch::Tensor& x, const torch::Tensor& filters,
                                     const DescriptorConfig& config, CpuIsa isa) {
  return Handcrafted(x, filters, config, isa, nullptr, nullptr);
}

namespace {

// The trunk's input, float (qscale 0) or quantized.
torch::Tensor TrunkInput(const torch::Tensor& x, const torch::Tensor& filters,
                         const DescriptorConfig& config, const torch::Tensor& scale,
                         const torch::Tensor& shift, double qscale, CpuIsa isa) {
  const auto s = scale.to(torch::kFloat32).contiguous(), t = shift.to(torch::kFloat32).contiguous();
  HDDNET_CHECK(s.numel() == config.NumHandcraftedChannels() && t.numel() == s.numel(),
               "the descriptor trunk's input: ", s.numel(), " batch-norm scales for ",
               config.NumHandcraftedChannels(), " channels");
  return Handcrafted(x, filters, config, isa, s.data_ptr<float>(), t.data_ptr<float>(), qscale);
}

}  // namespace

torch::Tensor HandcraftedTrunkInputCpu(const torch::Tensor& x, const torch::Tensor& filters,
                                       const DescriptorConfig& config, const torch::Tensor& scale,
                                       const torch::Tensor& shift, CpuIsa isa) {
  return TrunkInput(x, filters, config, scale, shift, 0.0, isa);
}

torch::Tensor HandcraftedTrunkInputQuantizedCpu(const torch::Tensor& x,
                                                const torch::Tensor& filters,
                                                const DescriptorConfig& config,
                                                const torch::Tensor& scale,
                                                const torch::Tensor& shift, double qscale,
                                                CpuIsa isa) {
  HDDNET_CHECK(qscale > 0, "HandcraftedTrunkInputQuantizedCpu: the scale must be positive");
  return TrunkInput(x, filters, config, scale, shift, qscale, isa);
}

}  // namespace hddnet::nets
