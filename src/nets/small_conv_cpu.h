#pragma once
// Direct convolution for layers with few channels (the detector's 8-filter blocks), at
// inference. oneDNN's and LibTorch's kernels block over channels in 16s and more, so 8
// output channels ran them at 17 % of this CPU's FMA peak (79 GFLOP/s over the detector
// on 2 threads); this kernel keeps 8 output channels x 48 pixels of a row in 24 AVX-512
// registers, so each loaded input vector feeds 8 FMAs (on AVX2, 8 channels x 8 pixels in
// 8 of its 16 registers; one kernel source, small_conv_kernel.inc, for both). It equals
// torch::conv2d within float rounding (tests/nets/small_conv_cpu_test.cc).
#include <torch/torch.h>

#include <vector>

#include "util/cpu_isa.h"

namespace hddnet::nets {

// Output channels one pass of the kernel holds in registers: a layer's count must be a
// multiple of it, or 1 (the detector's last layer, run several rows a pass).
inline constexpr int kSmallConvOutBlock = 8;
// The widest kernel it takes (odd sizes 1 .. 7).
inline constexpr int kSmallConvMaxKernel = 7;

// The functions below run at KernelIsa() (so HDDNET_MAX_ISA=avx2 runs the AVX2 kernel;
// generic: nothing is supported), or at another level this process allows, for tests.

// True when SmallConvCpu can run this layer here: this CPU has AVX2 and FMA, x is a float
// CPU tensor B x C x H x W that needs no gradient, weight O x C x k x k float with O 1 or a
// multiple of kSmallConvOutBlock and k odd, at most kSmallConvMaxKernel.
bool SmallConvSupported(const torch::Tensor& x, const torch::Tensor& weight);

// conv2d(x, weight, bias, stride 1, "same" zero padding k / 2), then ReLU when relu;
// float B x O x H x W. Requires SmallConvSupported(x, weight). One layer runs as a
// one-layer chain (O a multiple of kSmallConvOutBlock) or as the head (O = 1).
torch::Tensor SmallConvCpu(const torch::Tensor& x, const torch::Tensor& weight,
                           const torch::Tensor& bias, bool relu, CpuIsa isa = KernelIsa());

// One layer of a chain: conv2d (stride 1, "same" zero padding), bias, optional ReLU.
struct SmallConvLayer {
  torch::Tensor weight, bias;
  bool relu = true;
};

// A layer's weights as the kernel reads them: [group][c][ky][kx][block] (one contiguous
// run of broadcasts per tap), and its biases (zero when it has none).
struct SmallConvPacked {
  std::vector<float> weights, biases;
  int64_t outs = 0, c = 0, k = 0, taps = 0;
  bool relu = true;
};

// The layers one after another, each as SmallConvCpu, computed a row at a time with each
// intermediate map held in a line buffer of k rows: only the first input and the last
// output pass through memory (the detector's blocks were bound by it, 3 maps each
// written and read back per level). Each thread runs a band of rows, recomputing the
// few rows of halo the bands share. Every layer must be SmallConvSupported on its input,
// with a multiple of kSmallConvOutBlock outputs. The weights are packed once, at
// construction (a folded detector packs its blocks when it folds them).
class SmallConvChain {
 public:
  // Requires Supported(layers) for some input; copies the weights.
  explicit SmallConvChain(const std::vector<SmallConvLayer>& layers);
  // The chain's layers can run on x (its shape, type, gradient and this CPU).
  bool Supports(const torch::Tensor& x) const;
  // Requires Supports(x).
  torch::Tensor Run(const torch::Tensor& x, CpuIsa isa = KernelIsa()) const;
  // Multiply-adds per output pixel of the whole chain (for the FLOP counters).
  int64_t MacsPerPixel() const;

 private:
  std::vector<SmallConvPacked> packed_;
};

bool SmallConvChainSupported(const torch::Tensor& x, const std::vector<SmallConvLayer>& layers);
// SmallConvChain(layers).Run(x).
torch::Tensor SmallConvChainCpu(const torch::Tensor& x, const std::vector<SmallConvLayer>& layers,
                                CpuIsa isa = KernelIsa());

// The detector's head without its full-resolution map: the channels of `maps` (each
// B x C_i x h_i x w_i float, resized bilinearly with align_corners to h x w as
// ResizeBilinear does, then concatenated), mapped per channel by x * scale + shift
// (inference batch-norm), then conv2d with weight 1 x sum(C_i) x k x k and bias ("same"
// zero padding), optionally ReLU. The resized, normalised rows exist only in a line
// buffer per thread: at 1600x1200 the concatenated map alone was 184 MB written and read.
// Requires SmallConvHeadSupported.
bool SmallConvHeadSupported(const std::vector<torch::Tensor>& maps, const torch::Tensor& weight);
torch::Tensor SmallConvHeadCpu(const std::vector<torch::Tensor>& maps, int64_t h, int64_t w,
                               const torch::Tensor& scale, const torch::Tensor& shift,
                               const torch::Tensor& weight, const torch::Tensor& bias, bool relu,
                               CpuIsa isa = KernelIsa());

}  // namespace hddnet::nets
