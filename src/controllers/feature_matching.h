#pragma once
// The matcher pipelines behind exhaustive_matcher, matches_importer, sequential_matcher and
// retrieval_matcher: choose pairs, match HDD-Net descriptors (mutual NN + ratio, blocked
// GEMM), write `matches` in per-block transactions, then let COLMAP verify them.
//
// Every processed pair gets a matches row, empty when it has fewer than min_num_matches
// matches, so that COLMAP's verifier never falls back to matching descriptors itself.
// Pairs that already have a matches row are skipped (reruns resume).
#include <atomic>
#include <iosfwd>
#include <string>
#include <vector>

#include "geometry/verification.h"
#include "matching/matcher.h"
#include "pairing/pairing.h"

namespace hddnet {

struct FeatureMatchingOptions {
  std::string database_path;
  MatchingOptions matching;   // cross_check, max_ratio, max_distance, num_threads
  int min_num_matches = 15;   // fewer: an empty matches row
  int block_size = 50;        // pairs per database transaction (and images per exhaustive block)
  int cache_size = 200;       // images whose descriptors are kept in memory
  bool skip_geometric_verification = false;
  // Another run writing the database (DatabaseWriteLock): wait for it, or refuse.
  bool wait_for_lock = true;
  // "K/N": only this part of the pairs (util/shard.h; a pair by its two names), e.g. each
  // machine on its own copy of the features database, joined by database_merger; "" = all.
  std::string shard;
  VerificationOptions verification;
  void Check() const;  // throws Error naming the bad option
};

struct FeatureMatchingSummary {
  int num_pairs = 0;          // requested (after deduplication)
  int num_matched = 0;        // written by this run with >= min_num_matches
  int num_too_few = 0;        // written by this run as empty rows
  int num_already_done = 0;   // had a matches row already
  int64_t num_matches = 0;    // written by this run
  std::vector<std::string> missing_names;  // names from a list that are not in the database
  int num_duplicate_pairs = 0, num_self_pairs = 0;
  bool verified = false;      // COLMAP's verifier ran
  int num_inlier_pairs = 0;   // two_view_geometries rows with >= min_num_inliers (all pairs asked)
  int64_t num_inlier_matches = 0;
  bool interrupted = false;
  bool Complete() const { return !interrupted && missing_names.empty(); }
};

// Matches `pairs` (image ids of the database). Throws Error for problems of the whole run
// (options, database, images without HDD-Net descriptors, differing dimensions).
FeatureMatchingSummary MatchImagePairs(const FeatureMatchingOptions& options,
                                       const std::vector<ImagePair>& pairs, std::ostream& log,
                                       const std::atomic<bool>* stop = nullptr);

// All pairs of the database's images (name order), in blocks of options.block_size images.
FeatureMatchingSummary RunExhaustiveMatching(const FeatureMatchingOptions& options,
                                             std::ostream& log,
                                             const std::atomic<bool>* stop = nullptr);
// Pairs from a list file ("name1 name2" lines). Names missing from the database are
// reported by name in the summary (and the log); the other pairs are still matched.
FeatureMatchingSummary RunListMatching(const FeatureMatchingOptions& options,
                                       const std::string& match_list_path, std::ostream& log,
                                       const std::atomic<bool>* stop = nullptr);
FeatureMatchingSummary RunSequentialMatching(const FeatureMatchingOptions& options,
                                             const SequentialPairingOptions& sequential,
                                             std::ostream& log,
                                             const std::atomic<bool>* stop = nullptr);
// Top-k images by VLAD of the HDD-Net descriptors (codebook learnt on this database).
FeatureMatchingSummary RunRetrievalMatching(const FeatureMatchingOptions& options,
                                            const RetrievalOptions& retrieval, std::ostream& log,
                                            const std::atomic<bool>* stop = nullptr);

}  // namespace hddnet
