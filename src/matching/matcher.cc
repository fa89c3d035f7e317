#include "matching/matcher.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>
#include <thread>

#include "util/cpu_isa.h"
#include "util/error.h"
#include "util/misc.h"

// The nearest-neighbour search is a fused kernel: a register-blocked product of MR rows of
// image 1 with a panel of image-2 columns (packed so that each k gives a contiguous run of
// columns), reduced straight away into per-lane best/second-best of each row and best of
// each column. No N1 x N2 matrix of dot products is ever written.
//
// Every dot product is the same sequence of multiply-adds, sum over k = 0..D-1 from 0, in
// whatever tile, block or thread it is computed, so the result cannot depend on the block
// size or the thread count. The kernels are written with GCC vector extensions and compiled
// three times (AVX-512, AVX2 + FMA, baseline SSE2; off x86 only the generic one) inside
// functions with target attributes, because the project builds without -march;
// MatchDescriptors picks the widest one the CPU runs. AVX-512 and AVX2 both fuse the
// multiply-add (-ffp-contract=fast, see CMakeLists), so they give bit-identical dot
// products; the SSE2 kernel rounds the product separately (unless the whole project is
// built with FMA enabled, e.g. -march=native).

namespace hddnet {
namespace {

// Best and second-best dot product of one descriptor against the other image.
// The comparison (dot, -index) is a total order, so the result does not depend
// on how the work is split into blocks or threads.
struct Nearest {
  float best_dot = -std::numeric_limits<float>::infinity();
  float second_dot = -std::numeric_limits<float>::infinity();
  int64_t best = -1;
};

// Merges partial column results; only the best is needed for the cross check.
inline void MergeBest(Nearest* into, const Nearest& other) {
  if (other.best < 0) return;
  if (into->best < 0 || other.best_dot > into->best_dot ||
      (other.best_dot == into->best_dot && other.best < into->best)) {
    into->best_dot = other.best_dot;
    into->best = other.best;
  }
}


#define HDDNET_ALWAYS_INLINE inline __attribute__((always_inline))

// One SIMD kernel shape: W float lanes per vector, a tile of MR rows x NV vectors of
// columns (MR * NV accumulators, chosen to fit the register file of the target).
template <int W, int MR, int NV>
struct Shape {
  static constexpr int kLanes = W;
  static constexpr int kRows = MR;
  static constexpr int kVectors = NV;
  static constexpr int kPanel = W * NV;  // image-2 columns per packed panel
  typedef float F __attribute__((vector_size(4 * W)));
  typedef int32_t I __attribute__((vector_size(4 * W)));
};

// Everything a strip of rows needs; shared read-only by the threads.
struct Problem {
  const float* d1 = nullptr;      // n1 x dim, row-major
  const float* packed = nullptr;  // image 2 as panels: [panel][k][kPanel], zero padded
  int64_t n1 = 0, n2 = 0, dim = 0;
  int64_t num_panels = 0;
  int64_t panels_per_block = 1;   // panels kept in cache while a strip sweeps them
  bool cross_check = true;
};

// Per-thread scratch. Vectors are stored as plain floats / int32 (memcpy in and out), so
// no over-aligned allocation is needed.
struct Scratch {
  std::vector<float> lane_best, lane_second;  // strip rows x lanes
  std::vector<int32_t> lane_index;            // column of lane_best, -1 = none yet
  std::vector<float> col_best;                // num_panels * kPanel
  std::vector<int32_t> col_index;             // row of col_best, -1 = none yet
  std::vector<float> a_pad;                   // kRows x dim, for the last rows
  std::vector<float> tile;                    // kRows x kPanel dot products
};

// Out-parameter rather than a returned vector: a vector return value from a function
// compiled without the target's ISA changes the ABI (GCC -Wpsabi), even when inlined.
template <class V>
HDDNET_ALWAYS_INLINE void LoadV(V* v, const void* p) {
  std::memcpy(v, p, sizeof(V));
}
template <class V>
HDDNET_ALWAYS_INLINE void StoreV(void* p, const V& v) {
  std::memcpy(p, &v, sizeof(V));
}

// Rows [s0, s1) of image 1 against all of image 2; fills rows_out[s0..s1) and updates this
// thread's column bests (rows arrive in increasing order, so a strict > keeps the smaller
// row on ties). Inlined into one function per target so that it is compiled for it.
template <class S>
HDDNET_ALWAYS_INLINE void ProcessStrip(const Problem& p, int64_t s0, int64_t s1, Scratch* s,
                                       Nearest* rows_out) {
  using F = typename S::F;
  using I = typename S::I;
  constexpr int W = S::kLanes, MR = S::kRows, NV = S::kVectors, NP = S::kPanel;
  const float kInf = std::numeric_limits<float>::infinity();
  const int64_t dim = p.dim;
  F neg_inf;
  I lane;
  for (int l = 0; l < W; ++l) {
    neg_inf[l] = -kInf;
    lane[l] = l;
  }

  const int64_t strip = s1 - s0;
  for (int64_t i = 0; i < strip * W; ++i) {
    s->lane_best[i] = -kInf;
    s->lane_second[i] = -kInf;
    s->lane_index[i] = -1;
  }
  float* tile = s->tile.data();

  for (int64_t pb = 0; pb < p.num_panels; pb += p.panels_per_block) {
    const int64_t pe = std::min(p.num_panels, pb + p.panels_per_block);
    for (int64_t r0 = s0; r0 < s1; r0 += MR) {
      const int nr = static_cast<int>(std::min<int64_t>(MR, s1 - r0));
      const float* a = p.d1 + r0 * dim;
      if (nr < MR) {  // zero rows below the last one; they are never reduced
        std::fill(s->a_pad.begin(), s->a_pad.end(), 0.f);
        std::copy(a, a + nr * dim, s->a_pad.begin());
        a = s->a_pad.data();
      }
      for (int64_t panel = pb; panel < pe; ++panel) {
        const float* b = p.packed + panel * dim * NP;
        F acc[MR][NV];
#pragma GCC unroll 8
        for (int r = 0; r < MR; ++r) {
#pragma GCC unroll 8
          for (int v = 0; v < NV; ++v) acc[r][v] = F{};
        }
        for (int64_t k = 0; k < dim; ++k) {
          F bv[NV];
#pragma GCC unroll 8
          for (int v = 0; v < NV; ++v) LoadV(&bv[v], b + k * NP + v * W);
#pragma GCC unroll 8
          for (int r = 0; r < MR; ++r) {
            const float ar = a[r * dim + k];
#pragma GCC unroll 8
            for (int v = 0; v < NV; ++v) acc[r][v] += ar * bv[v];
          }
        }
        const int64_t c0 = panel * NP;
#pragma GCC unroll 8
        for (int r = 0; r < MR; ++r) {
#pragma GCC unroll 8
          for (int v = 0; v < NV; ++v) {
            F x = acc[r][v];
            // Padding columns past the last one can never be a best or second best.
            if (c0 + NP > p.n2) {
              x = (static_cast<int32_t>(c0 + v * W) + lane < static_cast<int32_t>(p.n2)) ? x : neg_inf;
            }
            StoreV(tile + (r * NV + v) * W, x);
          }
        }

        // Rows: per-lane running best / second best over the columns seen so far. Lanes see
        // their columns in increasing order, so a strict > keeps the smaller column on
        // ties; a NaN compares false everywhere and is never kept (as in a scalar loop).
        for (int r = 0; r < nr; ++r) {
          const int64_t o = (r0 - s0 + r) * W;
          F best, second;
          I index;
          LoadV(&best, &s->lane_best[o]);
          LoadV(&second, &s->lane_second[o]);
          LoadV(&index, &s->lane_index[o]);
#pragma GCC unroll 8
          for (int v = 0; v < NV; ++v) {
            F x;
            LoadV(&x, tile + (r * NV + v) * W);
            const I above_best = x > best;
            const F kept = x > second ? x : second;
            second = above_best ? best : kept;
            best = above_best ? x : best;
            index = above_best ? static_cast<int32_t>(c0 + v * W) + lane : index;
          }
          StoreV(&s->lane_best[o], best);
          StoreV(&s->lane_second[o], second);
          StoreV(&s->lane_index[o], index);
        }

        // Columns: best row, rows in increasing order.
        if (p.cross_check) {
#pragma GCC unroll 8
          for (int v = 0; v < NV; ++v) {
            const int64_t c = c0 + v * W;
            F best;
            I index;
            LoadV(&best, &s->col_best[c]);
            LoadV(&index, &s->col_index[c]);
            for (int r = 0; r < nr; ++r) {
              F x;
              LoadV(&x, tile + (r * NV + v) * W);
              const I above = x > best;
              best = above ? x : best;
              index = above ? I{} + static_cast<int32_t>(r0 + r) : index;
            }
            StoreV(&s->col_best[c], best);
            StoreV(&s->col_index[c], index);
          }
        }
      }
    }
  }

  // Lanes -> row. The best is the largest lane best, the smallest column among equal ones;
  // the second best is the largest of everything else: the other lanes' bests and the
  // chosen lane's second.
  for (int64_t i = 0; i < strip; ++i) {
    const float* best = &s->lane_best[i * W];
    const float* second = &s->lane_second[i * W];
    const int32_t* index = &s->lane_index[i * W];
    int chosen = -1;
    for (int l = 0; l < W; ++l) {
      if (index[l] < 0) continue;
      if (chosen < 0 || best[l] > best[chosen] ||
          (best[l] == best[chosen] && index[l] < index[chosen])) {
        chosen = l;
      }
    }
    Nearest n;
    if (chosen >= 0) {
      n.best_dot = best[chosen];
      n.best = index[chosen];
      for (int l = 0; l < W; ++l) n.second_dot = std::max(n.second_dot, l == chosen ? second[l] : best[l]);
    }
    rows_out[s0 + i] = n;
  }
}

// The compiled kernels. The shapes fit the register files: 32 zmm (24 accumulators + 4
// panel vectors + a broadcast), 16 ymm / xmm (12 + 2 + 1). The panel width (64, 16, 8
// columns) and MR = 6 rows also set the padding; block sizes make no difference to speed
// above a few hundred (compute-bound: the B panel of a tile is read from L1/L2).
using ShapeAvx512 = Shape<16, 6, 4>;
using ShapeAvx2 = Shape<8, 6, 2>;
using ShapeGeneric = Shape<4, 6, 2>;

#if defined(__x86_64__) || defined(__i386__)
#define HDDNET_MATCHER_X86 1
__attribute__((target("avx512f,fma"))) void StripAvx512(const Problem& p, int64_t s0,
                                                         int64_t s1, Scratch* s, Nearest* rows) {
  ProcessStrip<ShapeAvx512>(p, s0, s1, s, rows);
}
__attribute__((target("avx2,fma"))) void StripAvx2(const Problem& p, int64_t s0, int64_t s1,
                                                    Scratch* s, Nearest* rows) {
  ProcessStrip<ShapeAvx2>(p, s0, s1, s, rows);
}
#endif
void StripGeneric(const Problem& p, int64_t s0, int64_t s1, Scratch* s, Nearest* rows) {
  ProcessStrip<ShapeGeneric>(p, s0, s1, s, rows);
}

// Image 2 as panels of `panel` columns: packed[(q * dim + k) * panel + c] = d2(q * panel + c, k),
// zero past the last row.
void PackPanels(const FeatureDescriptors& d2, int panel, std::vector<float>* packed) {
  const int64_t n2 = d2.rows(), dim = d2.cols();
  const int64_t num_panels = (n2 + panel - 1) / panel;
  packed->assign(num_panels * dim * panel, 0.f);
  for (int64_t j = 0; j < n2; ++j) {
    const int64_t q = j / panel, c = j % panel;
    const float* src = d2.row(j).data();
    float* dst = packed->data() + q * dim * panel + c;
    for (int64_t k = 0; k < dim; ++k) dst[k * panel] = src[k];
  }
}

struct Kernel {
  int rows, panel, lanes;
  void (*strip)(const Problem&, int64_t, int64_t, Scratch*, Nearest*);
};

Kernel GetKernel(MatcherSimd simd) {
  switch (simd) {
#ifdef HDDNET_MATCHER_X86
    case MatcherSimd::kAvx512:
      return {ShapeAvx512::kRows, ShapeAvx512::kPanel, ShapeAvx512::kLanes, StripAvx512};
    case MatcherSimd::kAvx2:
      return {ShapeAvx2::kRows, ShapeAvx2::kPanel, ShapeAvx2::kLanes, StripAvx2};
#endif
    default:
      break;
  }
  return {ShapeGeneric::kRows, ShapeGeneric::kPanel, ShapeGeneric::kLanes, StripGeneric};
}

}  // namespace

void MatchingOptions::Check() const {
  HDDNET_CHECK(max_ratio > 0 && max_ratio <= 1, "MatchingOptions.max_ratio must be in (0, 1], got ",
               max_ratio);
  HDDNET_CHECK(!std::isnan(max_distance),
               "MatchingOptions.max_distance must be a number (negative = off)");
  HDDNET_CHECK(num_threads == -1 || num_threads >= 1,
               "MatchingOptions.num_threads must be -1 (all cores) or >= 1, got ", num_threads);
  HDDNET_CHECK(block_size >= 1, "MatchingOptions.block_size must be >= 1, got ", block_size);
}

double DescriptorDistance(double dot) { return std::sqrt(std::max(0.0, 2.0 - 2.0 * dot)); }

const char* MatcherSimdName(MatcherSimd simd) {
  switch (simd) {
    case MatcherSimd::kAvx512:
      return "avx512";
    case MatcherSimd::kAvx2:
      return "avx2";
    case MatcherSimd::kGeneric:
      break;
  }
  return "generic";
}

bool MatcherSimdSupported(MatcherSimd simd) {
  switch (simd) {
    case MatcherSimd::kAvx512:
#ifdef HDDNET_MATCHER_X86
      return CpuIsaAllowed(CpuIsa::kAvx512) && __builtin_cpu_supports("fma");
#else
      return false;
#endif
    case MatcherSimd::kAvx2:
#ifdef HDDNET_MATCHER_X86
      return CpuIsaAllowed(CpuIsa::kAvx2);
#else
      return false;
#endif
    case MatcherSimd::kGeneric:
      break;
  }
  return true;
}

MatcherSimd BestMatcherSimd() {
  static const MatcherSimd best = MatcherSimdSupported(MatcherSimd::kAvx512) ? MatcherSimd::kAvx512
                                  : MatcherSimdSupported(MatcherSimd::kAvx2) ? MatcherSimd::kAvx2
                                                                              : MatcherSimd::kGeneric;
  return best;
}

std::vector<std::pair<uint32_t, uint32_t>> MatchDescriptors(const FeatureDescriptors& d1,
                                                            const FeatureDescriptors& d2,
                                                            const MatchingOptions& options) {
  return MatchDescriptors(d1, d2, options, BestMatcherSimd());
}

std::vector<std::pair<uint32_t, uint32_t>> MatchDescriptors(const FeatureDescriptors& d1,
                                                            const FeatureDescriptors& d2,
                                                            const MatchingOptions& options,
                                                            MatcherSimd simd) {
  options.Check();
  HDDNET_CHECK(MatcherSimdSupported(simd), "MatchDescriptors: this CPU cannot run the ",
               MatcherSimdName(simd), " kernel");
  std::vector<std::pair<uint32_t, uint32_t>> matches;
  if (d1.rows() == 0 || d2.rows() == 0) return matches;
  HDDNET_CHECK(d1.cols() == d2.cols(), "MatchDescriptors: descriptor dimensions differ (", d1.cols(),
               " in image 1, ", d2.cols(), " in image 2)");
  HDDNET_CHECK(d1.cols() > 0, "MatchDescriptors: descriptors have zero dimensions");
  // Indices travel in int32 SIMD lanes.
  constexpr int64_t kMaxRows = std::numeric_limits<int32_t>::max() - 1024;
  HDDNET_CHECK(d1.rows() < kMaxRows && d2.rows() < kMaxRows,
               "MatchDescriptors: too many descriptors (", d1.rows(), " and ", d2.rows(),
               "; at most ", kMaxRows, " per image)");

  const Kernel kernel = GetKernel(simd);
  const int64_t n1 = d1.rows(), n2 = d2.rows();
  const int64_t block = options.block_size;
  std::vector<float> packed;
  PackPanels(d2, kernel.panel, &packed);

  Problem p;
  p.d1 = d1.data();
  p.packed = packed.data();
  p.n1 = n1;
  p.n2 = n2;
  p.dim = d1.cols();
  p.num_panels = (n2 + kernel.panel - 1) / kernel.panel;
  p.panels_per_block = std::max<int64_t>(1, (block + kernel.panel - 1) / kernel.panel);
  p.cross_check = options.cross_check;

  const int64_t num_strips = (n1 + block - 1) / block;
  const int num_threads = ResolveNumThreads(
      options.num_threads,
      static_cast<int>(std::min<int64_t>(num_strips, std::numeric_limits<int>::max())));
  std::vector<Nearest> rows(n1);
  std::vector<Scratch> scratch(num_threads);
  std::atomic<int64_t> next_strip{0};

  auto worker = [&](int thread_index) {
    Scratch& s = scratch[thread_index];
    const int64_t strip_rows = std::min(block, n1);
    s.lane_best.resize(strip_rows * kernel.lanes);
    s.lane_second.resize(strip_rows * kernel.lanes);
    s.lane_index.resize(strip_rows * kernel.lanes);
    if (options.cross_check) {
      s.col_best.assign(p.num_panels * kernel.panel, -std::numeric_limits<float>::infinity());
      s.col_index.assign(p.num_panels * kernel.panel, -1);
    }
    s.a_pad.resize(kernel.rows * p.dim);
    s.tile.resize(kernel.rows * kernel.panel);
    // Strips are taken in increasing order, so each thread sees its rows in increasing order.
    for (int64_t b = next_strip++; b < num_strips; b = next_strip++) {
      const int64_t s0 = b * block;
      kernel.strip(p, s0, std::min(n1, s0 + block), &s, rows.data());
    }
  };
  if (num_threads == 1) {
    worker(0);
  } else {
    std::vector<std::thread> threads;
    for (int t = 0; t < num_threads; ++t) threads.emplace_back(worker, t);
    for (auto& t : threads) t.join();
  }

  std::vector<Nearest> col_best;
  if (options.cross_check) {
    col_best.assign(n2, Nearest());
    for (const Scratch& s : scratch) {
      if (s.col_index.empty()) continue;
      for (int64_t j = 0; j < n2; ++j) {
        Nearest partial;
        partial.best_dot = s.col_best[j];
        partial.best = s.col_index[j];
        MergeBest(&col_best[j], partial);
      }
    }
  }

  const bool use_ratio = options.max_ratio < 1.0;
  const bool use_max_distance = options.max_distance >= 0;
  for (int64_t i = 0; i < n1; ++i) {
    const Nearest& n = rows[i];
    if (n.best < 0) continue;
    const double best_dist = DescriptorDistance(n.best_dot);
    if (use_max_distance && best_dist > options.max_distance) continue;
    // Without a second candidate (n2 == 1) the ratio test has nothing to compare.
    if (use_ratio && n2 > 1 &&
        best_dist >= options.max_ratio * DescriptorDistance(n.second_dot)) {
      continue;
    }
    if (options.cross_check && col_best[n.best].best != i) continue;
    matches.emplace_back(static_cast<uint32_t>(i), static_cast<uint32_t>(n.best));
  }
  return matches;
}

}  // namespace hddnet
