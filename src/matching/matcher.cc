#include "matching/matcher.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <thread>

#include "util/error.h"

namespace hddnet {
namespace {

// Best and second-best dot product of one descriptor against the other image.
// The comparison (dot, -index) is a total order, so the result does not depend
// on how the work is split into blocks or threads.
struct Nearest {
  float best_dot = -std::numeric_limits<float>::infinity();
  float second_dot = -std::numeric_limits<float>::infinity();
  int64_t best = -1;
};

// Rows are visited in increasing index, so a tie never replaces the earlier index.
inline void Update(Nearest* n, float dot, int64_t index) {
  if (dot > n->best_dot) {
    n->second_dot = n->best_dot;
    n->best_dot = dot;
    n->best = index;
  } else if (dot > n->second_dot) {
    n->second_dot = dot;
  }
}

// Merges partial column results; only the best is needed for the cross check.
inline void MergeBest(Nearest* into, const Nearest& other) {
  if (other.best < 0) return;
  if (into->best < 0 || other.best_dot > into->best_dot ||
      (other.best_dot == into->best_dot && other.best < into->best)) {
    into->best_dot = other.best_dot;
    into->best = other.best;
  }
}

int NumThreads(int requested, int64_t num_blocks) {
  int n = requested;
  if (n <= 0) n = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  return static_cast<int>(std::max<int64_t>(1, std::min<int64_t>(n, num_blocks)));
}

}  // namespace

void MatchingOptions::Check() const {
  HDDNET_CHECK(max_ratio > 0 && max_ratio <= 1, "MatchingOptions.max_ratio must be in (0, 1], got ",
               max_ratio);
  HDDNET_CHECK(!std::isnan(max_distance),
               "MatchingOptions.max_distance must be a number (negative = off)");
  HDDNET_CHECK(num_threads == -1 || num_threads >= 1,
               "MatchingOptions.num_threads must be -1 (all cores) or >= 1, got ", num_threads);
  HDDNET_CHECK(block_size >= 1, "MatchingOptions.block_size must be >= 1, got ", block_size);
}

double DescriptorDistance(double dot) { return std::sqrt(std::max(0.0, 2.0 - 2.0 * dot)); }

std::vector<std::pair<uint32_t, uint32_t>> MatchDescriptors(const FeatureDescriptors& d1,
                                                            const FeatureDescriptors& d2,
                                                            const MatchingOptions& options) {
  options.Check();
  std::vector<std::pair<uint32_t, uint32_t>> matches;
  if (d1.rows() == 0 || d2.rows() == 0) return matches;
  HDDNET_CHECK(d1.cols() == d2.cols(), "MatchDescriptors: descriptor dimensions differ (", d1.cols(),
               " in image 1, ", d2.cols(), " in image 2)");
  HDDNET_CHECK(d1.cols() > 0, "MatchDescriptors: descriptors have zero dimensions");
  constexpr int64_t kMaxRows = std::numeric_limits<uint32_t>::max();
  HDDNET_CHECK(d1.rows() < kMaxRows && d2.rows() < kMaxRows,
               "MatchDescriptors: too many descriptors for 32-bit indices");

  const int64_t n1 = d1.rows(), n2 = d2.rows();
  const int64_t block = options.block_size;
  const int64_t num_row_blocks = (n1 + block - 1) / block;
  const int num_threads = NumThreads(options.num_threads, num_row_blocks);

  std::vector<Nearest> rows(n1);
  // Column results per thread (merged afterwards): each thread owns its row blocks.
  std::vector<std::vector<Nearest>> cols(num_threads);
  std::atomic<int64_t> next_block{0};

  auto worker = [&](int thread_index) {
    std::vector<Nearest>& my_cols = cols[thread_index];
    if (options.cross_check) my_cols.assign(n2, Nearest());
    Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> dots;
    for (int64_t b = next_block++; b < num_row_blocks; b = next_block++) {
      const int64_t r0 = b * block;
      const int64_t nr = std::min(block, n1 - r0);
      for (int64_t c0 = 0; c0 < n2; c0 += block) {
        const int64_t nc = std::min(block, n2 - c0);
        dots.noalias() = d1.middleRows(r0, nr) * d2.middleRows(c0, nc).transpose();
        for (int64_t r = 0; r < nr; ++r) {
          Nearest& row = rows[r0 + r];
          const float* dot_row = dots.row(r).data();
          for (int64_t c = 0; c < nc; ++c) {
            Update(&row, dot_row[c], c0 + c);
            if (options.cross_check) {
              Nearest& col = my_cols[c0 + c];
              if (dot_row[c] > col.best_dot) {  // rows ascend: ties keep the smaller row
                col.best_dot = dot_row[c];
                col.best = r0 + r;
              }
            }
          }
        }
      }
    }
  };
  if (num_threads == 1) {
    worker(0);
  } else {
    std::vector<std::thread> threads;
    for (int t = 0; t < num_threads; ++t) threads.emplace_back(worker, t);
    for (auto& t : threads) t.join();
  }

  std::vector<Nearest> col_best;
  if (options.cross_check) {
    col_best.assign(n2, Nearest());
    for (const auto& partial : cols) {
      for (int64_t j = 0; j < n2; ++j) MergeBest(&col_best[j], partial[j]);
    }
  }

  const bool use_ratio = options.max_ratio < 1.0;
  const bool use_max_distance = options.max_distance >= 0;
  for (int64_t i = 0; i < n1; ++i) {
    const Nearest& n = rows[i];
    if (n.best < 0) continue;
    const double best_dist = DescriptorDistance(n.best_dot);
    if (use_max_distance && best_dist > options.max_distance) continue;
    // Without a second candidate (n2 == 1) the ratio test has nothing to compare.
    if (use_ratio && n2 > 1 &&
        best_dist >= options.max_ratio * DescriptorDistance(n.second_dot)) {
      continue;
    }
    if (options.cross_check && col_best[n.best].best != i) continue;
    matches.emplace_back(static_cast<uint32_t>(i), static_cast<uint32_t>(n.best));
  }
  return matches;
}

}  // namespace hddnet
