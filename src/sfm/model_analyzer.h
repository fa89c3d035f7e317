#pragma once
// Statistics of a COLMAP sparse model as `colmap model_analyzer` prints them (the ETH
// local-feature benchmark's columns), parsed into a struct and written as JSON.
#include <cstdint>
#include <string>

namespace hddnet {

struct ModelStatistics {
  std::string path;  // the model folder
  int cameras = 0;
  int images = 0;
  int registered_images = 0;
  int64_t points = 0;
  int64_t observations = 0;
  double mean_track_length = 0;
  double mean_observations_per_image = 0;
  double mean_reprojection_error = 0;  // pixels
};

// Parses model_analyzer's output (COLMAP 3.8, src/exe/model.cc: "Registered images: 10",
// "Points: 3329", ..., "Mean reprojection error: 0.294290px"), also with glog prefixes.
// Throws Error naming the missing line when one of the fields is absent.
ModelStatistics ParseModelAnalyzerOutput(const std::string& text);

// Runs `colmap model_analyzer --path model_path` (output to log_path) and parses it.
ModelStatistics AnalyzeModel(const std::string& colmap_executable, const std::string& model_path,
                             const std::string& log_path);

// One JSON object; `indent` spaces before each member.
std::string ModelStatisticsToJson(const ModelStatistics& s, int indent = 2);

// JSON string literal with escapes.
std::string JsonString(const std::string& s);

}  // namespace hddnet
