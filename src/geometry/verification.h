#pragma once
// Geometric verification of the raw matches in a COLMAP database by COLMAP itself:
// `colmap matches_importer --match_type pairs --SiftMatching.use_gpu 0` on the pairs that
// have a `matches` row fills `two_view_geometries` exactly as COLMAP's matchers do (E when
// both cameras have a focal prior, else F, H with the planar/panoramic checks; inliers at
// max_error px). It never reads descriptors for pairs that already have a matches row.
#include <string>
#include <utility>
#include <vector>

namespace hddnet {

// COLMAP 3.8's SiftMatching defaults for the verifier.
struct VerificationOptions {
  std::string colmap_executable;  // "" = ColmapExecutable()
  double max_error = 4;           // pixels
  double confidence = 0.999;
  int max_num_trials = 10000;
  double min_inlier_ratio = 0.25;
  int min_num_inliers = 15;
  int num_threads = -1;  // -1 = all cores
  // COLMAP's --random_seed for RANSAC (its default is 0). With one thread a seed repeats
  // the result exactly; other seeds sample RANSAC's spread on the same matches.
  int random_seed = 0;
  // Folder for the pair list and COLMAP's log; "" = <database>.hddnet_verification/.
  std::string work_path;
  void Check() const;  // throws Error naming the bad option
};

// Runs the verifier on `name_pairs` (image names as in the database). Pairs that already
// have a two_view_geometries row and a matches row are skipped by COLMAP itself. Throws
// Error with the failed command and the end of its log.
void VerifyWithColmap(const std::string& database_path,
                      const std::vector<std::pair<std::string, std::string>>& name_pairs,
                      const VerificationOptions& options);

// Where VerifyWithColmap writes its log for this database and options.
std::string VerificationLogPath(const std::string& database_path,
                                const VerificationOptions& options);

}  // namespace hddnet
