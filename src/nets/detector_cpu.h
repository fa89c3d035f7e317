#pragma once
// Fused CPU kernels for the memory-bound parts of the networks, used where no gradient
// is needed (the image-side preprocessing always; the detector's last convolution at
// inference). Each equals its tensor-op version in keynet.cc within float rounding
// (tested). On this CPU the tensor versions spent most of the detector's time in
// temporaries and in oneDNN's poor single-output-channel convolution.
#include <torch/torch.h>

#include <vector>

namespace hddnet::nets {

// (x - mean) / (1 + std) over k x k with reflect padding (replicate when the image is
// smaller than the pad), optional clipping; x: B x 1 x H x W float CPU.
torch::Tensor LocalNormCpu(const torch::Tensor& x, int k, double clip);

// A separable blur with the odd-length taps along y then x, "same" zero padding; any
// B x C x H x W float CPU tensor.
torch::Tensor SeparableBlurCpu(const torch::Tensor& x, const std::vector<float>& taps);

// The detector's 10 Sobel channels (see SobelFeatures), zero padding.
torch::Tensor SobelFeaturesCpu(const torch::Tensor& x);

// A k x k convolution with a single output channel ("same" zero padding).
torch::Tensor Conv2dSingleOutputCpu(const torch::Tensor& x, const torch::Tensor& weight,
                                    const torch::Tensor& bias);

}  // namespace hddnet::nets
