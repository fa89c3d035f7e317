#pragma once
// HDD-Net's multi-scale hybrid dense descriptor, both variants (model_config.h):
// one definition used by inference and training.
#include <torch/torch.h>

#include <memory>

#include "nets/model_config.h"
#include "nets/quantized_conv.h"

namespace hddnet::nets {

// The oriented hand-crafted filter bank: num_orientations x 1 x k x k, circularly
// masked. Orientation r's filter is exactly the 90-degree rotation of orientation
// r - num_orientations/4 (paper, 360 deg) or r - num_orientations/2 (release, 180 deg),
// so rotating the image by 90 degrees permutes the channels exactly.
torch::Tensor OrientedFilterBank(const DescriptorConfig& config);
// The un-rotated base filter (k x k): Farid derivative or odd Gabor.
torch::Tensor BaseFilter(const DescriptorConfig& config);

class HybridDescriptorImpl : public torch::nn::Module {
 public:
  explicit HybridDescriptorImpl(const DescriptorConfig& config);
  // image: B x 1 x H x W in [0, 1], H and W multiples of 4. Returns the raw (not
  // normalised) B x dim x H/4 x W/4 map; cell (i, j) is centred on pixel (4i, 4j).
  torch::Tensor forward(const torch::Tensor& image);
  // The hand-crafted block on an already locally normalised level image, before its
  // batch-norm: B x NumHandcraftedChannels() x H x W, orientation-pooled.
  torch::Tensor HandcraftedFeatures(const torch::Tensor& normalized_image);
  // The same with tensor ops (any device, autograd-capable); HandcraftedFeatures uses a
  // fused CPU kernel where it can (nets/handcrafted_cpu.h).
  torch::Tensor HandcraftedFeaturesGeneric(const torch::Tensor& normalized_image);

  const DescriptorConfig& config() const { return config_; }
  // Inference (no autograd) runs the hand-crafted block and trunk on horizontal strips
  // of about this many pixels (at least kStripMinRows rows), and the fusion on strips of
  // the 1/4-resolution map; 0 = whole levels. The extractor sets it
  // (HDDNetExtractionOptions::strip_pixels).
  void set_strip_pixels(int64_t pixels) { strip_pixels_ = pixels; }
  // Inference with int8 convolutions (QuantizedConvChain) for the trunk and the fusion's
  // ReLU layers: the trunk's input is quantized by the hand-crafted block's kernel (the
  // signed image as two unsigned channels, HandcraftedTrunkInputQuantizedCpu), the levels'
  // maps stay quint8 through their resize and concatenation, and the last fusion layer
  // (signed output) runs in float or bf16. Call after FoldBatchNorm. clip: activations
  // are quantized in [0, clip].
  void EnableInt8(double clip);
  bool int8() const { return qtrunk_ != nullptr; }

 private:
  torch::Tensor Level(const torch::Tensor& image, int level);
  // Hand-crafted block, concatenation with the image and trunk on a normalised level.
  torch::Tensor TrunkOn(const torch::Tensor& normalized_level);
  // The fusion convolutions on the levels' concatenation.
  torch::Tensor Fusion(const torch::Tensor& levels);
  static constexpr int64_t kStripMinRows = 64;
  static constexpr int64_t kStripHalo = 16;  // > the receptive-field radius, 3 + 11 px
  // The fusion's strips, in rows of the 1/4-resolution map: about strip_pixels_ / 8
  // positions (it has ~4x the channels of a full-resolution trunk strip, on 1/16 the area).
  static constexpr int64_t kFusionStripMinRows = 16;
  static constexpr int64_t kFusionStripDivisor = 8;
  static constexpr int64_t kFusionStripHalo = 4;  // > the fusion's radius, 3 rows
  static constexpr int64_t kStride = DescriptorConfig::kStride;
  DescriptorConfig config_;
  torch::Tensor filters_;  // buffer: the oriented filter bank
  int64_t filter_taps_ = 0;  // its non-zero taps (the profile's FLOP count)
  torch::nn::BatchNorm2d hc_bn_{nullptr};
  torch::nn::Sequential trunk_{nullptr};
  torch::nn::Sequential fusion_{nullptr};
  int64_t strip_pixels_ = 0;
  std::shared_ptr<QuantizedConvChain> qtrunk_, qfusion_;
};
TORCH_MODULE(HybridDescriptor);

// Samples dense maps at keypoints: map B x D x h x w (cell (i, j) at pixel
// (stride*i, stride*j)), points B x N x 2 as (x, y) in the map's full-resolution
// pixel coordinates (origin at the first pixel's centre). Bilinear, L2-normalised:
// returns B x N x D. Differentiable w.r.t. the map.
torch::Tensor SampleDescriptors(const torch::Tensor& map, const torch::Tensor& points,
                                int stride = DescriptorConfig::kStride);

}  // namespace hddnet::nets
