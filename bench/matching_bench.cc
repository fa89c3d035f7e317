// Matching speed: pairs per second of MatchDescriptors (mutual NN + ratio test, fused SIMD
// product and reductions, src/matching/matcher.cc) for 2048 and 8000 descriptors of 128 and
// 256 dimensions, and the fraction of the machine's single-precision FMA peak it reaches
// (2 N^2 D flops per pair for the product; the argmax passes are not counted).
//
//   hddnet_matching_bench [--peak_gflops_1 230.6] [--peak_gflops_all 456] [--seconds 2]
//                         [--block_size 256] [--simd auto|avx512|avx2|generic]
//
// Peaks default to the measured values of ../shared/docs/perf-anchors.md (AMD EPYC Zen 5,
// AVX-512, 1 and 2 cores); pass your machine's. --block_size and --simd override
// MatchingOptions::block_size and the SIMD kernel (default: the widest this CPU runs).
#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <random>
#include <string>
#include <thread>

#include "matching/matcher.h"
#include "util/timer.h"

namespace {
hddnet::FeatureDescriptors RandomUnit(int n, int dim, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g;
  hddnet::FeatureDescriptors d(n, dim);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < dim; ++j) d(i, j) = g(rng);
    d.row(i).normalize();
  }
  return d;
}
}  // namespace

int main(int argc, char** argv) {
  double peak1 = 230.6, peak_all = 456, seconds = 2;
  int block_size = hddnet::MatchingOptions().block_size;
  hddnet::MatcherSimd simd = hddnet::BestMatcherSimd();
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--peak_gflops_1") peak1 = std::atof(argv[i + 1]);
    else if (a == "--peak_gflops_all") peak_all = std::atof(argv[i + 1]);
    else if (a == "--seconds") seconds = std::atof(argv[i + 1]);
    else if (a == "--block_size") block_size = std::atoi(argv[i + 1]);
    else if (a == "--simd") {
      const std::string v = argv[i + 1];
      bool found = false;
      for (auto k : {hddnet::MatcherSimd::kGeneric, hddnet::MatcherSimd::kAvx2,
                     hddnet::MatcherSimd::kAvx512}) {
        if (v == hddnet::MatcherSimdName(k)) simd = k, found = true;
      }
      if (!found && v != "auto") {
        std::cerr << "unknown --simd " << v << " (auto, avx512, avx2, generic)\n";
        return 2;
      }
    } else {
      std::cerr << "unknown option " << a << "\n";
      return 2;
    }
  }
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  if (!hddnet::MatcherSimdSupported(simd)) {
    std::cerr << "this CPU cannot run the " << hddnet::MatcherSimdName(simd) << " kernel\n";
    return 2;
  }
  std::cout << "kernel " << hddnet::MatcherSimdName(simd) << ", block_size " << block_size
            << "\n\n";
  std::cout << "| descriptors | dim | threads | ms/pair (best) | pairs/s | GFLOP/s | % of FMA peak | matches |\n"
            << "|---|---|---|---|---|---|---|---|\n";
  for (int n : {2048, 8000}) {
    for (int dim : {128, 256}) {
      const auto d1 = RandomUnit(n, dim, 1), d2 = RandomUnit(n, dim, 2);
      // Image 2 = noisy image 1 for half the rows, so that there are matches to keep.
      hddnet::FeatureDescriptors d2m = d2;
      for (int i = 0; i < n / 2; ++i) d2m.row(i) = (d1.row(i) + 0.3f * d2.row(i)).normalized();
      for (int threads : {1, cores}) {
        if (threads == 1 && cores == 1 && threads != cores) continue;
        hddnet::MatchingOptions o;
        o.num_threads = threads;
        o.block_size = block_size;
        size_t num_matches = hddnet::MatchDescriptors(d1, d2m, o, simd).size();  // warm-up
        double best = 1e30;
        hddnet::Timer total;
        int runs = 0;
        while (runs < 3 || total.ElapsedSeconds() < seconds) {
          hddnet::Timer t;
          num_matches = hddnet::MatchDescriptors(d1, d2m, o, simd).size();
          best = std::min(best, t.ElapsedSeconds());
          if (++runs >= 50) break;
        }
        const double gflops = 2.0 * n * n * dim / best / 1e9;
        const double peak = threads == 1 ? peak1 : peak_all;
        std::cout << "| " << n << " | " << dim << " | " << threads << " | " << best * 1e3 << " | "
                  << 1.0 / best << " | " << gflops << " | " << 100 * gflops / peak << " | "
                  << num_matches << " |\n";
        if (cores == 1) break;
      }
    }
  }
  return 0;
}
