#pragma once
// A fused CPU kernel for the descriptor's hand-crafted block: the oriented filter bank,
// the per-orientation responses and the orientation pooling in one pass over each row,
// without the ~200 full-resolution temporaries the tensor version creates. Same results
// as HybridDescriptorImpl::HandcraftedFeaturesGeneric (tested); no autograd (the block
// has no parameters and its input, the image, needs no gradient).
#include <torch/torch.h>

#include "nets/model_config.h"
#include "util/cpu_isa.h"

namespace hddnet::nets {

// x: B x 1 x H x W float CPU; filters: as registered by HybridDescriptor (release:
// [main x pool_size, orthogonal x pool_size] per group; paper: one per orientation).
// isa: the level of the filter bank's register-blocked kernel (avx512, avx2; generic: a
// plain loop the compiler vectorises), another this process allows for tests.
torch::Tensor HandcraftedFeaturesCpu(const torch::Tensor& x, const torch::Tensor& filters,
                                     const DescriptorConfig& config,
                                     CpuIsa isa = KernelIsa());

// The descriptor trunk's input at inference: channels-last B x (1 + C) x H x W,
// [x, relu(HandcraftedFeaturesCpu(x) * scale + shift)] (scale, shift: the block's
// inference batch-norm, C values each), in one pass over the rows (the separate
// batch-norm and the concatenation into channels-last cost as much as the filter bank).
torch::Tensor HandcraftedTrunkInputCpu(const torch::Tensor& x, const torch::Tensor& filters,
                                       const DescriptorConfig& config, const torch::Tensor& scale,
                                       const torch::Tensor& shift,
                                       CpuIsa isa = KernelIsa());

// The same input for the int8 trunk (nets/quantized_conv.h): quint8 at qscale, channels-last
// B x (2 + C) x H x W, [relu(x), relu(-x), relu(features * scale + shift)]: the signed image
// as two unsigned channels (the trunk's first weights are split to match,
// SplitSignedFirstChannel), so that every channel has zero point 0.
torch::Tensor HandcraftedTrunkInputQuantizedCpu(const torch::Tensor& x,
                                                const torch::Tensor& filters,
                                                const DescriptorConfig& config,
                                                const torch::Tensor& scale,
                                                const torch::Tensor& shift, double qscale,
                                                CpuIsa isa = KernelIsa());

}  // namespace hddnet::nets
