#pragma once
#include <chrono>
#include <string>

namespace hddnet {

class Timer {
 public:
  Timer() { Restart(); }
  void Restart() { start_ = std::chrono::steady_clock::now(); }
  double ElapsedSeconds() const;

 private:
  std::chrono::steady_clock::time_point start_;
};

// Peak resident set size of this process in bytes (from /proc/self/status VmHWM).
size_t PeakRssBytes();

// "1h02m", "3m05s", "12.3s"
std::string FormatDuration(double seconds);

}  // namespace hddnet
