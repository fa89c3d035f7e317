#pragma once
// Where a training step's time goes: LibTorch's (legacy) autograd profiler around a few
// steps, its events folded into self and total time per operator (forward and backward
// nodes alike) and per named scope (RECORD_USER_SCOPE), as a Markdown table.
// For bench/ and `train.profile_steps`, not for production paths: profiling slows
// every op by a few microseconds.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace hddnet::training {

struct OpTime {
  std::string name;
  int64_t calls = 0;
  double self_us = 0;   // time in this op minus the time of the ops it called
  double total_us = 0;  // inclusive (outermost call only when it recurses)
  // Floating-point operations of the learned convolutions inside (inclusive), from the
  // scopes they record while profiled (nets/layers.h, kFlopScopePrefix).
  double flops = 0;
};

struct OpProfile {
  std::vector<OpTime> ops;  // sorted by self time, largest first
  double wall_us = 0;       // wall time of the profiled region
  int64_t repetitions = 0;  // profiled regions merged here (the table is per region)
  void Merge(const OpProfile& other);  // adds another region's times
  // Markdown: the top `max_rows` operators by self time, per repetition, with shares;
  // scopes and operators holding learned convolutions show their GFLOP and the GFLOP/s
  // of their total time.
  std::string ToMarkdown(int max_rows = 40) const;
};

// Runs `body` once under the profiler and aggregates the events of all threads.
OpProfile ProfileOps(const std::function<void()>& body);

}  // namespace hddnet::training
