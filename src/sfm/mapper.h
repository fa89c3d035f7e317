#pragma once
// Drives `colmap mapper` and picks the model with the most registered images.
#include <string>
#include <vector>

#include "sfm/model_analyzer.h"

namespace hddnet {

struct MapperOptions {
  std::string database_path;
  std::string image_path;
  std::string output_path;  // created when missing; models go to output_path/0, 1, ...
  std::string colmap_executable;  // "" = ColmapExecutable()
  int num_threads = -1;           // --Mapper.num_threads (-1 = all cores)
  // COLMAP's --random_seed (default 0) for the mapper's own draws. On Herz-Jesu seeds 0
  // and 1 gave the same model: the spread between runs comes from the verifier's RANSAC
  // (VerificationOptions::random_seed).
  int random_seed = 0;
  // Passed through verbatim, e.g. {"--Mapper.ba_refine_focal_length", "0"}.
  std::vector<std::string> extra_args;
  // COLMAP's output; "" = output_path/mapper.log.
  std::string log_path;
  void Check() const;  // throws Error naming the bad option
};

// COLMAP's mapper prints this when no pair of the images left can start a model (also after
// its own two relaxations: init_min_num_inliers, then init_min_tri_angle, halved).
inline constexpr const char* kNoInitialPairMessage = "No good initial image pair found";

struct MapperResult {
  std::vector<ModelStatistics> models;  // every model written, in folder order
  int best = -1;                        // index into models (most registered images)
  // COLMAP's last search for an initial pair (after its last relaxation) ended with
  // kNoInitialPairMessage: the images outside every model had no pair to start one.
  bool no_initial_pair = false;
  const ModelStatistics* Best() const { return best >= 0 ? &models[best] : nullptr; }
};

// Runs the mapper into a fresh output folder (existing numbered model folders are an
// error: COLMAP would mix them with the new ones) and analyses every model it wrote.
// Throws Error with the failed command when COLMAP fails or writes no model; when it wrote
// none for want of an initial pair, the message says so and names the options that relax it.
MapperResult RunMapper(const MapperOptions& options);

}  // namespace hddnet
