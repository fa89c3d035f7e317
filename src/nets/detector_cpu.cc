#include "nets/detector_cpu.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "util/isa_dispatch.h"

// The element-wise loops below are compiled per instruction set (HDDNET_ISA_DISPATCH).
namespace hddnet::nets {

namespace {

int64_t Reflect(int64_t i, int64_t n) {
  // Reflect without repeating the edge (PyTorch's "reflect"), n >= 2.
  while (i < 0 || i >= n) i = i < 0 ? -i : 2 * (n - 1) - i;
  return i;
}

// Adds row y's integral values to row y + 1's (rows `stride` apart) over [x0, x1), for
// both integral images.
__attribute__((always_inline)) inline void AddRowImpl(double* s, double* s2, int64_t x0, int64_t x1, int64_t stride) {
  for (int64_t x = x0; x < x1; ++x) {
    s[stride + x] += s[x];
    s2[stride + x] += s2[x];
  }
}
HDDNET_ISA_DISPATCH(AddRow, AddRowImpl, (double* s, double* s2, int64_t x0, int64_t x1, int64_t stride), (s, s2, x0, x1, stride))

// One row of LocalNorm from the integral images' rows a, c (and a2, c2 of the squares)
// above and below its windows.
__attribute__((always_inline)) inline void NormaliseRowImpl(const double* a, const double* c, const double* a2, const double* c2,
                  const float* src, int64_t w, int k, double inv, double clip, float* dst) {
  for (int64_t xx = 0; xx < w; ++xx) {
    const double mean = (c[xx + k] - c[xx] - a[xx + k] + a[xx]) * inv;
    const double mean2 = (c2[xx + k] - c2[xx] - a2[xx + k] + a2[xx]) * inv;
    const double sd = std::sqrt(std::abs(mean2 - mean * mean)) + 1e-10;
    double v = (src[xx] - mean) / (1.0 + sd);
    if (clip > 0) v = std::clamp(v, -clip, clip);
    dst[xx] = static_cast<float>(v);
  }
}
HDDNET_ISA_DISPATCH(NormaliseRow, NormaliseRowImpl, (const double* a, const double* c, const double* a2, const double* c2, const float* src, int64_t w, int k, double inv, double clip, float* dst), (a, c, a2, c2, src, w, k, inv, clip, dst))

}  // namespace

torch::Tensor LocalNormCpu(const torch::Tensor& x_in, int k, double clip) {
  const auto x = x_in.contiguous();
  const int64_t b = x.size(0), h = x.size(2), w = x.size(3);
  const int pad = k / 2;
  const bool reflect = h > pad && w > pad;
  auto idx = [&](int64_t i, int64_t n) {
    return reflect ? Reflect(i, n) : std::clamp<int64_t>(i, 0, n - 1);
  };
  auto out = torch::empty_like(x);
  const int64_t ph = h + 2 * pad, pw = w + 2 * pad;
  for (int64_t bi = 0; bi < b; ++bi) {
    const float* src = x.data_ptr<float>() + bi * h * w;
    float* dst = out.data_ptr<float>() + bi * h * w;
    // Integral images (double) of the padded image and its square: prefix sums along
    // each row (rows in parallel), then down the columns (columns in parallel).
    std::vector<double> s((ph + 1) * (pw + 1), 0.0), s2((ph + 1) * (pw + 1), 0.0);
    at::parallel_for(0, ph, 16, [&](int64_t y0, int64_t y1) {
      for (int64_t y = y0; y < y1; ++y) {
        const float* row = src + idx(y - pad, h) * w;
        double acc = 0, acc2 = 0;
        for (int64_t xx = 0; xx < pw; ++xx) {
          const double v = row[idx(xx - pad, w)];
          acc += v;
          acc2 += v * v;
          s[(y + 1) * (pw + 1) + xx + 1] = acc;
          s2[(y + 1) * (pw + 1) + xx + 1] = acc2;
        }
      }
    });
    at::parallel_for(1, pw + 1, 64, [&](int64_t x0, int64_t x1) {
      for (int64_t y = 1; y < ph; ++y)
        AddRow(&s[y * (pw + 1)], &s2[y * (pw + 1)], x0, x1, pw + 1);
    });
    const double inv = 1.0 / (static_cast<double>(k) * k);
    at::parallel_for(0, h, 16, [&](int64_t y0, int64_t y1) {
      for (int64_t y = y0; y < y1; ++y) {
        NormaliseRow(&s[y * (pw + 1)], &s[(y + k) * (pw + 1)], &s2[y * (pw + 1)],
                     &s2[(y + k) * (pw + 1)], src + y * w, w, k, inv, clip, dst + y * w);
      }
    });
  }
  return out;
}

namespace {

// Unnormalised 3x3 Sobel, zero padding: gx = [-1 0 1; -2 0 2; -1 0 1], gy = gx^T.
inline float At(const float* m, int64_t h, int64_t w, int64_t y, int64_t x) {
  return (y < 0 || y >= h || x < 0 || x >= w) ? 0.f : m[y * w + x];
}
inline float SobelX(const float* m, int64_t h, int64_t w, int64_t y, int64_t x) {
  return -At(m, h, w, y - 1, x - 1) + At(m, h, w, y - 1, x + 1) - 2 * At(m, h, w, y, x - 1) +
         2 * At(m, h, w, y, x + 1) - At(m, h, w, y + 1, x - 1) + At(m, h, w, y + 1, x + 1);
}
inline float SobelY(const float* m, int64_t h, int64_t w, int64_t y, int64_t x) {
  return -At(m, h, w, y - 1, x - 1) - 2 * At(m, h, w, y - 1, x) - At(m, h, w, y - 1, x + 1) +
         At(m, h, w, y + 1, x - 1) + 2 * At(m, h, w, y + 1, x) + At(m, h, w, y + 1, x + 1);
}

}  // namespace

namespace {

// Sobel x and y of the rows up, mid, down at columns [1, w - 1), which have both
// neighbours: no bounds checks, so the loop vectorises (the border uses SobelX / SobelY).
__attribute__((always_inline)) inline void SobelInteriorImpl(const float* up, const float* mid, const float* down, int64_t w, float* sx,
                   float* sy) {
  for (int64_t x = 1; x + 1 < w; ++x) {
    sx[x] = (up[x + 1] - up[x - 1]) + 2 * (mid[x + 1] - mid[x - 1]) + (down[x + 1] - down[x - 1]);
    sy[x] = (down[x - 1] + 2 * down[x] + down[x + 1]) - (up[x - 1] + 2 * up[x] + up[x + 1]);
  }
}
HDDNET_ISA_DISPATCH(SobelInterior, SobelInteriorImpl, (const float* up, const float* mid, const float* down, int64_t w, float* sx, float* sy), (up, mid, down, w, sx, sy))

// Row y of SobelX and SobelY of m into sx, sy.
void SobelRow(const float* m, int64_t h, int64_t w, int64_t y, float* sx, float* sy) {
  const bool inside = y >= 1 && y + 1 < h && w >= 3;
  if (inside) SobelInterior(m + (y - 1) * w, m + y * w, m + (y + 1) * w, w, sx, sy);
  for (int64_t x = 0; x < w; ++x) {
    if (inside && x >= 1 && x + 1 < w) continue;
    sx[x] = SobelX(m, h, w, y, x);
    sy[x] = SobelY(m, h, w, y, x);
  }
}

// [dx, dx^2, dxx, dy, dy^2, dyy, dx*dy, dxx*dyy, dxy, dxy^2] at one row's n pixels; o: the
// row in channel 0, channels n_plane apart.
__attribute__((always_inline)) inline void SobelProductsImpl(const float* gx, const float* gy, const float* gxx, const float* gyy,
                   const float* gxy, int64_t n, int64_t plane, float* o) {
  for (int64_t x = 0; x < n; ++x) {
    o[1 * plane + x] = gx[x] * gx[x];
    o[2 * plane + x] = gxx[x];
    o[4 * plane + x] = gy[x] * gy[x];
    o[5 * plane + x] = gyy[x];
    o[6 * plane + x] = gx[x] * gy[x];
    o[7 * plane + x] = gxx[x] * gyy[x];
    o[8 * plane + x] = gxy[x];
    o[9 * plane + x] = gxy[x] * gxy[x];
  }
}
HDDNET_ISA_DISPATCH(SobelProducts, SobelProductsImpl, (const float* gx, const float* gy, const float* gxx, const float* gyy, const float* gxy, int64_t n, int64_t plane, float* o), (gx, gy, gxx, gyy, gxy, n, plane, o))

}  // namespace

namespace {

// dst[x] += c * src[x] over [x0, x1) (the blur's taps, vectorised).
__attribute__((always_inline)) inline void AddScaledImpl(float* dst, const float* src, float c, int64_t x0, int64_t x1) {
  for (int64_t x = x0; x < x1; ++x) dst[x] += c * src[x];
}
HDDNET_ISA_DISPATCH(AddScaled, AddScaledImpl, (float* dst, const float* src, float c, int64_t x0, int64_t x1), (dst, src, c, x0, x1))

}  // namespace

torch::Tensor SeparableBlurCpu(const torch::Tensor& x_in, const std::vector<float>& taps) {
  const auto x = x_in.contiguous();
  const int64_t planes = x.size(0) * x.size(1), h = x.size(2), w = x.size(3);
  const int64_t r = static_cast<int64_t>(taps.size()) / 2;
  auto out = torch::empty_like(x);
  at::parallel_for(0, planes * h, 16, [&](int64_t begin, int64_t end) {
    std::vector<float> column(w);
    for (int64_t i = begin; i < end; ++i) {
      const int64_t p = i / h, y = i % h;
      const float* src = x.data_ptr<float>() + p * h * w;
      // Down the columns into one row, then along it; zero outside (conv2d's padding).
      std::fill(column.begin(), column.end(), 0.f);
      for (int64_t t = -r; t <= r; ++t) {
        if (y + t < 0 || y + t >= h) continue;
        AddScaled(column.data(), src + (y + t) * w, taps[t + r], 0, w);
      }
      float* dst = out.data_ptr<float>() + p * h * w + y * w;
      std::fill(dst, dst + w, 0.f);
      for (int64_t t = -r; t <= r; ++t)
        AddScaled(dst, column.data() + t, taps[t + r], std::max<int64_t>(0, -t),
                  std::min<int64_t>(w, w - t));
    }
  });
  return out;
}

torch::Tensor SobelFeaturesCpu(const torch::Tensor& x_in) {
  const auto x = x_in.contiguous();
  const int64_t b = x.size(0), h = x.size(2), w = x.size(3), n = h * w;
  auto out = torch::empty({b, 10, h, w}, x.options());
  for (int64_t bi = 0; bi < b; ++bi) {
    const float* src = x.data_ptr<float>() + bi * n;
    float* o = out.data_ptr<float>() + bi * 10 * n;
    float* dx = o;           // channel 0
    float* dy = o + 3 * n;   // channel 3
    at::parallel_for(0, h, 16, [&](int64_t y0, int64_t y1) {
      for (int64_t y = y0; y < y1; ++y) SobelRow(src, h, w, y, dx + y * w, dy + y * w);
    });
    at::parallel_for(0, h, 16, [&](int64_t y0, int64_t y1) {
      std::vector<float> gxx(w), gxy(w), gyx(w), gyy(w);  // gyx: SobelX of dy, unused
      for (int64_t y = y0; y < y1; ++y) {
        SobelRow(dx, h, w, y, gxx.data(), gxy.data());
        SobelRow(dy, h, w, y, gyx.data(), gyy.data());
        SobelProducts(dx + y * w, dy + y * w, gxx.data(), gyy.data(), gxy.data(), w, n, o + y * w);
      }
    });
  }
  return out;
}

namespace {

// o[x] += c * s[x] for x in [x0, x1), compiled per instruction set (the project builds
// for generic x86-64).
__attribute__((always_inline)) inline void AxpyImpl(float* o, const float* s, float c, int64_t x0, int64_t x1) {
  for (int64_t x = x0; x < x1; ++x) o[x] += c * s[x];
}
HDDNET_ISA_DISPATCH(Axpy, AxpyImpl, (float* o, const float* s, float c, int64_t x0, int64_t x1), (o, s, c, x0, x1))

}  // namespace

torch::Tensor Conv2dSingleOutputCpu(const torch::Tensor& x_in, const torch::Tensor& weight_in,
                                    const torch::Tensor& bias) {
  const auto x = x_in.contiguous();
  const auto wt = weight_in.contiguous();
  const int64_t b = x.size(0), c = x.size(1), h = x.size(2), w = x.size(3);
  const int ks = static_cast<int>(wt.size(2)), pad = ks / 2;
  const float b0 = bias.defined() ? bias.item<float>() : 0.f;
  auto out = torch::empty({b, 1, h, w}, x.options());
  const float* wp = wt.data_ptr<float>();
  at::parallel_for(0, b * h, 8, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      const int64_t bi = i / h, y = i % h;
      float* o = out.data_ptr<float>() + (bi * h + y) * w;
      std::fill(o, o + w, b0);
      for (int64_t ci = 0; ci < c; ++ci) {
        const float* img = x.data_ptr<float>() + (bi * c + ci) * h * w;
        for (int dy = 0; dy < ks; ++dy) {
          const int64_t yy = y + dy - pad;
          if (yy < 0 || yy >= h) continue;
          const float* row = img + yy * w;
          for (int dx = 0; dx < ks; ++dx) {
            const float cw = wp[(ci * ks + dy) * ks + dx];
            const int64_t shift = dx - pad;
            const int64_t x0 = std::max<int64_t>(0, -shift), x1 = std::min<int64_t>(w, w - shift);
            Axpy(o, row + shift, cw, x0, x1);
          }
        }
      }
    }
  });
  return out;
}

}  // namespace hddnet::nets
