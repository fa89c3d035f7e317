#pragma once
// Training-mode batch normalisation followed by an optional ReLU, as one autograd op.
//
// LibTorch runs batch-norm, ReLU and their backward passes as four memory-bound kernels
// over every activation (about a quarter of a joint training step here); this op reads
// the conv output twice and writes once forward, reads twice and writes once backward.
// Same values and gradients as BatchNorm2d::forward + relu (tested), same running-stat
// update (momentum, unbiased variance, num_batches_tracked). float32 and bfloat16
// (autocast) inputs, channels-last or NCHW. Outside training mode, on other devices or
// types it simply calls the module.
#include <torch/torch.h>

namespace hddnet::nets {

torch::Tensor BatchNormRelu(const torch::Tensor& x, torch::nn::BatchNorm2dImpl& bn, bool relu);

}  // namespace hddnet::nets
