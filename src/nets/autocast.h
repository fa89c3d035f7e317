#pragma once
// bfloat16 autocast on the CPU while it lives (a no-op when off): convolutions and matrix
// products run in bf16, everything else stays float. Shared by the trainer
// (train.precision) and the extractor (HDDNetExtraction.precision); NativeBf16Allowed()
// (util/cpu_isa.h) says whether bf16 is fast here.
#include <ATen/autocast_mode.h>

namespace hddnet::nets {

class CpuAutocast {
 public:
  explicit CpuAutocast(bool on) : on_(on) {
    if (!on_) return;
    previous_ = at::autocast::is_cpu_enabled();
    at::autocast::set_cpu_enabled(true);
    at::autocast::set_autocast_cpu_dtype(at::kBFloat16);
  }
  // The casts of the weights it cached are dropped at the end, as torch.autocast's exit
  // does: in training they change every step.
  ~CpuAutocast() {
    if (!on_) return;
    at::autocast::set_cpu_enabled(previous_);
    if (!previous_) at::autocast::clear_cache();
  }
  CpuAutocast(const CpuAutocast&) = delete;
  CpuAutocast& operator=(const CpuAutocast&) = delete;

 private:
  bool on_, previous_ = false;
};

}  // namespace hddnet::nets
