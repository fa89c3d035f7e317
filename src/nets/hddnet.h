#pragma once
// The full model: detector + descriptor, built from a ModelConfig.
#include <torch/torch.h>

#include "nets/descriptor.h"
#include "nets/keynet.h"
#include "nets/model_config.h"

namespace hddnet::nets {

class HDDNetImpl : public torch::nn::Module {
 public:
  explicit HDDNetImpl(const ModelConfig& config);
  const ModelConfig& config() const { return config_; }
  KeyNet detector{nullptr};
  HybridDescriptor descriptor{nullptr};

 private:
  ModelConfig config_;
};
TORCH_MODULE(HDDNet);

// Folds every conv -> batch-norm pair into the conv (inference only: the model must be
// in eval mode and is not trainable afterwards). Returns the number of pairs folded.
int FoldBatchNorm(HDDNet& model);

}  // namespace hddnet::nets
