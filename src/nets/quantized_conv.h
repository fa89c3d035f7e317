#pragma once
// int8 convolutions for inference: LibTorch's quantized convolutions on its oneDNN engine
// (AVX512-VNNI, or AVX2's vpmaddubsw), about 2x a bf16 and 2.2x a float 3x3 convolution
// on this CPU (docs/extraction.md, "int8 descriptor"). Weights per output channel,
// activations per tensor with zero point 0: every layer here ends in a ReLU.
#include <torch/torch.h>

#include <memory>
#include <vector>

namespace hddnet::nets {

class ConvBlockImpl;

// One conv + ReLU layer in float: weight O x C x k x k, bias O, "same" padding (k / 2).
struct QuantizedConvLayer {
  torch::Tensor weight, bias;
  int64_t stride = 1;
  // A folded ConvBlock with a ReLU (throws otherwise).
  static QuantizedConvLayer FromBlock(const ConvBlockImpl& block);
};

// The layer for an input whose channel 0 is given as two unsigned channels, relu(v) and
// relu(-v) (HandcraftedTrunkInputQuantizedCpu): weights [w0, -w0, w1, ...], equal in float.
QuantizedConvLayer SplitSignedFirstChannel(const QuantizedConvLayer& layer);

// A chain of conv + ReLU layers in int8, quint8 in and out. Every activation, the input
// included, is quantized in [0, clip] (255 steps): the layers end in a batch-norm without
// affine parameters, so their pre-activations have unit variance on the training data
// whatever the model, and one clip serves every layer.
class QuantizedConvChain {
 public:
  QuantizedConvChain(const std::vector<QuantizedConvLayer>& layers, double clip);
  ~QuantizedConvChain();
  // q: quint8 at scale(), zero point 0, N x C x H x W; returns the same kind.
  torch::Tensor Run(const torch::Tensor& q) const;
  double scale() const { return scale_; }

  // Whether this LibTorch has the quantized engine (oneDNN) the chain needs.
  static bool Available();

 private:
  struct Packed;
  std::vector<std::unique_ptr<Packed>> layers_;
  double scale_;
};

// dst[i] = round(src[i] * inv_scale) saturated to [0, 255] (halves up): the one rounding
// rule of every quantization here; vectorised per instruction set (util/isa_dispatch.h).
void QuantizeRowNonNegative(const float* src, int64_t n, float inv_scale, uint8_t* dst);

// Float (or bf16) x to quint8 at scale, zero point 0: round(x / scale) saturated to
// [0, 255], channels-last for 4-d input. Parallel, unlike torch::quantize_per_tensor.
torch::Tensor QuantizeNonNegative(const torch::Tensor& x, double scale);
// quint8 (zero point 0) to float in the same layout; parallel, unlike Tensor::dequantize.
torch::Tensor DequantizeNonNegative(const torch::Tensor& q);

}  // namespace hddnet::nets
