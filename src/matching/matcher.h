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
  // Rows (and columns) per matrix-product block. Only memory and speed depend on
  // it, never the result: ties are always broken towards the smaller index.
  int block_size = 1024;

  void Check() const;  // throws Error naming the bad option
};

// Descriptor distance used throughout: Euclidean distance of unit vectors from
// their dot product, sqrt(max(0, 2 - 2 dot)).
double DescriptorDistance(double dot);

// Matches rows of d1 (image 1) to rows of d2 (image 2). Returns (index in d1,
// index in d2) pairs sorted by the first index. Nearest neighbours come from
// blocked matrix products d1_block * d2_block^T (Eigen GEMM). Either input empty
// gives no matches; different descriptor dimensions throw Error.
std::vector<std::pair<uint32_t, uint32_t>> MatchDescriptors(const FeatureDescriptors& d1,
                                                            const FeatureDescriptors& d2,
                                                            const MatchingOptions& options);

}  // namespace hddnet
