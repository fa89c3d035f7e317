#pragma once
// Nearest-neighbour matching of float descriptors (L2-normalised rows), the one
// matcher that evaluation, pipelines and training share so that every method is
// compared with the same rules.
#include <cstdint>
#include <utility>
#include <vector>

#include "features/types.h"

namespace hddnet {

struct MatchingOptions {
  // Keep a match i -> j only if i is also the nearest neighbour of j (mutual NN).
  bool cross_check = true;
  // Lowe's ratio test, from image 1 to image 2 only: keep i -> j only if
  // dist(i, nearest) < max_ratio * dist(i, second nearest). 1.0 disables it.
  double max_ratio = 0.8;
  // Reject matches whose descriptor distance exceeds this (distances of unit
  // vectors lie in [0, 2]); negative = off.
  double max_distance = -1;
  // Threads; -1 = all cores.
  int num_threads = -1;
  // Rows of image 1 per unit of work (one thread's strip) and columns of image 2 per
  // cache block. Only memory and speed depend on it, never the result: every dot
  // product is computed the same way wherever it falls, and ties are always broken
  // towards the smaller index.
  int block_size = 256;

  void Check() const;  // throws Error naming the bad option
};

// Descriptor distance used throughout: Euclidean distance of unit vectors from
// their dot product, sqrt(max(0, 2 - 2 dot)).
double DescriptorDistance(double dot);

// Matches rows of d1 (image 1) to rows of d2 (image 2). Returns (index in d1,
// index in d2) pairs sorted by the first index. Nearest neighbours come from a
// blocked product d1 * d2^T fused with the best / second-best / column-best
// reductions (SIMD, no N1 x N2 matrix stored). Either input empty gives no
// matches; different descriptor dimensions throw Error. Ties: the smaller index of
// image 2 is a row's nearest, the smaller index of image 1 a column's; a tie for
// the best also makes the second best equal to it (the ratio test then rejects).
std::vector<std::pair<uint32_t, uint32_t>> MatchDescriptors(const FeatureDescriptors& d1,
                                                            const FeatureDescriptors& d2,
                                                            const MatchingOptions& options);

// The SIMD kernels, compiled for each target (the project builds without -march).
// MatchDescriptors uses BestMatcherSimd(). Each dot product is a sum over k in
// order, fused multiply-adds for AVX-512 and AVX2 (bit-identical to each other),
// separate multiply and add for the generic SSE2 kernel (without -march), so that
// kernel can differ from the others in the last bit of a dot product (and so,
// rarely, in a match).
enum class MatcherSimd { kGeneric, kAvx2, kAvx512 };
const char* MatcherSimdName(MatcherSimd simd);
bool MatcherSimdSupported(MatcherSimd simd);  // by this CPU (and OS)
MatcherSimd BestMatcherSimd();
// MatchDescriptors with the given kernel (tests, benchmarks); throws Error if this CPU
// cannot run it.
std::vector<std::pair<uint32_t, uint32_t>> MatchDescriptors(const FeatureDescriptors& d1,
                                                            const FeatureDescriptors& d2,
                                                            const MatchingOptions& options,
                                                            MatcherSimd simd);

}  // namespace hddnet
