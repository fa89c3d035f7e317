#pragma once
// Building blocks shared by the detector and the descriptor.
#include <torch/torch.h>

#include <string>

namespace hddnet::nets {

// While a profiler runs, each learned convolution (ConvBlock) also records an empty
// scope named kFlopScopePrefix + its floating-point operations (2 per multiply-add), so
// that the profile (training/op_profile) can give each stage's achieved GFLOP/s. Nothing
// is built or recorded otherwise.
inline constexpr const char* kFlopScopePrefix = "hddnet::flops=";

// Records that scope for a convolution of weight (O x C x kh x kw) that gave output y
// (RecordFlops: for a count of operations).
void RecordConvFlops(const torch::Tensor& y, const torch::Tensor& weight);
void RecordFlops(int64_t flops);

// conv -> [batch-norm] -> [ReLU], foldable: after Fold() the batch-norm's affine map is
// merged into the conv's weight and bias (inference only).
class ConvBlockImpl : public torch::nn::Module {
 public:
  struct Options {
    int in = 1, out = 1, kernel = 3, stride = 1;
    bool bias = false;
    bool bn = true;
    bool bn_affine = false;
    bool relu = true;
    double bn_eps = 1e-5;
  };
  explicit ConvBlockImpl(const Options& options);
  torch::Tensor forward(const torch::Tensor& x);
  // Returns true when a batch-norm was folded.
  bool Fold();

  // After Fold() (or without a batch-norm) the block is conv(weight, bias) [-> ReLU].
  bool IsPlainConv() const { return !bn_ || folded_; }
  const Options& options() const { return options_; }
  const torch::Tensor& weight() const { return weight_; }
  const torch::Tensor& bias() const { return bias_; }

 private:
  Options options_;
  torch::Tensor weight_, bias_;
  torch::nn::BatchNorm2d bn_{nullptr};
  bool folded_ = false;
};
TORCH_MODULE(ConvBlock);

// Separable normalised Gaussian with zero padding ("SAME"), one channel at a time.
torch::Tensor GaussianBlur(const torch::Tensor& x, double sigma);

// Bilinear resize with align_corners = true (TF's resize_images semantics in the release).
torch::Tensor ResizeBilinear(const torch::Tensor& x, int64_t h, int64_t w);

}  // namespace hddnet::nets
