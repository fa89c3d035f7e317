#include "training/op_profile.h"

#include <torch/csrc/autograd/profiler_legacy.h>

#include <algorithm>
#include <cstring>
#include <iomanip>
#include <map>
#include <sstream>

#include "nets/layers.h"
#include "util/timer.h"

namespace hddnet::training {

namespace prof = torch::autograd::profiler;

namespace {

struct Open {
  std::string name;
  uint64_t handle;
  double start_us;
  double child_us = 0;
  double flops = 0;  // inclusive
};

// Folds one thread's push/pop events (nested, pops matched by handle) into `acc`.
void Fold(const std::vector<prof::LegacyEvent>& events, std::map<std::string, OpTime>* acc) {
  std::vector<Open> stack;
  for (const auto& e : events) {
    if (e.kind() == prof::EventKind::PushRange) {
      stack.push_back({e.name(), e.handle(), e.cpuUs()});
    } else if (e.kind() == prof::EventKind::PopRange) {
      // The matching push is normally on top; unmatched pops (a range opened before the
      // profiler started) are dropped.
      auto it = std::find_if(stack.rbegin(), stack.rend(),
                             [&](const Open& o) { return o.handle == e.handle(); });
      if (it == stack.rend()) continue;
      const size_t index = stack.size() - 1 - (it - stack.rbegin());
      stack.resize(index + 1);
      const Open open = stack.back();
      stack.pop_back();
      const double inclusive = e.cpuUs() - open.start_us;
      if (open.name.rfind(nets::kFlopScopePrefix, 0) == 0) {
        // A convolution's FLOP marker: counted in the scopes around it, not an op itself.
        const double flops = std::stod(open.name.substr(std::strlen(nets::kFlopScopePrefix)));
        if (!stack.empty()) {
          stack.back().child_us += inclusive;
          stack.back().flops += flops;
        }
        continue;
      }
      OpTime& t = (*acc)[open.name];
      t.name = open.name;
      ++t.calls;
      t.self_us += inclusive - open.child_us;
      const bool nested_in_itself = std::any_of(
          stack.begin(), stack.end(), [&](const Open& o) { return o.name == open.name; });
      if (!nested_in_itself) {
        t.total_us += inclusive;
        t.flops += open.flops;
      }
      if (!stack.empty()) {
        stack.back().child_us += inclusive;
        stack.back().flops += open.flops;
      }
    }
  }
}

// The " | GFLOP | GFLOP/s" cells of a row; blank where no learned convolution ran inside.
std::string FlopCells(const OpTime& t, double n) {
  if (t.flops <= 0) return " |  | ";
  std::ostringstream os;
  os << std::fixed << std::setprecision(1) << " | " << t.flops / n / 1e9 << " | "
     << t.flops / std::max(t.total_us, 1.0) / 1e3;
  return os.str();
}

std::string Ms(double us, int precision = 1) {
  std::ostringstream os;
  os << std::fixed << std::setprecision(precision) << us / 1000.0;
  return os.str();
}

}  // namespace

OpProfile ProfileOps(const std::function<void()>& body) {
  OpProfile p;
  p.repetitions = 1;
  prof::thread_event_lists lists;
  Timer wall;
  {
    prof::enableProfilerLegacy(torch::profiler::impl::ProfilerConfig(torch::profiler::impl::ProfilerState::CPU));
    try {
      body();
    } catch (...) {
      prof::disableProfilerLegacy();
      throw;
    }
    lists = prof::disableProfilerLegacy();
  }
  p.wall_us = wall.ElapsedSeconds() * 1e6;
  std::map<std::string, OpTime> acc;
  for (const auto& list : lists) Fold(list, &acc);
  for (auto& [name, t] : acc) p.ops.push_back(t);
  std::sort(p.ops.begin(), p.ops.end(),
            [](const OpTime& a, const OpTime& b) { return a.self_us > b.self_us; });
  return p;
}

void OpProfile::Merge(const OpProfile& other) {
  std::map<std::string, OpTime> acc;
  for (const auto& t : ops) acc[t.name] = t;
  for (const auto& t : other.ops) {
    OpTime& a = acc[t.name];
    a.name = t.name;
    a.calls += t.calls;
    a.self_us += t.self_us;
    a.total_us += t.total_us;
    a.flops += t.flops;
  }
  ops.clear();
  for (auto& [name, t] : acc) ops.push_back(t);
  std::sort(ops.begin(), ops.end(), [](const OpTime& a, const OpTime& b) { return a.self_us > b.self_us; });
  wall_us += other.wall_us;
  repetitions += other.repetitions;
}

std::string OpProfile::ToMarkdown(int max_rows) const {
  std::ostringstream os;
  const double n = static_cast<double>(std::max<int64_t>(repetitions, 1));
  double self_sum = 0;
  for (const auto& t : ops) self_sum += t.self_us;
  os << "Per step, mean of " << repetitions << " profiled steps; wall " << Ms(wall_us / n)
     << " ms per step, operator self time " << Ms(self_sum / n) << " ms (the rest is outside "
     << "LibTorch's operators).\n\n"
     << "Named scopes (total time, operators inside included):\n\n"
     << "| scope | calls | total ms | % of wall | GFLOP | GFLOP/s |\n|---|---|---|---|---|---|\n";
  for (const auto& t : ops) {
    if (t.name.rfind("hddnet::", 0) != 0) continue;
    os << "| " << t.name << " | " << Ms(t.calls * 1000.0 / n, 1) << " | " << Ms(t.total_us / n)
       << " | " << std::fixed << std::setprecision(1) << 100.0 * t.total_us / std::max(wall_us, 1.0)
       << FlopCells(t, n) << " |\n";
  }
  os << "\nOperators by self time (a scope's self time is what ran in it outside any operator, "
     << "e.g. a custom kernel):\n\n"
     << "| operator or scope | calls | self ms | self % | total ms | GFLOP | GFLOP/s |\n"
     << "|---|---|---|---|---|---|---|\n";
  int rows = 0;
  for (const auto& t : ops) {
    if (rows++ >= max_rows) break;
    os << "| " << t.name << " | " << Ms(t.calls * 1000.0 / n, 1) << " | " << Ms(t.self_us / n)
       << " | " << std::fixed << std::setprecision(1) << 100.0 * t.self_us / std::max(wall_us, 1.0)
       << " | " << Ms(t.total_us / n) << FlopCells(t, n) << " |\n";
  }
  return os.str();
}

}  // namespace hddnet::training
