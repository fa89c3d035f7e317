#include "localization/evaluation.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <sstream>

#include "sfm/model_analyzer.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {

std::vector<PoseThreshold> BenchmarkThresholds() { return {{0.5, 2}, {1, 5}, {5, 10}}; }
std::vector<PoseThreshold> SceneScaledThresholds() {
  return {{0.005, 2}, {0.01, 5}, {0.05, 10}};
}

std::vector<PoseThreshold> ParseThresholds(const std::string& text, const std::string& what) {
  std::vector<PoseThreshold> out;
  for (const std::string& part : Split(text, ';')) {
    if (Trim(part).empty()) continue;
    const std::vector<double> v = ParseDoubleList(part, what);
    HDDNET_CHECK(v.size() == 2 && v[0] > 0 && v[1] > 0, what, ": expected positive pairs "
                 "'position,degrees' separated by ';' (e.g. 0.5,2;1,5;5,10), got '", text, "'");
    out.push_back({v[0], v[1]});
  }
  HDDNET_CHECK(!out.empty(), what, ": no thresholds in '", text, "'");
  return out;
}

QueryError ComputeQueryError(const CameraPose& estimated, const CameraPose& ground_truth) {
  QueryError e;
  e.position = (estimated.Center() - ground_truth.Center()).norm();
  e.rotation_deg = RotationAngleDeg(estimated.R * ground_truth.R.transpose());
  return e;
}

double MedianSceneDistance(const Reconstruction& model) {
  std::vector<double> per_image;
  for (const auto& [id, image] : model.images) {
    std::vector<double> d;
    const Eigen::Vector3d c = image.pose.Center();
    for (const point3D_t p : image.point3D_ids) {
      if (p == kInvalidPoint3DId) continue;
      const auto it = model.points3D.find(p);
      if (it != model.points3D.end()) d.push_back((it->second.xyz - c).norm());
    }
    if (!d.empty()) per_image.push_back(Median(d));
  }
  return Median(per_image);
}

LocalizationEvaluation EvaluateLocalization(const NamedPoses& estimated,
                                            const NamedPoses& ground_truth,
                                            const std::vector<PoseThreshold>& thresholds,
                                            double scene_distance,
                                            const std::vector<PoseThreshold>& scaled_thresholds) {
  HDDNET_CHECK(!ground_truth.empty(), "no query has a ground-truth pose");
  LocalizationEvaluation e;
  e.num_queries = static_cast<int>(ground_truth.size());
  e.scene_distance = scene_distance;
  e.thresholds = thresholds;
  if (scene_distance > 0) e.scaled_thresholds = scaled_thresholds;
  std::vector<double> positions, rotations;
  std::vector<int> within(thresholds.size(), 0), within_scaled(e.scaled_thresholds.size(), 0);
  for (const auto& [name, truth] : ground_truth) {
    const auto it = estimated.find(name);
    if (it == estimated.end()) {  // a failure, whatever the threshold
      positions.push_back(std::numeric_limits<double>::infinity());
      rotations.push_back(std::numeric_limits<double>::infinity());
      continue;
    }
    ++e.num_estimated;
    const QueryError q = ComputeQueryError(it->second, truth);
    e.errors[name] = q;
    positions.push_back(q.position);
    rotations.push_back(q.rotation_deg);
    for (size_t t = 0; t < thresholds.size(); ++t)
      within[t] += q.position <= thresholds[t].position && q.rotation_deg <= thresholds[t].rotation_deg;
    for (size_t t = 0; t < e.scaled_thresholds.size(); ++t)
      within_scaled[t] += q.position <= e.scaled_thresholds[t].position * scene_distance &&
                          q.rotation_deg <= e.scaled_thresholds[t].rotation_deg;
  }
  for (int w : within) e.percent_within.push_back(100.0 * w / e.num_queries);
  for (int w : within_scaled) e.percent_within_scaled.push_back(100.0 * w / e.num_queries);
  e.median_position_error = Median(positions);
  e.median_rotation_error_deg = Median(rotations);
  return e;
}

NamedPoses ReadNamedPoses(const std::string& path) {
  if (!std::filesystem::is_regular_file(path) || EndsWithCaseInsensitive(path, "images.txt"))
    return ReadGroundTruthPoses(path);
  NamedPoses poses;
  for (const auto& [name, pose] : ReadPoseFile(path)) poses[name] = pose;
  return poses;
}

namespace {
// JSON has no infinity: a failed median is null.
std::string JsonNumber(double v) {
  if (!std::isfinite(v)) return "null";
  std::ostringstream os;
  os.precision(10);
  os << v;
  return os.str();
}
std::string ThresholdsJson(const std::vector<PoseThreshold>& t, const std::vector<double>& pct) {
  std::string s = "[";
  for (size_t i = 0; i < t.size(); ++i) {
    s += (i ? ", " : "") + std::string("{\"position\": ") + JsonNumber(t[i].position) +
         ", \"rotation_deg\": " + JsonNumber(t[i].rotation_deg) +
         ", \"percent\": " + JsonNumber(pct[i]) + "}";
  }
  return s + "]";
}
}  // namespace

std::string LocalizationEvaluationToJson(const LocalizationEvaluation& e, int indent) {
  const std::string pad(indent, ' '), end(std::max(0, indent - 2), ' ');
  std::ostringstream os;
  os << "{\n"
     << pad << "\"num_queries\": " << e.num_queries << ",\n"
     << pad << "\"num_estimated\": " << e.num_estimated << ",\n"
     << pad << "\"scene_distance\": " << JsonNumber(e.scene_distance) << ",\n"
     << pad << "\"within\": " << ThresholdsJson(e.thresholds, e.percent_within) << ",\n"
     << pad << "\"within_scaled\": " << ThresholdsJson(e.scaled_thresholds, e.percent_within_scaled)
     << ",\n"
     << pad << "\"median_position_error\": " << JsonNumber(e.median_position_error) << ",\n"
     << pad << "\"median_rotation_error_deg\": " << JsonNumber(e.median_rotation_error_deg) << ",\n"
     << pad << "\"per_query\": {";
  bool first = true;
  for (const auto& [name, q] : e.errors) {
    os << (first ? "\n" : ",\n") << pad << "  " << JsonString(name) << ": {\"position\": "
       << JsonNumber(q.position) << ", \"rotation_deg\": " << JsonNumber(q.rotation_deg) << "}";
    first = false;
  }
  os << (first ? "" : "\n" + pad) << "}\n" << end << "}";
  return os.str();
}

}  // namespace hddnet
