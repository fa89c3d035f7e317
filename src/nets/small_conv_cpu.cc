#include "nets/small_conv_cpu.h"

#include <ATen/Parallel.h>
#include <immintrin.h>

#include <algorithm>
#include <functional>
#include <memory>
#include <vector>

#include "util/error.h"
#include "util/isa_dispatch.h"

namespace hddnet::nets {

namespace {

// Rows of a few planes of width w: row y of plane ci starts at data + ci * plane +
// slot * w, where slot is y for whole planes (ring 0) or y % ring when the rows live in a
// ring of `ring` rows (a chain's line buffer).
struct Planes {
  float* data;
  int64_t plane, ring;
  float* Row(int64_t ci, int64_t y, int64_t w) const {
    return data + ci * plane + (ring ? y % ring : y) * w;
  }
};

// One image's layer, for one pass's kO output channels. h is the image's height (rows
// outside [0, h) are the zero padding), whatever rows the planes hold.
struct Layer {
  Planes x;             // c input planes
  int64_t c, h, w;
  const float* packed;  // this pass's weights, [c][ky][kx][kO]
  const float* bias;    // kO
  Planes out;           // kO output planes
  bool relu;
};

// The kernel (small_conv_kernel.inc) for AVX-512: 32 registers of 16 floats. Eight output
// channels x 48 pixels of one row a pass; a single output channel, 6 rows x 48 pixels
// (18 independent accumulators hide the FMA latency that three alone could not).
namespace avx512_kernel {
#pragma GCC push_options
#pragma GCC target("avx512f,fma")
struct Isa {
  using V = __m512;
  using M = __mmask16;
  static constexpr int kLanes = 16;
  static constexpr int kMaxAccumulators = 24;
  template <int kO>
  static constexpr int kVecs = 3;
  template <int kO>
  static constexpr int kRows = kO == 1 ? 6 : 1;
  static V Set1(float f) { return _mm512_set1_ps(f); }
  static V Load(const float* p) { return _mm512_loadu_ps(p); }
  static V MaskLoad(M m, const float* p) { return _mm512_maskz_loadu_ps(m, p); }
  static void Store(float* p, V v) { _mm512_storeu_ps(p, v); }
  static void MaskStore(float* p, M m, V v) { _mm512_mask_storeu_ps(p, m, v); }
  static V Fma(V a, V b, V c) { return _mm512_fmadd_ps(a, b, c); }
  // A zero-masked move (GCC 12 warns about _mm512_max_ps's undefined operand).
  static V Relu(V a) {
    return _mm512_maskz_mov_ps(_mm512_cmp_ps_mask(a, _mm512_setzero_ps(), _CMP_GT_OQ), a);
  }
  // Valid lanes of a load that starts at column p of a row of width w.
  static M Mask(int64_t p, int64_t w) {
    const int64_t lo = std::clamp<int64_t>(-p, 0, 16), hi = std::clamp<int64_t>(w - p, 0, 16);
    if (hi <= lo) return 0;
    return static_cast<M>(((1u << hi) - 1u) & ~((1u << lo) - 1u));
  }
};
#include "nets/small_conv_kernel.inc"
#pragma GCC pop_options
}  // namespace avx512_kernel

// The same kernel for AVX2 + FMA: 16 registers of 8 floats. Eight output channels x 8
// pixels a pass (each input vector still feeds 8 FMAs); a single output channel, 4 rows x
// 16 pixels, which leaves registers for a 7-tap kernel row's weights.
namespace avx2_kernel {
#pragma GCC push_options
#pragma GCC target("avx2,fma")
struct Isa {
  using V = __m256;
  using M = __m256i;
  static constexpr int kLanes = 8;
  static constexpr int kMaxAccumulators = 8;
  template <int kO>
  static constexpr int kVecs = kO == 1 ? 2 : 1;
  template <int kO>
  static constexpr int kRows = kO == 1 ? 4 : 1;
  static V Set1(float f) { return _mm256_set1_ps(f); }
  static V Load(const float* p) { return _mm256_loadu_ps(p); }
  // Masked lanes are not read (and do not fault), as with AVX-512's masked loads.
  static V MaskLoad(M m, const float* p) { return _mm256_maskload_ps(p, m); }
  static void Store(float* p, V v) { _mm256_storeu_ps(p, v); }
  static void MaskStore(float* p, M m, V v) { _mm256_maskstore_ps(p, m, v); }
  static V Fma(V a, V b, V c) { return _mm256_fmadd_ps(a, b, c); }
  static V Relu(V a) { return _mm256_max_ps(a, _mm256_setzero_ps()); }
  static M Mask(int64_t p, int64_t w) {
    const int lo = static_cast<int>(std::clamp<int64_t>(-p, 0, 8));
    const int hi = static_cast<int>(std::clamp<int64_t>(w - p, 0, 8));
    const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    return _mm256_and_si256(_mm256_cmpgt_epi32(_mm256_set1_epi32(hi), lane),
                            _mm256_cmpgt_epi32(lane, _mm256_set1_epi32(lo - 1)));
  }
};
#include "nets/small_conv_kernel.inc"
#pragma GCC pop_options
}  // namespace avx2_kernel

// One instruction set's entry points.
struct Kernels {
  void (*chain_pass)(const Layer&, int, int64_t);  // kSmallConvOutBlock channels, one row
  void (*head_pass)(const Layer&, int, int64_t);   // one channel, head_rows rows
  int head_rows;
};

const Kernels& KernelsFor(CpuIsa isa) {
  HDDNET_CHECK((isa == CpuIsa::kAvx2 || isa == CpuIsa::kAvx512) && CpuIsaAllowed(isa),
               "small convolution kernels: instruction set '", CpuIsaName(isa),
               "' is not available here (", CpuIsaName(MaxCpuIsa()), ")");
  static const Kernels avx512{avx512_kernel::ChainRows, avx512_kernel::HeadRows,
                              avx512_kernel::kHeadRows};
  static const Kernels avx2{avx2_kernel::ChainRows, avx2_kernel::HeadRows,
                            avx2_kernel::kHeadRows};
  return isa == CpuIsa::kAvx512 ? avx512 : avx2;
}


SmallConvPacked Pack(const torch::Tensor& weight, const torch::Tensor& bias, bool relu, int ko) {
  SmallConvPacked p;
  p.relu = relu;
  p.outs = weight.size(0);
  p.c = weight.size(1);
  p.k = weight.size(2);
  p.taps = p.c * p.k * p.k;
  const auto wt = weight.contiguous();
  const float* wp = wt.data_ptr<float>();
  p.weights.resize(static_cast<size_t>(p.outs * p.taps));
  for (int64_t o = 0; o < p.outs; ++o)
    for (int64_t i = 0; i < p.taps; ++i)
      p.weights[((o / ko) * p.taps + i) * ko + o % ko] = wp[o * p.taps + i];
  p.biases.assign(static_cast<size_t>(p.outs), 0.f);
  if (bias.defined()) {
    const auto bc = bias.to(torch::kFloat32).contiguous();
    std::copy(bc.data_ptr<float>(), bc.data_ptr<float>() + p.outs, p.biases.begin());
  }
  return p;
}

// The input side of SmallConvSupported: kernels for this CPU, a float CPU B x C x H x W
// tensor that needs no gradient.
bool InputSupported(const torch::Tensor& x) {
  static const bool kernels = KernelIsa() != CpuIsa::kGeneric;
  return kernels && x.device().is_cpu() && x.scalar_type() == torch::kFloat32 && x.dim() == 4 &&
         !(torch::GradMode::is_enabled() && x.requires_grad());
}

// The weight side: float O x in_channels x k x k, O 1 or a multiple of kSmallConvOutBlock,
// k odd and at most kSmallConvMaxKernel.
bool WeightSupported(const torch::Tensor& weight, int64_t in_channels) {
  return weight.scalar_type() == torch::kFloat32 && weight.dim() == 4 &&
         weight.size(1) == in_channels &&
         (weight.size(0) == 1 || weight.size(0) % kSmallConvOutBlock == 0) &&
         weight.size(2) == weight.size(3) && weight.size(2) % 2 == 1 &&
         weight.size(2) <= kSmallConvMaxKernel;
}

// The layers' weights chain from in_channels, each a multiple of kSmallConvOutBlock outputs.
bool ChainWeightsSupported(const std::vector<SmallConvLayer>& layers, int64_t in_channels) {
  if (layers.empty()) return false;
  for (const auto& l : layers) {
    if (!WeightSupported(l.weight, in_channels) || l.weight.size(0) % kSmallConvOutBlock != 0)
      return false;
    in_channels = l.weight.size(0);
  }
  return true;
}

}  // namespace

bool SmallConvSupported(const torch::Tensor& x, const torch::Tensor& weight) {
  return InputSupported(x) && !(torch::GradMode::is_enabled() && weight.requires_grad()) &&
         WeightSupported(weight, x.size(1));
}

torch::Tensor SmallConvCpu(const torch::Tensor& x, const torch::Tensor& weight,
                           const torch::Tensor& bias, bool relu, CpuIsa isa) {
  HDDNET_CHECK(SmallConvSupported(x, weight), "SmallConvCpu: unsupported layer");
  if (weight.size(0) == 1) {
    const auto ones = torch::ones({x.size(1)}), zeros = torch::zeros({x.size(1)});
    return SmallConvHeadCpu({x}, x.size(2), x.size(3), ones, zeros, weight, bias, relu, isa);
  }
  return SmallConvChain({{weight, bias, relu}}).Run(x, isa);
}

bool SmallConvChainSupported(const torch::Tensor& x, const std::vector<SmallConvLayer>& layers) {
  return InputSupported(x) && ChainWeightsSupported(layers, x.size(1)) &&
         std::none_of(layers.begin(), layers.end(), [](const SmallConvLayer& l) {
           return torch::GradMode::is_enabled() && l.weight.requires_grad();
         });
}

SmallConvChain::SmallConvChain(const std::vector<SmallConvLayer>& layers) {
  HDDNET_CHECK(!layers.empty() && ChainWeightsSupported(layers, layers[0].weight.size(1)),
               "SmallConvChain: the layers are not a chain the kernel runs (O a multiple of ",
               kSmallConvOutBlock, ", each taking the previous one's outputs, odd k <= ",
               kSmallConvMaxKernel, ")");
  for (const auto& l : layers)
    packed_.push_back(Pack(l.weight.detach(), l.bias, l.relu, kSmallConvOutBlock));
}

bool SmallConvChain::Supports(const torch::Tensor& x) const {
  return InputSupported(x) && x.size(1) == packed_[0].c;  // the packed weights were checked
}

int64_t SmallConvChain::MacsPerPixel() const {
  int64_t macs = 0;
  for (const auto& p : packed_) macs += p.outs * p.taps;
  return macs;
}

torch::Tensor SmallConvChainCpu(const torch::Tensor& x, const std::vector<SmallConvLayer>& layers,
                                CpuIsa isa) {
  HDDNET_CHECK(SmallConvChainSupported(x, layers), "SmallConvChainCpu: unsupported layers");
  return SmallConvChain(layers).Run(x, isa);
}

torch::Tensor SmallConvChain::Run(const torch::Tensor& x_in, CpuIsa isa) const {
  HDDNET_CHECK(Supports(x_in), "SmallConvChain: unsupported input");
  const auto rows = KernelsFor(isa).chain_pass;
  constexpr int kO = kSmallConvOutBlock;
  const auto x = x_in.contiguous();
  const int64_t b = x.size(0), h = x.size(2), w = x.size(3);
  const size_t n = packed_.size();
  const std::vector<SmallConvPacked>& packed = packed_;
  // Layer i's output feeds layer i + 1 through a ring of k(i + 1) rows; halo[i]: the rows
  // above and below a band that layer i must also compute for the layers after it.
  std::vector<int64_t> ring(n, 0), halo(n, 0);
  for (size_t i = 0; i + 1 < n; ++i) ring[i] = packed[i + 1].k;
  for (size_t i = n - 1; i-- > 0;) halo[i] = halo[i + 1] + packed[i + 1].k / 2;
  const int64_t outs = packed.back().outs;
  auto out = torch::empty({b, outs, h, w}, x.options());
  const int64_t threads = std::max<int64_t>(1, at::get_num_threads());
  // One band of rows per thread (contiguous, so the halo is recomputed once per border).
  at::parallel_for(0, b * h, (b * h + threads - 1) / threads, [&](int64_t begin, int64_t end) {
    std::vector<std::unique_ptr<float[]>> buffers(n);
    for (size_t i = 0; i + 1 < n; ++i) buffers[i].reset(new float[packed[i].outs * ring[i] * w]);
    for (int64_t bi = begin / h; bi <= (end - 1) / h; ++bi) {
      const int64_t y0 = std::max(begin, bi * h) - bi * h, y1 = std::min(end, (bi + 1) * h) - bi * h;
      std::vector<int64_t> next(n), stop(n);
      std::vector<Planes> src(n), dst(n);
      for (size_t i = 0; i < n; ++i) {
        next[i] = std::max<int64_t>(0, y0 - halo[i]);
        stop[i] = std::min<int64_t>(h, y1 + halo[i]);
        dst[i] = i + 1 < n ? Planes{buffers[i].get(), ring[i] * w, ring[i]}
                           : Planes{out.data_ptr<float>() + bi * outs * h * w, h * w, 0};
        src[i] = i == 0 ? Planes{x.data_ptr<float>() + bi * packed[0].c * h * w, h * w, 0}
                        : dst[i - 1];
      }
      // Computes layer i's rows below `upto`, first the rows of layer i - 1 they read.
      std::function<void(size_t, int64_t)> produce = [&](size_t i, int64_t upto) {
        const int pad = static_cast<int>(packed[i].k / 2);
        for (; next[i] < std::min(upto, stop[i]); ++next[i]) {
          if (i > 0) produce(i - 1, std::min(h, next[i] + pad + 1));
          for (int64_t g = 0; g < packed[i].outs / kO; ++g) {
            Planes o = dst[i];
            o.data += g * kO * o.plane;
            const Layer l{src[i], packed[i].c, h, w, packed[i].weights.data() + g * packed[i].taps * kO,
                          packed[i].biases.data() + g * kO, o, packed[i].relu};
            rows(l, static_cast<int>(packed[i].k), next[i]);
          }
        }
      };
      produce(n - 1, y1);
    }
  });
  return out;
}

namespace {

// dst = ((1 - t) * a + t * b) * scale + shift: the vertical half of a bilinear resize and
// an inference batch-norm.
__attribute__((always_inline)) inline void BlendAffineImpl(const float* a, const float* b, float t, float scale, float shift, int64_t n,
                 float* dst) {
  for (int64_t x = 0; x < n; ++x) dst[x] = ((1 - t) * a[x] + t * b[x]) * scale + shift;
}
HDDNET_ISA_DISPATCH(BlendAffine, BlendAffineImpl, (const float* a, const float* b, float t, float scale, float shift, int64_t n, float* dst), (a, b, t, scale, shift, n, dst))

}  // namespace

bool SmallConvHeadSupported(const std::vector<torch::Tensor>& maps, const torch::Tensor& weight) {
  if (maps.empty() || weight.dim() != 4 || weight.size(0) != 1) return false;
  int64_t c = 0;
  for (const auto& m : maps) {
    if (m.dim() != 4 || m.size(0) != maps[0].size(0) || m.numel() == 0) return false;
    c += m.size(1);
  }
  // Shapes only, as SmallConvSupported would see the concatenated map.
  return SmallConvSupported(torch::empty({0, c, 0, 0}, maps[0].options()), weight) &&
         std::all_of(maps.begin(), maps.end(), [&](const torch::Tensor& m) {
           return SmallConvSupported(m, torch::empty({1, m.size(1), 1, 1}, weight.options()));
         });
}

torch::Tensor SmallConvHeadCpu(const std::vector<torch::Tensor>& maps_in, int64_t h, int64_t w,
                               const torch::Tensor& scale_in, const torch::Tensor& shift_in,
                               const torch::Tensor& weight, const torch::Tensor& bias, bool relu,
                               CpuIsa isa) {
  HDDNET_CHECK(SmallConvHeadSupported(maps_in, weight) && h > 0 && w > 0,
               "SmallConvHeadCpu: unsupported maps or layer");
  const Kernels& kernels = KernelsFor(isa);
  const int64_t kR = kernels.head_rows;
  std::vector<torch::Tensor> maps;
  for (const auto& m : maps_in) maps.push_back(m.contiguous());
  const int64_t b = maps[0].size(0);
  const SmallConvPacked p = Pack(weight, bias, relu, 1);
  const int k = static_cast<int>(p.k), pad = k / 2;
  const auto scale = scale_in.to(torch::kFloat32).contiguous();
  const auto shift = shift_in.to(torch::kFloat32).contiguous();
  HDDNET_CHECK(scale.numel() == p.c && shift.numel() == p.c, "SmallConvHeadCpu: ", scale.numel(),
               " scales for ", p.c, " channels");
  // Per map: the source rows and columns of each output row and column, and their
  // weights, as upsample_bilinear2d computes them (align_corners: scale (in-1)/(out-1)).
  struct Axis {
    std::vector<int64_t> i0, i1;
    std::vector<float> t;
  };
  auto axis = [](int64_t in, int64_t out) {
    Axis a;
    const float s = out > 1 ? static_cast<float>(in - 1) / static_cast<float>(out - 1) : 0.f;
    for (int64_t o = 0; o < out; ++o) {
      const float src = s * static_cast<float>(o);
      const int64_t i = std::min<int64_t>(static_cast<int64_t>(src), in - 1);
      a.i0.push_back(i);
      a.i1.push_back(i + (i < in - 1 ? 1 : 0));
      a.t.push_back(src - static_cast<float>(i));
    }
    return a;
  };
  std::vector<Axis> rows, cols;
  for (const auto& m : maps) {
    rows.push_back(axis(m.size(2), h));
    cols.push_back(axis(m.size(3), w));
  }
  const int64_t ring = kR + k - 1;  // the rows one pass of kR output rows reads
  auto out = torch::empty({b, 1, h, w}, maps[0].options());
  const int64_t blocks = (h + kR - 1) / kR;
  const int64_t threads = std::max<int64_t>(1, at::get_num_threads());
  // Bands of whole kR-row blocks per thread: passes never write another band's rows.
  at::parallel_for(0, b * blocks, (b * blocks + threads - 1) / threads, [&](int64_t begin, int64_t end) {
    std::unique_ptr<float[]> buffer(new float[p.c * ring * w]);
    const Planes lines{buffer.get(), ring * w, ring};
    // Per channel, two source rows resized along x, and which rows they are.
    std::unique_ptr<float[]> cache(new float[p.c * 2 * w]);
    std::vector<int64_t> cached(static_cast<size_t>(p.c * 2), -1);
    // Row r of channel ch's plane resized along x (from the cache, or into the slot that
    // does not hold row `keep`).
    auto resized = [&](int64_t ch, const float* plane, int64_t mw, const Axis& cx, int64_t r,
                       int64_t keep) -> const float* {
      int64_t* id = &cached[2 * ch];
      for (int slot = 0; slot < 2; ++slot)
        if (id[slot] == r) return cache.get() + (2 * ch + slot) * w;
      const int slot = id[0] == keep ? 1 : 0;
      float* dst = cache.get() + (2 * ch + slot) * w;
      const float* src = plane + r * mw;
      for (int64_t x = 0; x < w; ++x) {
        const float tx = cx.t[x];
        dst[x] = (1 - tx) * src[cx.i0[x]] + tx * src[cx.i1[x]];
      }
      id[slot] = r;
      return dst;
    };
    for (int64_t i = begin; i < end;) {
      const int64_t bi = i / blocks, last = std::min(end, (bi + 1) * blocks);
      // This image's rows, from the first block's halo on.
      int64_t next = std::max<int64_t>(0, (i - bi * blocks) * kR - pad);
      std::fill(cached.begin(), cached.end(), -1);  // rows of the previous image
      for (; i < last; ++i) {
        const int64_t y0 = (i - bi * blocks) * kR;
        for (const int64_t upto = std::min<int64_t>(h, y0 + kR + pad); next < upto; ++next) {
          int64_t ch = 0;
          for (size_t m = 0; m < maps.size(); ++m) {
            const auto& map = maps[m];
            const int64_t mh = map.size(2), mw = map.size(3);
            const int64_t r0 = rows[m].i0[next], r1 = rows[m].i1[next];
            const float ty = rows[m].t[next];
            const bool same = mh == h && mw == w;
            for (int64_t c = 0; c < map.size(1); ++c, ++ch) {
              const float* plane = map.data_ptr<float>() + (bi * map.size(1) + c) * mh * mw;
              const float sc = scale.data_ptr<float>()[ch], sh = shift.data_ptr<float>()[ch];
              float* dst = lines.Row(ch, next, w);
              if (same) {
                BlendAffine(plane + next * w, plane + next * w, 0.f, sc, sh, w, dst);
                continue;
              }
              // Source rows resized along x once each, kept while output rows use them
              // (up to 1.44 output rows per source row at the detector's scales).
              const float* top = resized(ch, plane, mw, cols[m], r0, r1);
              const float* bottom = resized(ch, plane, mw, cols[m], r1, r0);
              BlendAffine(top, bottom, ty, sc, sh, w, dst);
            }
          }
        }
        const Layer l{lines, p.c, h, w, p.weights.data(), p.biases.data(),
                      {out.data_ptr<float>() + bi * h * w, h * w, 0}, relu};
        kernels.head_pass(l, k, y0);
      }
    }
  });
  return out;
}

}  // namespace hddnet::nets
