// hddnet_colmap exhaustive_matcher / matches_importer / sequential_matcher /
// retrieval_matcher: match HDD-Net descriptors into COLMAP's `matches` table and let COLMAP
// verify them (two_view_geometries), ready for `colmap mapper`.
#include <atomic>
#include <csignal>
#include <functional>
#include <iostream>

#include "colmap_plugin/commands.h"
#include "colmap_plugin/option_manager.h"
#include "controllers/feature_matching.h"
#include "util/error.h"

namespace hddnet {

namespace {
std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop = true; }

void AddMatchingOptions(OptionManager* opts, FeatureMatchingOptions* o) {
  auto& m = o->matching;
  auto& v = o->verification;
  opts->AddRequired("database_path", &o->database_path, "COLMAP database with HDD-Net features");
  opts->AddBool("HDDNetMatching.cross_check", &m.cross_check, "mutual nearest neighbours only");
  opts->Add("HDDNetMatching.max_ratio", &m.max_ratio,
            "Lowe ratio, first image to second (1: off)");
  opts->Add("HDDNetMatching.max_distance", &m.max_distance,
            "maximum Euclidean distance of the L2-normalised descriptors (negative: off)");
  opts->Add("HDDNetMatching.min_num_matches", &o->min_num_matches,
            "pairs with fewer matches get an empty matches row");
  opts->Add("HDDNetMatching.num_threads", &m.num_threads, "threads (-1: all cores)");
  opts->Add("HDDNetMatching.verification_num_threads", &v.num_threads,
            "threads of COLMAP's verifier (-1: all cores; 1 makes RANSAC repeatable)");
  opts->Add("HDDNetMatching.block_size", &o->block_size,
            "pairs per database transaction (and images per exhaustive block)");
  opts->Add("HDDNetMatching.max_error", &v.max_error, "verification: max epipolar error (px)");
  opts->Add("HDDNetMatching.confidence", &v.confidence, "verification: RANSAC confidence");
  opts->Add("HDDNetMatching.max_num_trials", &v.max_num_trials, "verification: RANSAC trials");
  opts->Add("HDDNetMatching.min_inlier_ratio", &v.min_inlier_ratio,
            "verification: minimum inlier ratio");
  opts->Add("HDDNetMatching.min_num_inliers", &v.min_num_inliers,
            "verification: minimum inliers of a verified pair");
  opts->Add("HDDNetMatching.random_seed", &v.random_seed,
            "verification: COLMAP's RANSAC seed (other seeds sample RANSAC's spread)");
  opts->AddBool("skip_geometric_verification", &o->skip_geometric_verification,
                "only write raw matches (no colmap matches_importer)");
  opts->AddBool("wait_for_lock", &o->wait_for_lock,
                "another run writing the database: wait for it (1) or refuse (0)");
  opts->Add("shard", &o->shard,
            "K/N: only part K (0-based) of N of the pairs, by a hash of the two names (run "
            "each part on its own copy of the database; join them with database_merger)");
  opts->Add("colmap_executable", &v.colmap_executable,
            "colmap executable (default: $HDDNET_COLMAP_EXECUTABLE, else colmap on PATH)");
  opts->Add("verification_path", &v.work_path,
            "folder for the verifier's pair list and log (default: <database>.hddnet_verification)");
}

int Finish(const std::function<FeatureMatchingSummary()>& run) {
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  try {
    const FeatureMatchingSummary s = run();
    std::cout << "Done: " << s.num_pairs << " pairs, " << s.num_matched << " matched ("
              << s.num_matches << " matches), " << s.num_too_few << " with too few matches, "
              << s.num_already_done << " already done\n";
    if (s.verified)
      std::cout << "Verified: " << s.num_inlier_pairs << " inlier pairs, " << s.num_inlier_matches
                << " inlier matches\n";
    for (const auto& n : s.missing_names)
      std::cerr << "MISSING: image '" << n << "' is not in the database\n";
    if (s.interrupted) {
      std::cerr << "Interrupted: finished blocks are in the database; rerun to resume\n";
      return 130;
    }
    return s.Complete() ? 0 : 1;
  } catch (const std::exception& ex) {
    std::cerr << "ERROR: " << ex.what() << "\n";
    return 1;
  }
}
}  // namespace

int RunExhaustiveMatcher(int argc, char** argv) {
  FeatureMatchingOptions o;
  OptionManager opts("exhaustive_matcher");
  AddMatchingOptions(&opts, &o);
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  return Finish([&] { return RunExhaustiveMatching(o, std::cout, &g_stop); });
}

int RunMatchesImporter(int argc, char** argv) {
  FeatureMatchingOptions o;
  std::string list_path;
  OptionManager opts("matches_importer");
  AddMatchingOptions(&opts, &o);
  opts.AddRequired("match_list_path", &list_path, "file of lines 'name1 name2'");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  return Finish([&] { return RunListMatching(o, list_path, std::cout, &g_stop); });
}

int RunSequentialMatcher(int argc, char** argv) {
  FeatureMatchingOptions o;
  SequentialPairingOptions s;
  OptionManager opts("sequential_matcher");
  AddMatchingOptions(&opts, &o);
  opts.Add("SequentialMatching.overlap", &s.overlap, "match each image with the next N (name order)");
  opts.AddBool("SequentialMatching.quadratic_overlap", &s.quadratic_overlap,
               "also with the images 2^k further on");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  return Finish([&] { return RunSequentialMatching(o, s, std::cout, &g_stop); });
}

int RunRetrievalMatcher(int argc, char** argv) {
  FeatureMatchingOptions o;
  RetrievalOptions r;
  OptionManager opts("retrieval_matcher");
  AddMatchingOptions(&opts, &o);
  opts.AddRetrievalOptions(&r);
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  return Finish([&] { return RunRetrievalMatching(o, r, std::cout, &g_stop); });
}

}  // namespace hddnet
