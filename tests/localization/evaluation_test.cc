#include "localization/evaluation.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <string>

#include "test_scene.h"

namespace hddnet {
namespace {

using test::ErrorText;

// A pose with rotation R (world-to-camera) about an axis and centre c; an identity
// rotation and t = -c keep the centre exact.
CameraPose Pose(double angle_deg, const Eigen::Vector3d& axis, const Eigen::Vector3d& c) {
  CameraPose p;
  p.R = Eigen::AngleAxisd(test::Rad(angle_deg), axis.normalized()).toRotationMatrix();
  p.t = -p.R * c;
  return p;
}
CameraPose Translated(const Eigen::Vector3d& c) {
  CameraPose p;
  p.t = -c;  // R = I: Center() = -t exactly
  return p;
}
CameraPose Rotated(double angle_deg) {
  CameraPose p;
  p.R = Eigen::AngleAxisd(test::Rad(angle_deg), Eigen::Vector3d(1, 2, 3).normalized())
            .toRotationMatrix();
  return p;  // t = 0: centre exactly 0
}

TEST(ComputeQueryErrorTest, KnownRotationAndCentreOffset) {
  const Eigen::Vector3d axis(0.3, -1, 0.5);
  const CameraPose truth = Pose(37, Eigen::Vector3d(1, 1, 0), Eigen::Vector3d(2, -1, 5));
  CameraPose estimated;
  estimated.R = Eigen::AngleAxisd(test::Rad(10), axis.normalized()).toRotationMatrix() * truth.R;
  estimated.t = -estimated.R * (truth.Center() + Eigen::Vector3d(0.3, -0.4, 1.2));  // |.| = 1.3
  const QueryError e = ComputeQueryError(estimated, truth);
  EXPECT_NEAR(e.position, 1.3, 1e-12);
  EXPECT_NEAR(e.rotation_deg, 10, 1e-9);

  const QueryError same = ComputeQueryError(truth, truth);
  EXPECT_NEAR(same.position, 0, 1e-12);
  EXPECT_NEAR(same.rotation_deg, 0, 1e-9);

  // Symmetric, and a tiny angle is kept accurately.
  const QueryError back = ComputeQueryError(truth, estimated);
  EXPECT_NEAR(back.position, 1.3, 1e-12);
  EXPECT_NEAR(back.rotation_deg, 10, 1e-9);
  CameraPose tiny = truth;
  tiny.R = Eigen::AngleAxisd(test::Rad(1e-4), Eigen::Vector3d::UnitZ()).toRotationMatrix() * truth.R;
  EXPECT_NEAR(ComputeQueryError(tiny, truth).rotation_deg, 1e-4, 1e-10);
}

TEST(ComputeQueryErrorTest, RotationErrorIsAtMost180Degrees) {
  const CameraPose truth;
  EXPECT_NEAR(ComputeQueryError(Rotated(170), truth).rotation_deg, 170, 1e-8);
  EXPECT_NEAR(ComputeQueryError(Rotated(190), truth).rotation_deg, 170, 1e-8);
  EXPECT_NEAR(ComputeQueryError(Rotated(-30), truth).rotation_deg, 30, 1e-9);
}

TEST(ThresholdsTest, DefaultsAreThePapers) {
  const auto b = BenchmarkThresholds();
  ASSERT_EQ(b.size(), 3u);
  EXPECT_EQ(b[0].position, 0.5);
  EXPECT_EQ(b[0].rotation_deg, 2);
  EXPECT_EQ(b[1].position, 1);
  EXPECT_EQ(b[1].rotation_deg, 5);
  EXPECT_EQ(b[2].position, 5);
  EXPECT_EQ(b[2].rotation_deg, 10);
  const auto s = SceneScaledThresholds();
  ASSERT_EQ(s.size(), 3u);
  EXPECT_DOUBLE_EQ(s[0].position, 0.005);
  EXPECT_EQ(s[0].rotation_deg, 2);
  EXPECT_DOUBLE_EQ(s[1].position, 0.01);
  EXPECT_EQ(s[1].rotation_deg, 5);
  EXPECT_DOUBLE_EQ(s[2].position, 0.05);
  EXPECT_EQ(s[2].rotation_deg, 10);
}

TEST(ThresholdsTest, ParseGoodInput) {
  auto t = ParseThresholds("0.5,2;1,5;5,10", "--thresholds");
  ASSERT_EQ(t.size(), 3u);
  EXPECT_EQ(t[0].position, 0.5);
  EXPECT_EQ(t[0].rotation_deg, 2);
  EXPECT_EQ(t[2].position, 5);
  EXPECT_EQ(t[2].rotation_deg, 10);
  t = ParseThresholds(" 0.25 , 1 ; ", "x");  // spaces, a trailing ';'
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].position, 0.25);
  EXPECT_EQ(t[0].rotation_deg, 1);
  t = ParseThresholds("1e-2,0.5", "x");
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].position, 0.01);
}

TEST(ThresholdsTest, ParseBadInputNamesWhat) {
  for (const std::string bad : {"", ";", "0.5", "0.5,2,3", "-1,2", "0,2", "1,0", "a,b", "0.5,2;1",
                                "1;2", "0.5 2"}) {
    SCOPED_TRACE("'" + bad + "'");
    const std::string e = ErrorText([&] { ParseThresholds(bad, "--Evaluation.thresholds"); });
    EXPECT_NE(e.find("--Evaluation.thresholds"), std::string::npos) << e;
  }
}

// Hand-made errors at and around each of the benchmark's thresholds (0.5 m, 2 deg),
// (1 m, 5 deg), (5 m, 10 deg); ground truth at the origin with R = I.
TEST(EvaluateLocalizationTest, PercentagesAtAndAroundThresholds) {
  NamedPoses truth, estimated;
  struct Case {
    std::string name;
    CameraPose estimate;
    bool within[3];
  };
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX(), y = Eigen::Vector3d::UnitY();
  const std::vector<Case> cases = {
      {"at_0.5m", Translated(0.5 * x), {true, true, true}},
      {"over_0.5m", Translated((0.5 + 1e-6) * y), {false, true, true}},
      {"under_2deg", Rotated(2 - 1e-6), {true, true, true}},
      {"over_2deg", Rotated(2 + 1e-6), {false, true, true}},
      {"at_1m", Translated(Eigen::Vector3d::UnitZ()), {false, true, true}},
      {"over_1m", Translated((1 + 1e-6) * x), {false, false, true}},
      {"under_5deg", Rotated(5 - 1e-6), {false, true, true}},
      {"over_5deg", Rotated(5 + 1e-6), {false, false, true}},
      {"at_5m", Translated(5 * y), {false, false, true}},
      {"over_5m", Translated((5 + 1e-6) * y), {false, false, false}},
      {"under_10deg", Rotated(10 - 1e-6), {false, false, true}},
      {"over_10deg", Rotated(10 + 1e-6), {false, false, false}},
  };
  for (const Case& c : cases) {
    truth[c.name] = CameraPose();
    estimated[c.name] = c.estimate;
  }
  truth["missing"] = CameraPose();  // no estimate: a failure at every threshold
  estimated["no_ground_truth"] = Translated(100 * x);  // ignored

  const LocalizationEvaluation e =
      EvaluateLocalization(estimated, truth, BenchmarkThresholds(), 0, SceneScaledThresholds());
  EXPECT_EQ(e.num_queries, 13);
  EXPECT_EQ(e.num_estimated, 12);
  EXPECT_EQ(e.errors.size(), 12u);
  EXPECT_EQ(e.errors.count("missing"), 0u);
  EXPECT_EQ(e.errors.count("no_ground_truth"), 0u);
  EXPECT_NEAR(e.errors.at("at_1m").position, 1, 1e-15);
  EXPECT_NEAR(e.errors.at("under_5deg").rotation_deg, 5 - 1e-6, 1e-9);
  ASSERT_EQ(e.percent_within.size(), 3u);
  // Counted by hand from the table: 2, 6 and 10 of 13.
  EXPECT_NEAR(e.percent_within[0], 100.0 * 2 / 13, 1e-9);
  EXPECT_NEAR(e.percent_within[1], 100.0 * 6 / 13, 1e-9);
  EXPECT_NEAR(e.percent_within[2], 100.0 * 10 / 13, 1e-9);
  for (int t = 0; t < 3; ++t) {
    int n = 0;
    for (const Case& c : cases) n += c.within[t];
    EXPECT_NEAR(e.percent_within[t], 100.0 * n / 13, 1e-9) << "threshold " << t;
  }
  EXPECT_TRUE(e.scaled_thresholds.empty());
  EXPECT_TRUE(e.percent_within_scaled.empty());
  EXPECT_EQ(e.scene_distance, 0);

  // Medians over all 13 (the missing one as +inf). Positions: six 0, then 0.5, 0.5+1e-6,
  // 1, 1+1e-6, 5, 5+1e-6, inf: the 7th is 0.5. Rotations: six 0 (the translations), then
  // the six angles and inf: the 7th is 2 - 1e-6.
  EXPECT_NEAR(e.median_position_error, 0.5, 1e-12);
  EXPECT_NEAR(e.median_rotation_error_deg, 2 - 1e-6, 1e-9);
}

TEST(EvaluateLocalizationTest, MedianOfEvenCountAndInfiniteMedian) {
  NamedPoses truth, estimated;
  for (const char* n : {"a", "b", "c", "d"}) truth[n] = CameraPose();
  estimated["a"] = Translated(Eigen::Vector3d(1, 0, 0));
  estimated["b"] = Translated(Eigen::Vector3d(0, 3, 0));
  // c, d missing: positions 1, 3, inf, inf -> median (3 + inf) / 2 = inf.
  LocalizationEvaluation e = EvaluateLocalization(estimated, truth, BenchmarkThresholds(), 0, {});
  EXPECT_EQ(e.num_estimated, 2);
  EXPECT_TRUE(std::isinf(e.median_position_error));
  EXPECT_TRUE(std::isinf(e.median_rotation_error_deg));
  estimated["c"] = Translated(Eigen::Vector3d(0, 0, 2));
  estimated["d"] = Translated(Eigen::Vector3d(0, 0, 10));
  e = EvaluateLocalization(estimated, truth, BenchmarkThresholds(), 0, {});
  EXPECT_NEAR(e.median_position_error, 2.5, 1e-12);  // (2 + 3) / 2
  EXPECT_NEAR(e.median_rotation_error_deg, 0, 1e-12);
}

TEST(EvaluateLocalizationTest, ScaledThresholdsUseTheSceneDistance) {
  NamedPoses truth, estimated;
  // scene distance 200: scaled positions 1, 2 and 10 (0.5 %, 1 %, 5 %).
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX();
  estimated["a"] = Translated(0.99 * x);   // all three scaled
  estimated["b"] = Translated(1.01 * x);   // 1 % and 5 %
  estimated["c"] = Translated(9.99 * x);   // 5 %
  estimated["d"] = Translated(10.01 * x);  // none
  estimated["e"] = Rotated(3);             // 1 % and 5 % (rotation over 2 deg)
  for (const auto& [n, p] : estimated) truth[n] = CameraPose();
  truth["f"] = CameraPose();  // missing
  const LocalizationEvaluation e =
      EvaluateLocalization(estimated, truth, BenchmarkThresholds(), 200, SceneScaledThresholds());
  EXPECT_EQ(e.scene_distance, 200);
  ASSERT_EQ(e.scaled_thresholds.size(), 3u);
  ASSERT_EQ(e.percent_within_scaled.size(), 3u);
  EXPECT_NEAR(e.percent_within_scaled[0], 100.0 * 1 / 6, 1e-9);
  EXPECT_NEAR(e.percent_within_scaled[1], 100.0 * 3 / 6, 1e-9);
  EXPECT_NEAR(e.percent_within_scaled[2], 100.0 * 4 / 6, 1e-9);
  // The unscaled ones, in ground-truth units, from the same errors.
  ASSERT_EQ(e.percent_within.size(), 3u);
  EXPECT_NEAR(e.percent_within[0], 0, 1e-9);              // none (e: 3 deg > 2)
  EXPECT_NEAR(e.percent_within[1], 100.0 * 2 / 6, 1e-9);  // a, e
  EXPECT_NEAR(e.percent_within[2], 100.0 * 3 / 6, 1e-9);  // a, b, e
}

TEST(EvaluateLocalizationTest, NoSceneDistanceMeansNoScaledThresholds) {
  const NamedPoses truth = {{"a", CameraPose()}};
  for (double d : {0.0, -1.0}) {
    const LocalizationEvaluation e =
        EvaluateLocalization(truth, truth, BenchmarkThresholds(), d, SceneScaledThresholds());
    EXPECT_TRUE(e.scaled_thresholds.empty());
    EXPECT_TRUE(e.percent_within_scaled.empty());
    ASSERT_EQ(e.percent_within.size(), 3u);
    EXPECT_EQ(e.percent_within[0], 100);
  }
}

TEST(EvaluateLocalizationTest, EmptyGroundTruthIsAnError) {
  const NamedPoses estimated = {{"a", CameraPose()}};
  EXPECT_NE(ErrorText([&] { EvaluateLocalization(estimated, {}, BenchmarkThresholds(), 0, {}); }), "");
}

TEST(EvaluateLocalizationTest, JsonHasNullForInfiniteMedians) {
  const NamedPoses truth = {{"q1.jpg", CameraPose()}, {"q2.jpg", CameraPose()}};
  const LocalizationEvaluation none =
      EvaluateLocalization({}, truth, BenchmarkThresholds(), 0, SceneScaledThresholds());
  EXPECT_EQ(none.num_estimated, 0);
  for (double p : none.percent_within) EXPECT_EQ(p, 0);
  const std::string json = LocalizationEvaluationToJson(none);
  EXPECT_NE(json.find("\"num_queries\": 2"), std::string::npos) << json;
  EXPECT_NE(json.find("\"num_estimated\": 0"), std::string::npos) << json;
  EXPECT_NE(json.find("\"median_position_error\": null"), std::string::npos) << json;
  EXPECT_NE(json.find("\"median_rotation_error_deg\": null"), std::string::npos) << json;
  EXPECT_EQ(json.find("inf"), std::string::npos) << json;
  EXPECT_EQ(json.find("nan"), std::string::npos) << json;
  EXPECT_EQ(json.front(), '{');
  EXPECT_EQ(json.back(), '}');

  NamedPoses estimated = {{"q1.jpg", Translated(Eigen::Vector3d(0.25, 0, 0))},
                          {"q2.jpg", Translated(Eigen::Vector3d(0, 0.75, 0))}};
  const LocalizationEvaluation some =
      EvaluateLocalization(estimated, truth, BenchmarkThresholds(), 10, SceneScaledThresholds());
  const std::string j = LocalizationEvaluationToJson(some);
  EXPECT_NE(j.find("\"median_position_error\": 0.5"), std::string::npos) << j;
  EXPECT_NE(j.find("\"scene_distance\": 10"), std::string::npos) << j;
  EXPECT_NE(j.find("\"q1.jpg\": {\"position\": 0.25"), std::string::npos) << j;
  EXPECT_NE(j.find("\"q2.jpg\": {\"position\": 0.75"), std::string::npos) << j;
  EXPECT_NE(j.find("\"percent\": 50"), std::string::npos) << j;  // (0.5 m, 2 deg): q1
  EXPECT_EQ(j.find("null"), std::string::npos) << j;
  // Balanced braces and brackets.
  int depth = 0, min_depth = 0;
  for (char c : j) {
    depth += (c == '{' || c == '[') - (c == '}' || c == ']');
    min_depth = std::min(min_depth, depth);
  }
  EXPECT_EQ(depth, 0);
  EXPECT_EQ(min_depth, 0);
}

// A camera at `c` with R = I observing points at the given distances along +z.
ModelImage ImageObserving(uint32_t id, const Eigen::Vector3d& c, const std::vector<point3D_t>& ids) {
  ModelImage im;
  im.image_id = id;
  im.name = "im" + std::to_string(id) + ".png";
  im.camera_id = 1;
  im.pose.t = -c;
  for (point3D_t p : ids) {
    im.points2D.emplace_back(0, 0);
    im.point3D_ids.push_back(p);
  }
  return im;
}

TEST(MedianSceneDistanceTest, TinyHandMadeModel) {
  Reconstruction m;
  m.cameras[1] = ModelCamera{1, 1, 100, 100, {100, 100, 50, 50}};
  auto add_point = [&](point3D_t id, const Eigen::Vector3d& xyz) {
    m.points3D[id].point3D_id = id;
    m.points3D[id].xyz = xyz;
  };
  // Image 1 at the origin: points at distances 1, 2, 4 -> median 2.
  add_point(1, {0, 0, 1});
  add_point(2, {0, 0, 2});
  add_point(3, {0, 4, 0});
  m.images[1] = ImageObserving(1, {0, 0, 0}, {1, 2, kInvalidPoint3DId, 3});
  // Image 2 at (0, 0, -1): points 2 (distance 3) and 5 (distance 5) -> median 4.
  add_point(5, {3, 0, 3});
  m.images[2] = ImageObserving(2, {0, 0, -1}, {2, 5});
  // Image 3: no valid point -> not counted.
  m.images[3] = ImageObserving(3, {7, 7, 7}, {kInvalidPoint3DId});
  // Image 4 at (0, 0, -8): point 2 (distance 10) -> median 10.
  m.images[4] = ImageObserving(4, {0, 0, -8}, {2});
  for (const auto& [id, image] : m.images)
    for (size_t k = 0; k < image.point3D_ids.size(); ++k)
      if (image.point3D_ids[k] != kInvalidPoint3DId)
        m.points3D[image.point3D_ids[k]].track.emplace_back(id, static_cast<uint32_t>(k));
  m.CheckConsistency("hand-made model");
  EXPECT_NEAR(MedianSceneDistance(m), 4, 1e-12);  // median of {2, 4, 10}
  m.images.erase(4);
  m.points3D[2].track.pop_back();
  EXPECT_NEAR(MedianSceneDistance(m), 3, 1e-12);  // median of {2, 4}

  Reconstruction no_points;
  no_points.cameras = m.cameras;
  no_points.images[3] = m.images[3];
  EXPECT_EQ(MedianSceneDistance(no_points), 0);
  EXPECT_EQ(MedianSceneDistance(Reconstruction()), 0);
}

TEST(ReadNamedPosesTest, PoseFileOrColmapImagesText) {
  const std::string dir = test::TestDir("localization_evaluation");
  const CameraPose a = Pose(10, Eigen::Vector3d(0, 1, 0), Eigen::Vector3d(1, 2, 3));
  WritePoseFile(dir + "/poses.txt", {{"a.jpg", a}});
  const NamedPoses from_pose_file = ReadNamedPoses(dir + "/poses.txt");
  ASSERT_EQ(from_pose_file.size(), 1u);
  EXPECT_LT((from_pose_file.at("a.jpg").R - a.R).norm(), 1e-12);
  EXPECT_LT((from_pose_file.at("a.jpg").t - a.t).norm(), 1e-12);
  // The same pose as COLMAP's images.txt (and its folder): read by ReadGroundTruthPoses.
  Reconstruction model;
  model.cameras[1] = {1, 0, 640, 480, {500, 320, 240}};
  ModelImage image;
  image.image_id = 7;
  image.name = "a.jpg";
  image.camera_id = 1;
  image.pose = a;
  model.images[7] = image;
  WriteColmapTextModel(model, dir + "/model");
  for (const std::string& path : {dir + "/model", dir + "/model/images.txt"}) {
    const NamedPoses p = ReadNamedPoses(path);
    ASSERT_EQ(p.size(), 1u) << path;
    EXPECT_LT((p.at("a.jpg").R - a.R).norm(), 1e-12) << path;
  }
  EXPECT_NE(ErrorText([&] { ReadNamedPoses(dir + "/missing"); }).find("missing"), std::string::npos);
}

}  // namespace
}  // namespace hddnet
