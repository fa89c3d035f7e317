#pragma once
// A portable random source for the synthetic data. std::mt19937 is fully specified by
// the standard, but std::uniform_*_distribution is not, so the mapping to ranges is
// done here with explicit arithmetic: the same seed gives the same images everywhere.
#include <cmath>
#include <cstdint>
#include <random>

namespace hddnet {
namespace synth {

// Derives an independent seed for sub-part `index` of something seeded with `seed`
// (splitmix64 finaliser), so that e.g. quad 3's texture does not depend on how many
// random numbers were drawn before it.
inline uint32_t MixSeed(uint32_t seed, uint64_t index) {
  uint64_t z = (static_cast<uint64_t>(seed) << 32) ^ (index + 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  return static_cast<uint32_t>(z ^ (z >> 32));
}

class Random {
 public:
  explicit Random(uint32_t seed) : engine_(seed) {}

  // Uniform in [0, 1), 32 bits of resolution.
  double Uniform() { return static_cast<double>(engine_()) * (1.0 / 4294967296.0); }
  // Uniform in [lo, hi).
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Uniform integer in [lo, hi] (inclusive).
  int UniformInt(int lo, int hi) {
    const double span = static_cast<double>(hi) - static_cast<double>(lo) + 1.0;
    const int v = lo + static_cast<int>(Uniform() * span);
    return v > hi ? hi : v;
  }
  // exp(Uniform(log lo, log hi)), lo and hi > 0: sizes spread evenly over scales.
  double LogUniform(double lo, double hi);
  bool Bernoulli(double p) { return Uniform() < p; }

 private:
  std::mt19937 engine_;
};

inline double Random::LogUniform(double lo, double hi) {
  return lo * std::pow(hi / lo, Uniform());
}

}  // namespace synth
}  // namespace hddnet
