#include "nets/hddnet.h"

#include "nets/layers.h"

namespace hddnet::nets {

HDDNetImpl::HDDNetImpl(const ModelConfig& config) : config_(config) {
  config_.Check();
  detector = register_module("detector", KeyNet(config_.detector));
  descriptor = register_module("descriptor", HybridDescriptor(config_.descriptor));
}

int FoldBatchNorm(HDDNet& model) {
  int n = model->detector->Fold();  // also packs its blocks for the fused kernel
  for (const auto& m : model->descriptor->modules(/*include_self=*/false)) {
    if (auto* block = m->as<ConvBlockImpl>()) n += block->Fold() ? 1 : 0;
  }
  return n;
}

}  // namespace hddnet::nets
