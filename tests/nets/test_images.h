#pragma once
// Smooth random test images for the network tests.
#include <torch/torch.h>

#include "nets/layers.h"

namespace hddnet::nets::testing {

// B x 1 x H x W, values in [0, 1], structure at a few pixels' scale.
inline torch::Tensor SmoothNoise(int64_t h, int64_t w, uint64_t seed, double sigma = 1.5) {
  torch::manual_seed(seed);
  auto x = GaussianBlur(torch::rand({1, 1, h, w}), sigma);
  x = x - x.min();
  return x / x.max();
}

}  // namespace hddnet::nets::testing
