#include "geometry/absolute_pose.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <random>

#include <Eigen/Geometry>

#include "image/camera_models.h"
#include "util/error.h"
#include "testing/error_text.h"

namespace hddnet {
namespace {

using testing::ErrorText;

Eigen::Matrix3d RandomRotation(std::mt19937& rng) {
  std::normal_distribution<double> normal;
  Eigen::Quaterniond q(normal(rng), normal(rng), normal(rng), normal(rng));
  return q.normalized().toRotationMatrix();
}

// Rotation by `deg` degrees about a random axis.
Eigen::Matrix3d SmallRotation(std::mt19937& rng, double deg) {
  std::normal_distribution<double> normal;
  const Eigen::Vector3d axis = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
  return Eigen::AngleAxisd(deg * M_PI / 180, axis).toRotationMatrix();
}

double RotationErrorDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const Eigen::Quaterniond q(a.transpose() * b);
  return 2 * std::atan2(q.vec().norm(), std::abs(q.w())) * 180 / M_PI;
}

double AngleBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

// ---------------------------------------------------------------------------------------
// P3P

TEST(P3P, ExactSyntheticCorrespondencesGiveTheTruePose) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> uni(-1, 1), depth(1, 10);
  int num_found = 0, max_solutions = 0;
  constexpr int kTrials = 2000;
  for (int trial = 0; trial < kTrials; ++trial) {
    CameraPose truth;
    truth.R = RandomRotation(rng);
    truth.t = Eigen::Vector3d(uni(rng), uni(rng), uni(rng)) * 3;
    std::array<Eigen::Vector3d, 3> bearings, points;
    for (int i = 0; i < 3; ++i) {
      const double z = depth(rng);
      // Up to ~100 degrees field of view.
      const Eigen::Vector3d cam(1.2 * z * uni(rng), 1.2 * z * uni(rng), z);
      bearings[i] = cam.normalized();
      points[i] = truth.R.transpose() * (cam - truth.t);
    }
    const std::vector<CameraPose> poses = SolveP3P(bearings, points);
    ASSERT_LE(poses.size(), 4u);
    max_solutions = std::max(max_solutions, static_cast<int>(poses.size()));
    bool found = false;
    for (const CameraPose& pose : poses) {
      ASSERT_TRUE(pose.R.allFinite() && pose.t.allFinite());
      EXPECT_NEAR((pose.R.transpose() * pose.R - Eigen::Matrix3d::Identity()).norm(), 0, 1e-12);
      EXPECT_NEAR(pose.R.determinant(), 1, 1e-12);
      for (int i = 0; i < 3; ++i) {
        const Eigen::Vector3d cam = pose.R * points[i] + pose.t;
        EXPECT_GT(cam.z(), 0) << "trial " << trial;
        EXPECT_LT(AngleBetween(cam, bearings[i]), 1e-8) << "trial " << trial << " point " << i;
      }
      if ((pose.R - truth.R).lpNorm<Eigen::Infinity>() < 1e-6 &&
          (pose.t - truth.t).lpNorm<Eigen::Infinity>() < 1e-6) {
        found = true;
      }
    }
    EXPECT_TRUE(found) << "trial " << trial << ": " << poses.size() << " solutions";
    num_found += found;
  }
  EXPECT_EQ(num_found, kTrials);
  EXPECT_GE(max_solutions, 2);  // multiple solutions do occur and are all reported
}

TEST(P3P, DegenerateInputGivesNoSolutionAndNoNaN) {
  const std::array<Eigen::Vector3d, 3> bearings = {Eigen::Vector3d(0.1, 0, 1).normalized(),
                                                   Eigen::Vector3d(0, 0.2, 1).normalized(),
                                                   Eigen::Vector3d(-0.1, -0.1, 1).normalized()};
  // Collinear world points.
  EXPECT_TRUE(SolveP3P(bearings, {Eigen::Vector3d(0, 0, 5), Eigen::Vector3d(1, 1, 5),
                                  Eigen::Vector3d(2, 2, 5)})
                  .empty());
  // Coincident world points.
  EXPECT_TRUE(SolveP3P(bearings, {Eigen::Vector3d(0, 0, 5), Eigen::Vector3d(0, 0, 5),
                                  Eigen::Vector3d(1, 0, 5)})
                  .empty());
  const std::array<Eigen::Vector3d, 3> points = {Eigen::Vector3d(0.5, 0, 5),
                                                 Eigen::Vector3d(0, 1, 5),
                                                 Eigen::Vector3d(-0.5, -0.5, 5)};
  // Parallel bearings, a zero bearing, NaN.
  EXPECT_TRUE(SolveP3P({bearings[0], bearings[0], bearings[2]}, points).empty());
  EXPECT_TRUE(SolveP3P({bearings[0], Eigen::Vector3d::Zero(), bearings[2]}, points).empty());
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(SolveP3P({bearings[0], Eigen::Vector3d(nan, 0, 1), bearings[2]}, points).empty());
  EXPECT_TRUE(SolveP3P(bearings, {points[0], points[1], Eigen::Vector3d(0, nan, 1)}).empty());
  // Nearly collinear and random inconsistent inputs: whatever comes back is finite.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uni(-1, 1);
  for (int trial = 0; trial < 500; ++trial) {
    std::array<Eigen::Vector3d, 3> b, x;
    for (int i = 0; i < 3; ++i) {
      b[i] = Eigen::Vector3d(uni(rng), uni(rng), 1 + 0.5 * uni(rng));
      x[i] = Eigen::Vector3d(uni(rng), uni(rng), uni(rng));
    }
    if (trial % 2) x[2] = x[0] + (x[1] - x[0]) * 0.5 + Eigen::Vector3d::Constant(1e-9);
    for (const CameraPose& pose : SolveP3P(b, x)) {
      EXPECT_TRUE(pose.R.allFinite() && pose.t.allFinite()) << trial;
    }
  }
}

// ---------------------------------------------------------------------------------------
// Synthetic scenes for RANSAC and refinement.

struct Scene {
  CameraPose truth;
  std::vector<Eigen::Vector2d> points2D;
  std::vector<Eigen::Vector3d> points3D;
  std::vector<char> is_inlier;
  double depth = 8;  // typical scene depth
};

// A 640 x 480 camera looking at points 4..12 deep; the first num_inliers correspondences
// are projections with Gaussian noise, the rest random pixels (outliers), then shuffled.
Scene MakeScene(int model_id, const std::vector<double>& params, int num_inliers,
                int num_outliers, double noise_px, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> px(0, 640), py(0, 480), depth(4, 12);
  std::normal_distribution<double> normal;
  const auto noise = [&](std::mt19937& g) { return noise_px > 0 ? noise_px * normal(g) : 0.0; };
  Scene s;
  s.truth.R = RandomRotation(rng);
  s.truth.t = Eigen::Vector3d(1, -2, 0.5);
  const int n = num_inliers + num_outliers;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d uv = CameraModelImageToWorld(model_id, params, {px(rng), py(rng)});
    const Eigen::Vector3d cam = Eigen::Vector3d(uv.x(), uv.y(), 1) * depth(rng);
    s.points3D.push_back(s.truth.R.transpose() * (cam - s.truth.t));
    if (i < num_inliers) {
      const Eigen::Vector2d xy = CameraModelWorldToImage(model_id, params, uv);
      s.points2D.push_back(xy + Eigen::Vector2d(noise(rng), noise(rng)));
      s.is_inlier.push_back(1);
    } else {
      s.points2D.emplace_back(px(rng), py(rng));
      s.is_inlier.push_back(0);
    }
  }
  // Shuffle so that inliers and outliers interleave.
  for (int i = n - 1; i > 0; --i) {
    const int j = std::uniform_int_distribution<int>(0, i)(rng);
    std::swap(s.points2D[i], s.points2D[j]);
    std::swap(s.points3D[i], s.points3D[j]);
    std::swap(s.is_inlier[i], s.is_inlier[j]);
  }
  return s;
}

double MeanReprojectionError(int model_id, const std::vector<double>& params, const Scene& s,
                             const CameraPose& pose) {
  double sum = 0;
  int count = 0;
  for (size_t i = 0; i < s.points2D.size(); ++i) {
    if (!s.is_inlier[i]) continue;
    sum += ReprojectionError(model_id, params, pose, s.points2D[i], s.points3D[i]);
    ++count;
  }
  return sum / count;
}

void ExpectRecoversPose(int model_id, const std::vector<double>& params, uint32_t seed) {
  const Scene s = MakeScene(model_id, params, 100, 100, 0.5, seed);
  AbsolutePoseOptions options;
  const AbsolutePoseResult r = EstimateAbsolutePose(model_id, params, s.points2D, s.points3D, options);
  ASSERT_TRUE(r.success);
  EXPECT_LT(RotationErrorDeg(r.pose.R, s.truth.R), 0.1);
  EXPECT_LT((r.pose.Center() - s.truth.Center()).norm(), 0.01 * s.depth);
  ASSERT_EQ(r.inlier_mask.size(), s.points2D.size());
  int agree = 0, count = 0;
  for (size_t i = 0; i < s.is_inlier.size(); ++i) {
    agree += (r.inlier_mask[i] != 0) == (s.is_inlier[i] != 0);
    count += r.inlier_mask[i] != 0;
  }
  EXPECT_GE(agree, 196);  // an outlier may land within max_error of its point by chance
  EXPECT_EQ(count, r.num_inliers);
  EXPECT_GE(r.num_inliers, 98);
  EXPECT_GT(r.num_trials, 0);
  EXPECT_LE(r.num_trials, options.max_num_trials);
  EXPECT_GT(r.mean_inlier_error, 0.2);  // about the noise: 0.5 px * sqrt(pi / 2) ~ 0.63
  EXPECT_LT(r.mean_inlier_error, 1.2);
}

TEST(AbsolutePose, LoRansacRecoversPinholePoseWithHalfOutliers) {
  ExpectRecoversPose(kPinhole, {800, 780, 320, 240}, 1);
  ExpectRecoversPose(kPinhole, {800, 780, 320, 240}, 2);
}

TEST(AbsolutePose, LoRansacRecoversSimpleRadialPoseWithHalfOutliers) {
  ExpectRecoversPose(kSimpleRadial, {700, 320, 240, -0.03}, 3);
  ExpectRecoversPose(kSimpleRadial, {700, 320, 240, -0.03}, 4);
}

TEST(AbsolutePose, LoRansacRecoversOpenCVPose) {
  ExpectRecoversPose(kOpenCV, {700, 710, 330, 235, -0.05, 0.01, 0.001, -0.001}, 5);
}

TEST(AbsolutePose, DeterministicForASeedAndWorksWithoutLocalOptimisationOrRefinement) {
  const std::vector<double> params = {800, 800, 320, 240};
  const Scene s = MakeScene(kPinhole, params, 60, 60, 0.5, 11);
  AbsolutePoseOptions options;
  const AbsolutePoseResult a = EstimateAbsolutePose(kPinhole, params, s.points2D, s.points3D, options);
  const AbsolutePoseResult b = EstimateAbsolutePose(kPinhole, params, s.points2D, s.points3D, options);
  ASSERT_TRUE(a.success);
  EXPECT_EQ(a.pose.R, b.pose.R);
  EXPECT_EQ(a.pose.t, b.pose.t);
  EXPECT_EQ(a.inlier_mask, b.inlier_mask);
  EXPECT_EQ(a.num_trials, b.num_trials);

  options.local_optimization = false;
  options.refine = false;
  const AbsolutePoseResult c = EstimateAbsolutePose(kPinhole, params, s.points2D, s.points3D, options);
  ASSERT_TRUE(c.success);
  EXPECT_LT(RotationErrorDeg(c.pose.R, s.truth.R), 1.0);
  EXPECT_GE(c.num_inliers, 55);
}

TEST(AbsolutePose, TooFewCorrespondencesOrAllOutliersFail) {
  const std::vector<double> params = {800, 800, 320, 240};
  const Scene s = MakeScene(kPinhole, params, 3, 0, 0.0, 5);
  AbsolutePoseOptions options;
  AbsolutePoseResult r = EstimateAbsolutePose(kPinhole, params, s.points2D, s.points3D, options);
  EXPECT_FALSE(r.success);
  EXPECT_EQ(r.inlier_mask.size(), 3u);
  r = EstimateAbsolutePose(kPinhole, params, {}, {}, options);
  EXPECT_FALSE(r.success);

  const Scene outliers = MakeScene(kPinhole, params, 0, 200, 0.0, 6);
  r = EstimateAbsolutePose(kPinhole, params, outliers.points2D, outliers.points3D, options);
  EXPECT_FALSE(r.success);
  EXPECT_EQ(r.num_trials, options.max_num_trials);  // never confident: runs them all
  EXPECT_EQ(r.inlier_mask.size(), 200u);

  // Enough inliers to find the pose, but fewer than min_num_inliers / min_inlier_ratio.
  const Scene few = MakeScene(kPinhole, params, 20, 20, 0.5, 7);
  r = EstimateAbsolutePose(kPinhole, params, few.points2D, few.points3D, options);
  EXPECT_FALSE(r.success);  // 20 < min_num_inliers = 30
  options.min_num_inliers = 10;
  r = EstimateAbsolutePose(kPinhole, params, few.points2D, few.points3D, options);
  EXPECT_TRUE(r.success);
  options.min_inlier_ratio = 0.8;
  r = EstimateAbsolutePose(kPinhole, params, few.points2D, few.points3D, options);
  EXPECT_FALSE(r.success);
}

TEST(AbsolutePose, BadInputThrows) {
  const std::vector<double> params = {800, 800, 320, 240};
  const Scene s = MakeScene(kPinhole, params, 10, 0, 0.0, 5);
  AbsolutePoseOptions options;
  std::vector<Eigen::Vector3d> fewer(s.points3D.begin(), s.points3D.end() - 1);
  EXPECT_THROW(EstimateAbsolutePose(kPinhole, params, s.points2D, fewer, options), Error);
  const std::string fov = ErrorText([&] {
    EstimateAbsolutePose(kFOV, {800, 800, 320, 240, 0.1}, s.points2D, s.points3D, options);
  });
  EXPECT_NE(fov.find("FOV"), std::string::npos) << fov;
  const std::string count = ErrorText(
      [&] { EstimateAbsolutePose(kPinhole, {800, 320, 240}, s.points2D, s.points3D, options); });
  EXPECT_NE(count.find("PINHOLE"), std::string::npos) << count;
  CameraPose pose;
  EXPECT_THROW(RefineAbsolutePose(kPinhole, params, s.points2D, s.points3D,
                                  std::vector<char>(3, 1), options, &pose),
               Error);
}

TEST(AbsolutePose, OptionsCheckRejectsBadValues) {
  AbsolutePoseOptions ok;
  EXPECT_NO_THROW(ok.Check());
  const std::vector<std::pair<std::string, std::function<void(AbsolutePoseOptions&)>>> bad = {
      {"max_error", [](AbsolutePoseOptions& o) { o.max_error = 0; }},
      {"max_error", [](AbsolutePoseOptions& o) { o.max_error = -1; }},
      {"confidence", [](AbsolutePoseOptions& o) { o.confidence = 1; }},
      {"confidence", [](AbsolutePoseOptions& o) { o.confidence = 0; }},
      {"min_num_trials", [](AbsolutePoseOptions& o) { o.min_num_trials = -1; }},
      {"min_num_trials", [](AbsolutePoseOptions& o) { o.min_num_trials = o.max_num_trials + 1; }},
      {"max_num_trials", [](AbsolutePoseOptions& o) { o.max_num_trials = 0; o.min_num_trials = 0; }},
      {"min_num_inliers", [](AbsolutePoseOptions& o) { o.min_num_inliers = -1; }},
      {"min_inlier_ratio", [](AbsolutePoseOptions& o) { o.min_inlier_ratio = -0.1; }},
      {"min_inlier_ratio", [](AbsolutePoseOptions& o) { o.min_inlier_ratio = 1.5; }},
      {"loss", [](AbsolutePoseOptions& o) { o.loss = "soft_l1"; }},
      {"loss_scale", [](AbsolutePoseOptions& o) { o.loss_scale = 0; }},
      {"max_refinement_iterations", [](AbsolutePoseOptions& o) { o.max_refinement_iterations = -1; }},
  };
  for (const auto& [name, edit] : bad) {
    AbsolutePoseOptions o;
    edit(o);
    const std::string msg = ErrorText([&] { o.Check(); });
    EXPECT_NE(msg.find(name), std::string::npos) << name << ": '" << msg << "'";
  }
  // Bad options are rejected by the estimator too.
  AbsolutePoseOptions o;
  o.loss = "l2";
  EXPECT_THROW(EstimateAbsolutePose(kPinhole, {800, 800, 320, 240}, {}, {}, o), Error);
}

TEST(AbsolutePose, ReprojectionErrorInPixelsAndInfiniteBehindTheCamera) {
  const std::vector<double> params = {800, 700, 320, 240};
  CameraPose pose;  // identity
  pose.t = Eigen::Vector3d(0, 0, 1);
  // X = (0.5, -0.25, 1) -> camera (0.5, -0.25, 2) -> (u, v) = (0.25, -0.125).
  const Eigen::Vector3d X(0.5, -0.25, 1);
  EXPECT_NEAR(ReprojectionError(kPinhole, params, pose, {800 * 0.25 + 320, 700 * -0.125 + 240}, X),
              0, 1e-12);
  EXPECT_NEAR(ReprojectionError(kPinhole, params, pose, {800 * 0.25 + 323, 700 * -0.125 + 244}, X),
              5, 1e-12);
  EXPECT_TRUE(std::isinf(ReprojectionError(kPinhole, params, pose, {320, 240}, {0, 0, -1})));
  EXPECT_TRUE(std::isinf(ReprojectionError(kPinhole, params, pose, {320, 240}, {0, 0, -3})));
  EXPECT_THROW(ReprojectionError(kFOV, {1, 1, 1, 1, 0.1}, pose, {0, 0}, X), Error);
}

// ---------------------------------------------------------------------------------------
// Refinement

struct Perturbed {
  Scene scene;
  CameraPose start;
};

Perturbed MakePerturbed(int model_id, const std::vector<double>& params, uint32_t seed) {
  Perturbed p{MakeScene(model_id, params, 100, 0, 0.5, seed), {}};
  std::mt19937 rng(seed + 100);
  p.start.R = SmallRotation(rng, 1.5) * p.scene.truth.R;
  p.start.t = p.scene.truth.t + Eigen::Vector3d(0.1, -0.08, 0.15);
  return p;
}

void ExpectRefinementImproves(const std::string& loss, int model_id,
                              const std::vector<double>& params) {
  const Perturbed p = MakePerturbed(model_id, params, 21);
  AbsolutePoseOptions options;
  options.loss = loss;
  CameraPose pose = p.start;
  const double rot_before = RotationErrorDeg(pose.R, p.scene.truth.R);
  const double centre_before = (pose.Center() - p.scene.truth.Center()).norm();
  const double reproj_before = MeanReprojectionError(model_id, params, p.scene, pose);
  ASSERT_TRUE(RefineAbsolutePose(model_id, params, p.scene.points2D, p.scene.points3D,
                                 p.scene.is_inlier, options, &pose))
      << loss;
  const double rot_after = RotationErrorDeg(pose.R, p.scene.truth.R);
  const double centre_after = (pose.Center() - p.scene.truth.Center()).norm();
  const double reproj_after = MeanReprojectionError(model_id, params, p.scene, pose);
  EXPECT_GT(rot_before, 1.0);
  EXPECT_LT(rot_after, 0.05) << loss;
  EXPECT_LT(rot_after, rot_before / 20) << loss;
  EXPECT_LT(centre_after, centre_before / 10) << loss;
  EXPECT_GT(reproj_before, 10) << loss;
  EXPECT_LT(reproj_after, 1.0) << loss;  // down to the 0.5 px noise
  EXPECT_NEAR((pose.R.transpose() * pose.R - Eigen::Matrix3d::Identity()).norm(), 0, 1e-12);
}

TEST(AbsolutePose, RefinementReducesPoseAndReprojectionError) {
  for (const std::string loss : {"cauchy", "huber", "trivial"}) {
    ExpectRefinementImproves(loss, kPinhole, {800, 780, 320, 240});
    ExpectRefinementImproves(loss, kSimpleRadial, {700, 320, 240, -0.03});
  }
  ExpectRefinementImproves("cauchy", kRadial, {700, 320, 240, -0.03, 0.005});
}

TEST(AbsolutePose, RobustLossResistsGrossOutliersInTheMask) {
  const std::vector<double> params = {800, 800, 320, 240};
  Perturbed p = MakePerturbed(kPinhole, params, 31);
  // Ten inliers of the mask moved 40..80 px away: outliers the mask wrongly keeps.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> shift(40, 80);
  for (int i = 0; i < 10; ++i) p.scene.points2D[i] += Eigen::Vector2d(shift(rng), -shift(rng));
  std::vector<char> mask(p.scene.points2D.size(), 1);
  AbsolutePoseOptions options;
  CameraPose trivial = p.start, cauchy = p.start, huber = p.start;
  options.loss = "trivial";
  ASSERT_TRUE(RefineAbsolutePose(kPinhole, params, p.scene.points2D, p.scene.points3D, mask,
                                 options, &trivial));
  options.loss = "cauchy";
  ASSERT_TRUE(RefineAbsolutePose(kPinhole, params, p.scene.points2D, p.scene.points3D, mask,
                                 options, &cauchy));
  options.loss = "huber";
  ASSERT_TRUE(RefineAbsolutePose(kPinhole, params, p.scene.points2D, p.scene.points3D, mask,
                                 options, &huber));
  const double err_trivial = RotationErrorDeg(trivial.R, p.scene.truth.R);
  const double err_cauchy = RotationErrorDeg(cauchy.R, p.scene.truth.R);
  const double err_huber = RotationErrorDeg(huber.R, p.scene.truth.R);
  EXPECT_LT(err_cauchy, 0.05);
  EXPECT_LT(err_cauchy, err_trivial / 3) << err_trivial;
  EXPECT_LT(err_huber, err_trivial) << err_trivial;
}

TEST(AbsolutePose, RefinementNeedsThreeInliers) {
  const std::vector<double> params = {800, 800, 320, 240};
  const Perturbed p = MakePerturbed(kPinhole, params, 41);
  std::vector<char> mask(p.scene.points2D.size(), 0);
  mask[0] = mask[1] = 1;
  AbsolutePoseOptions options;
  CameraPose pose = p.start;
  EXPECT_FALSE(RefineAbsolutePose(kPinhole, params, p.scene.points2D, p.scene.points3D, mask,
                                  options, &pose));
  EXPECT_EQ(pose.R, p.start.R);
  EXPECT_EQ(pose.t, p.start.t);
}

}  // namespace
}  // namespace hddnet
