#pragma once
// Key.Net detector: the one definition used by inference and by training.
#include <torch/torch.h>

#include <memory>
#include <utility>

#include "nets/model_config.h"
#include "nets/small_conv_cpu.h"

namespace hddnet::nets {

class KeyNetImpl : public torch::nn::Module {
 public:
  explicit KeyNetImpl(const DetectorConfig& config);
  // image: B x 1 x H x W grayscale in [0, 1] (the image divided by its maximum).
  // Returns the B x 1 x H x W score map after ReLU.
  torch::Tensor forward(const torch::Tensor& image);

  const DetectorConfig& config() const { return config_; }

  // Inference only: folds the blocks' batch-norms into their convolutions and packs the
  // folded blocks for the fused chain once. Returns the number of batch-norms folded (0
  // when already folded).
  int Fold();

 private:
  torch::Tensor Blocks(const torch::Tensor& f);  // the conv blocks on one level's features

  DetectorConfig config_;
  torch::Tensor sobel_x_, sobel_y_;  // buffers, 1 x 1 x 3 x 3
  torch::nn::ModuleList blocks_{nullptr};  // conv -> BN -> ReLU, shared over levels
  torch::nn::BatchNorm2d final_bn_{nullptr};
  torch::nn::Conv2d last_conv_{nullptr};
  std::shared_ptr<const SmallConvChain> folded_blocks_;  // set by Fold where it can run
};
TORCH_MODULE(KeyNet);

// The 10 hand-crafted channels [dx, dx^2, dxx, dy, dy^2, dyy, dx*dy, dxx*dyy, dxy, dxy^2]
// from unnormalised Sobel filters (zero padding), as in the release.
torch::Tensor SobelFeatures(const torch::Tensor& x, const torch::Tensor& sobel_x,
                            const torch::Tensor& sobel_y);

// (x - mean) / (1 + std) over a k x k window with reflect padding; clip > 0 clamps
// to [-clip, clip]. k must be odd.
torch::Tensor LocalNorm(const torch::Tensor& x, int k, double clip);
// The same with tensor ops (any device, autograd); LocalNorm and SobelFeatures use the
// fused kernels of detector_cpu.h on CPU inputs that need no gradient.
torch::Tensor LocalNormGeneric(const torch::Tensor& x, int k, double clip);

// Level l of an internal pyramid: normalised Gaussian (sigma) on the full-resolution
// input, then bilinear resize (align_corners) to PyramidLevelSize: floor(H / factor^l) x
// floor(W / factor^l), at least 1.
torch::Tensor PyramidLevel(const torch::Tensor& x, int level, double factor, double sigma);
std::pair<int64_t, int64_t> PyramidLevelSize(int64_t h, int64_t w, int level, double factor);

// The detector's pyramid blur (HDD-Net's, the release's Key.Net: normalised, sigma 1.5).
inline constexpr double kDetectorPyramidSigma = 1.5;

}  // namespace hddnet::nets
