#include "geometry/verification.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <filesystem>
#include <algorithm>
#include <random>
#include <set>

#include "database/database.h"
#include "util/error.h"
#include "testing/colmap.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

using testing::HaveColmap;

// Two calibrated views of random 3D points: 150 true correspondences and 50 random
// outlier matches. COLMAP's verifier must keep (almost) all the true ones, drop the
// outliers and report an essential-matrix (calibrated) geometry.
TEST(Verification, ColmapKeepsTrueMatchesAndDropsOutliers) {
  if (!HaveColmap()) GTEST_SKIP() << "colmap not found";
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "geometry" / "verification";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string db_path = (dir / "db.db").string();
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  const double f = 400, cx = 320, cy = 240;
  Eigen::Matrix3d K;
  K << f, 0, cx, 0, f, cy, 0, 0, 1;
  const Eigen::Matrix3d R2 = Eigen::AngleAxisd(0.15, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  const Eigen::Vector3d t2(-1, 0.1, 0.05);
  FeatureKeypoints k1, k2;
  FeatureMatches matches;
  std::set<FeatureMatch> truth;
  while (k1.size() < 150) {
    const Eigen::Vector3d X(2 * u(rng), 1.5 * u(rng), 6 + 2 * u(rng));
    const Eigen::Vector3d x1 = K * X, x2 = K * (R2 * X + t2);
    const Eigen::Vector2d p1 = x1.hnormalized(), p2 = x2.hnormalized();
    if (p1.x() < 0 || p1.x() > 640 || p1.y() < 0 || p1.y() > 480) continue;
    if (p2.x() < 0 || p2.x() > 640 || p2.y() < 0 || p2.y() > 480) continue;
    FeatureKeypoint a, b;
    a.x = p1.x(); a.y = p1.y(); b.x = p2.x(); b.y = p2.y();
    matches.emplace_back(k1.size(), k2.size());
    truth.insert(matches.back());
    k1.push_back(a);
    k2.push_back(b);
  }
  Eigen::Matrix3d tx;
  tx << 0, -t2.z(), t2.y(), t2.z(), 0, -t2.x(), -t2.y(), t2.x(), 0;
  const Eigen::Matrix3d E_true = (tx * R2).normalized();
  const Eigen::Matrix3d F_true = K.inverse().transpose() * E_true * K.inverse();
  for (int i = 0; i < 50;) {  // outliers: random keypoints far from consistency (Sampson > 20 px)
    FeatureKeypoint a, b;
    a.x = 320 + 300 * u(rng); a.y = 240 + 220 * u(rng);
    b.x = 320 + 300 * u(rng); b.y = 240 + 220 * u(rng);
    const Eigen::Vector3d xa(a.x, a.y, 1), xb(b.x, b.y, 1);
    const Eigen::Vector3d la = F_true * xa, lb = F_true.transpose() * xb;
    const double sampson = std::abs(xb.dot(la)) / std::sqrt(la.head<2>().squaredNorm() + lb.head<2>().squaredNorm());
    if (sampson < 20) continue;
    ++i;
    matches.emplace_back(k1.size(), k2.size());
    k1.push_back(a);
    k2.push_back(b);
  }
  // Image 2's keypoints in another order, so that a column swap would show.
  std::vector<uint32_t> perm(k2.size());
  for (size_t i = 0; i < perm.size(); ++i) perm[i] = i;
  std::shuffle(perm.begin(), perm.end(), rng);
  FeatureKeypoints k2p(k2.size());
  for (size_t i = 0; i < perm.size(); ++i) k2p[perm[i]] = k2[i];
  k2 = k2p;
  for (auto& m : matches) m.second = perm[m.second];
  std::set<FeatureMatch> truth_p;
  for (const auto& m : truth) truth_p.emplace(m.first, perm[m.second]);
  truth = truth_p;
  image_t id1, id2;
  {
    auto db = Database::Open(db_path);
    Camera cam;
    cam.model_id = kPinhole;
    cam.width = 640;
    cam.height = 480;
    cam.params = {f, f, cx, cy};
    cam.prior_focal_length = true;
    const camera_t c = db->WriteCamera(cam);
    ImageRecord i1, i2;
    i1.name = "one.png"; i1.camera_id = c;
    i2.name = "two.png"; i2.camera_id = c;
    // The second image gets the smaller id: the stored columns are swapped.
    id2 = db->WriteImage(i2);
    id1 = db->WriteImage(i1);
    ASSERT_GT(id1, id2);
    db->WriteKeypoints(id1, k1);
    db->WriteKeypoints(id2, k2);
    db->WriteMatches(id1, id2, matches);
  }
  VerificationOptions o;
  o.colmap_executable = COLMAP_EXECUTABLE;
  o.num_threads = 2;
  o.random_seed = 3;  // not COLMAP's default: the option reaches it and is accepted
  VerifyWithColmap(db_path, {{"one.png", "two.png"}}, o);
  auto db = Database::Open(db_path);
  const auto g = db->ReadTwoViewGeometry(id1, id2);
  ASSERT_TRUE(g);
  EXPECT_EQ(g->config, kTwoViewCalibrated);
  int true_inliers = 0, false_inliers = 0;
  for (const auto& m : g->inlier_matches) {
    if (truth.count(m)) {
      ++true_inliers;
      continue;
    }
    ++false_inliers;
  }
  EXPECT_GE(true_inliers, 145);
  // COLMAP 3.8 keeps the F model's inliers when F (7 dof) has more than E: it can bend to
  // take in an outlier or two even though none is within 20 px of the true geometry.
  EXPECT_LE(false_inliers, 2);
  // The essential matrix COLMAP stored agrees with the true relative pose (in our order).
  const Eigen::Matrix3d E = g->E.normalized();
  EXPECT_LT(std::min((E - E_true).norm(), (E + E_true).norm()), 1e-2) << g->E;
  // Rerunning verifies nothing new and keeps the result (COLMAP skips verified pairs).
  db.reset();
  VerifyWithColmap(db_path, {{"two.png", "one.png"}}, o);
  EXPECT_EQ(Database::Open(db_path)->ReadTwoViewGeometry(id1, id2)->inlier_matches, g->inlier_matches);
}

TEST(Verification, BadOptionsAndInputs) {
  VerificationOptions o;
  o.max_error = 0;
  EXPECT_THROW(o.Check(), Error);
  o = VerificationOptions();
  o.confidence = 1;
  EXPECT_THROW(o.Check(), Error);
  o = VerificationOptions();
  o.random_seed = -1;
  EXPECT_THROW(o.Check(), Error);
  o = VerificationOptions();
  EXPECT_THROW(VerifyWithColmap("/nonexistent/db.db", {{"a", "b"}}, o), Error);
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "geometry" / "verification_bad";
  fs::remove_all(dir);
  fs::create_directories(dir);
  Database::Open((dir / "db.db").string());
  EXPECT_THROW(VerifyWithColmap((dir / "db.db").string(), {{"a b", "c"}}, o), Error);
}

}  // namespace
}  // namespace hddnet
