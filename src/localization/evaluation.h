#pragma once
// Localisation accuracy as the long-term visual localisation benchmark reports it: per
// query the position error (ground-truth units, metres for Aachen and Strecha) and the
// rotation error (degrees), the percentage of queries within (0.5 m, 2 deg), (1 m, 5 deg)
// and (5 m, 10 deg) -- and, for small scenes where metres mean nothing, within the same
// kind of thresholds scaled to the scene (fractions of the median camera-to-scene
// distance of the reference model). A query without an estimate counts as a failure.
#include <map>
#include <string>
#include <vector>

#include "geometry/alignment.h"
#include "localization/reconstruction.h"

namespace hddnet {

struct PoseThreshold {
  double position = 0;  // ground-truth units (or a fraction of the scene distance)
  double rotation_deg = 0;
};
// The paper's (Table 4) thresholds: (0.5 m, 2 deg), (1 m, 5 deg), (5 m, 10 deg).
std::vector<PoseThreshold> BenchmarkThresholds();
// Scaled ones: (0.5 %, 2 deg), (1 %, 5 deg), (5 %, 10 deg) of the scene distance.
std::vector<PoseThreshold> SceneScaledThresholds();
// Parses "0.5,2;1,5;5,10". Throws Error naming `what` on bad input.
std::vector<PoseThreshold> ParseThresholds(const std::string& text, const std::string& what);

struct QueryError {
  double position = 0;      // |c_est - c_gt|
  double rotation_deg = 0;  // angle of R_est R_gt^T
};
// Errors of one pose against the truth.
QueryError ComputeQueryError(const CameraPose& estimated, const CameraPose& ground_truth);

// Median over the model's images of the median distance from the camera centre to the 3D
// points it observes: the scene's scale for SceneScaledThresholds. 0 without points.
double MedianSceneDistance(const Reconstruction& model);

struct LocalizationEvaluation {
  int num_queries = 0;    // queries with ground truth
  int num_estimated = 0;  // of those, with an estimated pose
  double scene_distance = 0;
  std::vector<PoseThreshold> thresholds, scaled_thresholds;
  std::vector<double> percent_within, percent_within_scaled;  // per threshold, 0..100
  double median_position_error = 0, median_rotation_error_deg = 0;  // over num_queries
  std::map<std::string, QueryError> errors;  // per query with an estimate
};

// Evaluates `estimated` (e.g. a pose file) on every query of `ground_truth`; estimated
// images without ground truth are ignored. scene_distance <= 0 leaves the scaled
// percentages empty. Throws Error when ground_truth is empty.
LocalizationEvaluation EvaluateLocalization(const NamedPoses& estimated,
                                            const NamedPoses& ground_truth,
                                            const std::vector<PoseThreshold>& thresholds,
                                            double scene_distance,
                                            const std::vector<PoseThreshold>& scaled_thresholds);

// Poses by image name from `path`: a pose file (`name qw qx qy qz tx ty tz`, the
// localiser's output and the benchmark's format), or anything ReadGroundTruthPoses reads (a
// COLMAP images.txt or text model folder, a folder of Strecha *.camera files).
NamedPoses ReadNamedPoses(const std::string& path);

// One JSON object with the summary and the per-query errors.
std::string LocalizationEvaluationToJson(const LocalizationEvaluation& e, int indent = 2);

}  // namespace hddnet
