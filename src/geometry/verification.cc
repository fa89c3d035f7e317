#include "geometry/verification.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "sfm/colmap_runner.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {

namespace fs = std::filesystem;

void VerificationOptions::Check() const {
  HDDNET_CHECK(max_error > 0, "HDDNetMatching.max_error must be > 0, got ", max_error);
  HDDNET_CHECK(confidence > 0 && confidence < 1, "HDDNetMatching.confidence must be in (0, 1), got ",
               confidence);
  HDDNET_CHECK(max_num_trials >= 1, "HDDNetMatching.max_num_trials must be >= 1, got ",
               max_num_trials);
  HDDNET_CHECK(min_inlier_ratio >= 0 && min_inlier_ratio <= 1,
               "HDDNetMatching.min_inlier_ratio must be in [0, 1], got ", min_inlier_ratio);
  HDDNET_CHECK(min_num_inliers >= 1, "HDDNetMatching.min_num_inliers must be >= 1, got ",
               min_num_inliers);
  HDDNET_CHECK(num_threads == -1 || num_threads >= 1,
               "HDDNetMatching.num_threads must be -1 (all cores) or >= 1, got ", num_threads);
  HDDNET_CHECK(random_seed >= 0, "HDDNetMatching.random_seed must be >= 0, got ", random_seed);
}

namespace {
std::string WorkPath(const std::string& database_path, const VerificationOptions& options) {
  return options.work_path.empty() ? database_path + ".hddnet_verification" : options.work_path;
}
std::string Num(double v) {
  std::ostringstream o;
  o.precision(10);
  o << v;
  return o.str();
}
}  // namespace

std::string VerificationLogPath(const std::string& database_path,
                                const VerificationOptions& options) {
  return (fs::path(WorkPath(database_path, options)) / "matches_importer.log").string();
}

void VerifyWithColmap(const std::string& database_path,
                      const std::vector<std::pair<std::string, std::string>>& name_pairs,
                      const VerificationOptions& options) {
  options.Check();
  HDDNET_CHECK(fs::is_regular_file(database_path), "database ", database_path, " does not exist");
  if (name_pairs.empty()) return;
  for (const auto& p : name_pairs) {
    // COLMAP's pair list is whitespace-separated: such names cannot be passed to it.
    HDDNET_CHECK(p.first.find_first_of(" \t\n") == std::string::npos &&
                     p.second.find_first_of(" \t\n") == std::string::npos,
                 "image name with whitespace cannot be verified by colmap matches_importer: '",
                 p.first.find_first_of(" \t\n") != std::string::npos ? p.first : p.second, "'");
  }
  const std::string work = WorkPath(database_path, options);
  std::error_code ec;
  fs::create_directories(work, ec);
  HDDNET_CHECK(!ec, "cannot create ", work, ": ", ec.message());
  std::string list;
  for (const auto& p : name_pairs) list += p.first + " " + p.second + "\n";
  const std::string list_path = (fs::path(work) / "pairs.txt").string();
  WriteFileAtomic(list_path, list);
  const int threads = ResolveNumThreads(options.num_threads);
  RunColmap(ColmapExecutable(options.colmap_executable),
            {"matches_importer", "--database_path", database_path, "--match_list_path", list_path,
             "--match_type", "pairs", "--SiftMatching.use_gpu", "0",
             "--SiftMatching.num_threads", std::to_string(threads), "--SiftMatching.max_error",
             Num(options.max_error), "--SiftMatching.confidence", Num(options.confidence),
             "--SiftMatching.max_num_trials", std::to_string(options.max_num_trials),
             "--SiftMatching.min_inlier_ratio", Num(options.min_inlier_ratio),
             "--SiftMatching.min_num_inliers", std::to_string(options.min_num_inliers),
             "--random_seed", std::to_string(options.random_seed)},
            VerificationLogPath(database_path, options));
}

}  // namespace hddnet
