#include "nets/handcrafted_cpu.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <vector>

namespace hddnet::nets {

namespace {

// resp[k][x] = sum_{dy,dx} w[k][dy][dx] * in(y + dy - pad, x + dx - pad), zero outside.
// Compiled for AVX-512, AVX2 and baseline x86-64; the loader picks the best one.
__attribute__((target_clones("avx512f", "avx2", "default")))
void FilterRow(const float* img, int64_t h, int64_t w, int64_t y, const float* filters, int nk,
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

}  // namespace

torch::Tensor HandcraftedFeaturesCpu(const torch::Tensor& x_in, const torch::Tensor& filters_in,
                                     const DescriptorConfig& c) {
  const auto x = x_in.contiguous();
  const auto filters = filters_in.contiguous();
  const int64_t b = x.size(0), h = x.size(2), w = x.size(3);
  const int nk = static_cast<int>(filters.size(0));
  const int ks = static_cast<int>(filters.size(2));
  const int out_c = c.NumHandcraftedChannels();
  auto out = torch::empty({b, out_c, h, w}, x.options());
  const float* xp = x.data_ptr<float>();
  const float* fp = filters.data_ptr<float>();
  float* op = out.data_ptr<float>();
  const bool release = c.variant == DescriptorVariant::kRelease;
  at::parallel_for(0, b * h, 1, [&](int64_t begin, int64_t end) {
    std::vector<float> resp(static_cast<size_t>(nk) * w);
    for (int64_t i = begin; i < end; ++i) {
      const int64_t bi = i / h, y = i % h;
      FilterRow(xp + bi * h * w, h, w, y, fp, nk, ks, resp.data());
      auto out_row = [&](int ch) { return op + ((bi * out_c + ch) * h + y) * w; };
      if (release) {
        const int p = c.pool_size, groups = c.num_orientations / p;
        for (int g = 0; g < groups; ++g) {
          float* o_f = out_row(g * 5 + 0);
          float* o_gf = out_row(g * 5 + 1);
          float* o_f2 = out_row(g * 5 + 2);
          float* o_pos = out_row(g * 5 + 3);
          float* o_neg = out_row(g * 5 + 4);
          for (int64_t xx = 0; xx < w; ++xx) {
            float mf = -INFINITY, mgf = -INFINITY, mf2 = -INFINITY, minf = INFINITY;
            for (int r = 0; r < p; ++r) {
              const float f = resp[(g * 2 * p + r) * w + xx];
              const float o = resp[(g * 2 * p + p + r) * w + xx];
              mf = std::max(mf, f);
              minf = std::min(minf, f);
              mgf = std::max(mgf, o * f);
              mf2 = std::max(mf2, f * f);
            }
            // max relu(f) = relu(max f); max relu(-f) = relu(-min f).
            o_f[xx] = mf;
            o_gf[xx] = mgf;
            o_f2[xx] = mf2;
            o_pos[xx] = std::max(mf, 0.f);
            o_neg[xx] = std::max(-minf, 0.f);
          }
        }
      } else {
        const int half = c.pool_size / 2, pooled = c.num_orientations / c.pool_stride;
        for (int k = 0; k < pooled; ++k) {
          float* o_h = out_row(k * 3 + 0);
          float* o_pos = out_row(k * 3 + 1);
          float* o_neg = out_row(k * 3 + 2);
          for (int64_t xx = 0; xx < w; ++xx) {
            float mx = -INFINITY, mn = INFINITY;
            for (int s = -half; s <= half; ++s) {
              const int r = ((k * c.pool_stride + s) % nk + nk) % nk;  // cyclic
              const float v = resp[r * w + xx];
              mx = std::max(mx, v);
              mn = std::min(mn, v);
            }
            o_h[xx] = mx;
            o_pos[xx] = std::max(mx, 0.f);
            o_neg[xx] = std::max(-mn, 0.f);
          }
        }
      }
    }
  });
  return out;
}

}  // namespace hddnet::nets
