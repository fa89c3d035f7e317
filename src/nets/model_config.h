#pragma once
// Architecture configuration of HDD-Net, carried inside every model file so that a
// file fully determines the network it holds. No LibTorch include here on purpose:
// this header is cheap, the modules (keynet.h, descriptor.h) are not.
#include <string>
#include <vector>

namespace hddnet::nets {

// Key.Net detector (paper and release agree on the architecture).
struct DetectorConfig {
  int num_filters = 8;         // per learnable block
  int num_blocks = 3;          // learnable 5x5 conv+BN+ReLU blocks
  int num_levels = 3;          // internal pyramid levels, weights shared
  double level_factor = 1.2;   // internal pyramid factor
  int kernel_size = 5;
  int local_norm_size = 65;    // release: (x - mean) / (1 + std), unclipped
  double bn_eps = 1e-3;        // TF's default (the release was TF)
  void Check() const;
};

enum class DescriptorVariant {
  kRelease,  // 7x7 Farid derivative, 8 groups x 5 rotations over 180 deg, 5 responses, 128-d
  kPaper,    // Gabor at R=16 rotations over 360 deg, [h, h+, -h-], cyclic pool 3/2, 256-d
};
std::string DescriptorVariantName(DescriptorVariant v);
DescriptorVariant DescriptorVariantFromName(const std::string& name);  // throws Error

struct DescriptorConfig {
  DescriptorVariant variant = DescriptorVariant::kRelease;
  int dim = 128;
  int num_levels = 3;             // internal Gaussian pyramid, trunk weights shared
  double level_factor = 1.2;
  double level_sigma = 1.5;       // Gaussian before resizing levels > 0 (normalised kernel)
  int local_norm_size = 31;
  double local_norm_clip = 6.0;
  // Hand-crafted block.
  int hc_kernel_size = 7;
  int num_orientations = 40;      // release: 8 groups x 5; paper: R = 16
  int pool_size = 5;              // release: 5 consecutive, non-cyclic; paper: 3 cyclic
  int pool_stride = 5;            // release: 5; paper: 2
  // Paper's Gabor (the paper gives no parameters; chosen here, see docs/architecture.md).
  double gabor_sigma = 2.0;
  double gabor_lambda = 6.0;
  double gabor_gamma = 0.5;
  // Trunk (ASLFeat/L2-Net), 3x3 convs; a stride-2 conv at indices 2 and 4.
  std::vector<int> trunk_channels = {32, 32, 64, 64, 128, 128};
  // Fusion head at 1/4 resolution on the concatenated levels: hidden convs with
  // BN+ReLU, then the final conv to `dim` (no BN, no ReLU).
  std::vector<int> fusion_channels = {128, 128};
  double bn_eps = 1e-5;
  static constexpr int kStride = 4;  // output map is at 1/4 resolution

  static DescriptorConfig Release();
  static DescriptorConfig Paper();
  int NumHandcraftedChannels() const;  // channels out of the hand-crafted block
  void Check() const;
};

struct ModelConfig {
  static constexpr int kFormatVersion = 1;
  DetectorConfig detector;
  DescriptorConfig descriptor;

  static ModelConfig Release();
  static ModelConfig Paper();
  void Check() const;  // throws Error
  // "key = value" lines; FromText(ToText()) round-trips exactly.
  std::string ToText() const;
  static ModelConfig FromText(const std::string& text);  // throws Error
};

}  // namespace hddnet::nets
