#pragma once
// Training-mode batch normalisation followed by an optional ReLU, as one autograd op.
//
// LibTorch runs batch-norm, ReLU and their backward passes as four memory-bound kernels
// over every activation (a fifth of the float joint training step in the first profile
// here, more with its bf16 kernels); this op makes two passes over the conv output and
// one write forward, two passes over output and gradient and one write backward.
// Same values and gradients as BatchNorm2d::forward + relu (tested), same running-stat
// update (momentum, unbiased variance, num_batches_tracked). float32 and bfloat16
// (autocast) inputs, channels-last or NCHW. Outside training mode, on other devices or
// types it simply calls the module.
#include <torch/torch.h>

#include <utility>

namespace hddnet::nets {

torch::Tensor BatchNormRelu(const torch::Tensor& x, torch::nn::BatchNorm2dImpl& bn, bool relu);

// The map x * scale + shift (per channel) that bn applies in evaluation mode.
std::pair<torch::Tensor, torch::Tensor> InferenceAffine(const torch::nn::BatchNorm2dImpl& bn);

// Inference (evaluation mode, no autograd): the same map applied to x in place, with the
// running statistics; returns x. For activations the caller owns (a fresh cat or block
// output): no second copy of a full-resolution activation.
torch::Tensor BatchNormReluInPlace(torch::Tensor x, torch::nn::BatchNorm2dImpl& bn, bool relu);

// For an activation the caller owns: BatchNormReluInPlace at inference, BatchNormRelu
// (training mode or autograd) otherwise.
torch::Tensor BatchNormReluOwned(torch::Tensor x, torch::nn::BatchNorm2dImpl& bn, bool relu);

}  // namespace hddnet::nets
