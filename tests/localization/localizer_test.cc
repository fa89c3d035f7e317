#include "localization/localizer.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <memory>
#include <random>
#include <set>

#include "database/database.h"
#include "image/camera_models.h"
#include "test_scene.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;
using test::ErrorText;

constexpr int kWidth = 640, kHeight = 480;
const std::vector<double> kParams = {500, 500, 320, 240};  // PINHOLE fx fy cx cy

// Pixel (COLMAP convention: the projection itself) of X, false when not in the image.
bool Project(const CameraPose& pose, const Eigen::Vector3d& X, Eigen::Vector2d* uv) {
  const Eigen::Vector3d x = pose.R * X + pose.t;
  if (x.z() < 0.1) return false;
  *uv = Eigen::Vector2d(kParams[0] * x.x() / x.z() + kParams[2],
                        kParams[1] * x.y() / x.z() + kParams[3]);
  return uv->x() >= 0 && uv->x() < kWidth && uv->y() >= 0 && uv->y() < kHeight;
}

// A generated scene without images: 600 points in a box in front of 4 reference cameras
// (PINHOLE 640x480, f 500) whose keypoints are the points' projections (plus a few
// keypoints without a point), in a database and in a triangulated reference model with
// the database's ids. Queries and matches are added by the test.
class SyntheticScene {
 public:
  struct View {
    std::string name;
    image_t image_id = 0;
    CameraPose pose;
    std::vector<int> point_of_keypoint;  // generated point index, -1 for a random keypoint
  };

  explicit SyntheticScene(const std::string& dir, uint32_t seed = 5)
      : dir_(dir), db_path_((fs::path(dir) / "database.db").string()), rng_(seed) {
    std::uniform_real_distribution<double> ux(-4.5, 4.5), uy(-3.5, 3.5), uz(4, 9);
    for (int i = 0; i < 600; ++i) {
      const double x = ux(rng_), y = uy(rng_), z = uz(rng_);  // in this order
      points_.emplace_back(x, y, z);
    }
    db_ = Database::Open(db_path_);
    const std::vector<Eigen::Vector3d> centers = {
        {-0.8, 0, 0}, {-0.3, 0.2, 0}, {0.3, -0.2, 0}, {0.8, 0, 0.1}};
    const std::vector<Eigen::Matrix3d> rotations = {
        test::SmallRotation(3, -2, 0), test::SmallRotation(1, 2, 1),
        test::SmallRotation(-1, -1, -1), test::SmallRotation(-3, 1, 0.5)};
    for (int r = 0; r < 4; ++r) {
      View v;
      v.name = "db/ref" + std::to_string(r) + ".png";
      v.image_id = 11 + r;  // not 1..n: the model must carry the database's ids
      v.pose = test::PoseFromCenter(rotations[r], centers[r]);
      WriteView(&v, /*noise_px=*/0, /*num_random=*/20);
      references_.push_back(v);
    }
    // The model: a point is triangulated when at least two references see it.
    std::map<int, std::vector<std::pair<uint32_t, uint32_t>>> tracks;
    for (const View& v : references_)
      for (size_t k = 0; k < v.point_of_keypoint.size(); ++k)
        if (v.point_of_keypoint[k] >= 0)
          tracks[v.point_of_keypoint[k]].emplace_back(v.image_id, static_cast<uint32_t>(k));
    for (const auto& [p, track] : tracks) {
      if (track.size() < 2) continue;
      ModelPoint3D point;
      point.point3D_id = PointId(p);
      point.xyz = points_[p];
      point.track = track;
      model_.points3D[point.point3D_id] = point;
    }
    for (const View& v : references_) {
      ModelImage image;
      image.image_id = v.image_id;
      image.name = v.name;
      image.camera_id = db_->ReadImage(v.image_id)->camera_id;
      image.pose = v.pose;
      for (const FeatureKeypoint& kp : db_->ReadKeypoints(v.image_id)) image.points2D.emplace_back(kp.x, kp.y);
      for (int p : v.point_of_keypoint)
        image.point3D_ids.push_back(p >= 0 && model_.points3D.count(PointId(p)) ? PointId(p)
                                                                               : kInvalidPoint3DId);
      model_.images[image.image_id] = image;
      model_.cameras[image.camera_id] =
          ModelCamera{image.camera_id, kPinhole, kWidth, kHeight, kParams};
    }
    model_.CheckConsistency("synthetic scene");
  }

  // A query whose keypoints are the projections of the points plus noise, and random ones.
  int AddQuery(const std::string& name, const CameraPose& pose, double noise_px = 0.3,
               int num_random = 80) {
    View v;
    v.name = name;
    v.image_id = 21 + static_cast<image_t>(queries_.size());
    v.pose = pose;
    WriteView(&v, noise_px, num_random);
    queries_.push_back(v);
    return static_cast<int>(queries_.size()) - 1;
  }

  // A query image in the database without keypoints: no keypoints row at all, or (as
  // hddnet_colmap and COLMAP write for a blank image) an empty one.
  int AddQueryWithoutKeypoints(const std::string& name, bool empty_row) {
    View v;
    v.name = name;
    v.image_id = 21 + static_cast<image_t>(queries_.size());
    Camera camera;
    camera.model_id = kPinhole;
    camera.width = kWidth;
    camera.height = kHeight;
    camera.params = kParams;
    ImageRecord record;
    record.image_id = v.image_id;
    record.name = v.name;
    record.camera_id = db_->WriteCamera(camera);
    db_->WriteImage(record, /*use_image_id=*/true);
    if (empty_row) db_->WriteKeypoints(v.image_id, FeatureKeypoints());
    queries_.push_back(v);
    return static_cast<int>(queries_.size()) - 1;
  }

  // The true matches of query q and reference r (the keypoints of one point).
  FeatureMatches TrueMatches(int q, int r) const {
    std::map<int, uint32_t> ref_keypoint;
    const View& ref = references_[r];
    for (size_t k = 0; k < ref.point_of_keypoint.size(); ++k)
      if (ref.point_of_keypoint[k] >= 0) ref_keypoint[ref.point_of_keypoint[k]] = k;
    FeatureMatches out;
    const View& query = queries_[q];
    for (size_t k = 0; k < query.point_of_keypoint.size(); ++k) {
      const auto it = ref_keypoint.find(query.point_of_keypoint[k]);
      if (it != ref_keypoint.end()) out.emplace_back(static_cast<uint32_t>(k), it->second);
    }
    return out;
  }

  // `matches` plus wrong ones (wrong_fraction of the result), shuffled.
  FeatureMatches WithWrongMatches(int q, int r, const FeatureMatches& matches,
                                  double wrong_fraction) {
    std::set<FeatureMatch> all(matches.begin(), matches.end());
    const size_t num_wrong = static_cast<size_t>(
        std::lround(matches.size() * wrong_fraction / (1 - wrong_fraction)));
    const View& query = queries_[q];
    const View& ref = references_[r];
    std::uniform_int_distribution<uint32_t> uq(0, query.point_of_keypoint.size() - 1);
    std::uniform_int_distribution<uint32_t> ur(0, ref.point_of_keypoint.size() - 1);
    size_t added = 0;
    while (added < num_wrong) {
      const uint32_t a = uq(rng_), b = ur(rng_);
      const FeatureMatch m(a, b);
      const int pq = query.point_of_keypoint[m.first], pr = ref.point_of_keypoint[m.second];
      if ((pq >= 0 && pq == pr) || !all.insert(m).second) continue;
      ++added;
    }
    FeatureMatches out(all.begin(), all.end());
    std::shuffle(out.begin(), out.end(), rng_);
    return out;
  }

  void WriteMatches(int q, int r, const FeatureMatches& matches) {
    db_->WriteMatches(queries_[q].image_id, references_[r].image_id, matches);
  }
  // Query q matched with every reference: the true matches, plus wrong ones when
  // wrong_fraction > 0.
  void MatchAllReferences(int q, double wrong_fraction) {
    for (size_t r = 0; r < references_.size(); ++r) {
      const int ri = static_cast<int>(r);
      WriteMatches(q, ri, wrong_fraction > 0
                              ? WithWrongMatches(q, ri, TrueMatches(q, ri), wrong_fraction)
                              : TrueMatches(q, ri));
    }
  }
  void WriteInlierMatches(int q, int r, const FeatureMatches& inliers) {
    TwoViewGeometry g;
    g.config = kTwoViewCalibrated;
    g.inlier_matches = inliers;
    db_->WriteTwoViewGeometry(queries_[q].image_id, references_[r].image_id, g);
  }

  // Expected distinct 2D-3D correspondences of query q from `matches` per reference, and
  // how many of them are true.
  std::pair<int, int> CountCorrespondences(int q, const std::map<int, FeatureMatches>& matches) const {
    std::set<std::pair<uint32_t, point3D_t>> distinct;
    int num_true = 0;
    for (const auto& [r, ms] : matches) {
      const ModelImage& image = model_.images.at(references_[r].image_id);
      for (const FeatureMatch& m : ms) {
        const point3D_t id = image.point3D_ids[m.second];
        if (id == kInvalidPoint3DId || !distinct.insert({m.first, id}).second) continue;
        num_true += PointId(queries_[q].point_of_keypoint[m.first]) == id;
      }
    }
    return {static_cast<int>(distinct.size()), num_true};
  }

  LocalizationQuery Query(int q) const { return {queries_[q].name, kPinhole, kParams}; }
  std::vector<std::pair<std::string, std::string>> PairsWithAll(int q) const {
    std::vector<std::pair<std::string, std::string>> pairs;
    for (const View& r : references_) pairs.emplace_back(queries_[q].name, r.name);
    return pairs;
  }

  // Closes the writer: the localiser opens the database itself.
  void Close() { db_.reset(); }
  Database& database() { return *db_; }

  const std::string& dir() const { return dir_; }  // the test's folder, for other files
  const std::string& db_path() const { return db_path_; }
  const Reconstruction& model() const { return model_; }
  Reconstruction& mutable_model() { return model_; }
  const View& reference(int r) const { return references_[r]; }
  const View& query(int q) const { return queries_[q]; }

 private:
  static point3D_t PointId(int p) { return p < 0 ? kInvalidPoint3DId : 1000 + 3 * p; }

  // Writes the view's camera, image and keypoints (in shuffled order) to the database.
  void WriteView(View* v, double noise_px, int num_random) {
    std::normal_distribution<double> noise(0, noise_px > 0 ? noise_px : 1.0);
    std::uniform_real_distribution<double> ux(0, kWidth), uy(0, kHeight);
    std::vector<std::pair<Eigen::Vector2d, int>> kps;
    for (int p = 0; p < static_cast<int>(points_.size()); ++p) {
      Eigen::Vector2d uv;
      if (!Project(v->pose, points_[p], &uv)) continue;
      if (noise_px > 0) {
        const double dx = noise(rng_), dy = noise(rng_);
        uv += Eigen::Vector2d(dx, dy);
      }
      kps.emplace_back(uv, p);
    }
    for (int i = 0; i < num_random; ++i) {
      const double x = ux(rng_), y = uy(rng_);
      kps.emplace_back(Eigen::Vector2d(x, y), -1);
    }
    std::shuffle(kps.begin(), kps.end(), rng_);
    Camera camera;
    camera.model_id = kPinhole;
    camera.width = kWidth;
    camera.height = kHeight;
    camera.params = kParams;
    ImageRecord record;
    record.image_id = v->image_id;
    record.name = v->name;
    record.camera_id = db_->WriteCamera(camera);
    db_->WriteImage(record, /*use_image_id=*/true);
    FeatureKeypoints keypoints;
    for (const auto& [uv, p] : kps) {
      FeatureKeypoint kp;
      kp.x = static_cast<float>(uv.x());
      kp.y = static_cast<float>(uv.y());
      keypoints.push_back(kp);
      v->point_of_keypoint.push_back(p);
    }
    db_->WriteKeypoints(v->image_id, keypoints);
  }

  std::string dir_, db_path_;
  std::mt19937 rng_;
  std::vector<Eigen::Vector3d> points_;
  std::unique_ptr<Database> db_;
  Reconstruction model_;
  std::vector<View> references_, queries_;
};

CameraPose QueryPose0() {
  return test::PoseFromCenter(test::SmallRotation(4, -2, 1), Eigen::Vector3d(0.1, 0.05, -0.3));
}
CameraPose QueryPose1() {
  return test::PoseFromCenter(test::SmallRotation(-5, 3, -2), Eigen::Vector3d(-0.4, -0.1, 0.2));
}

void ExpectNearPose(const CameraPose& estimated, const CameraPose& truth, double max_deg,
                    double max_center) {
  EXPECT_LT(test::RotationDifferenceDeg(estimated.R, truth.R), max_deg);
  EXPECT_LT((estimated.Center() - truth.Center()).norm(), max_center);
}

void ExpectSamePose(const CameraPose& a, const CameraPose& b) {
  for (int i = 0; i < 9; ++i) EXPECT_EQ(a.R(i), b.R(i)) << "R(" << i << ")";
  for (int i = 0; i < 3; ++i) EXPECT_EQ(a.t(i), b.t(i)) << "t(" << i << ")";
}

void ExpectSameResult(const QueryResult& a, const QueryResult& b) {
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.localized, b.localized);
  ExpectSamePose(a.pose, b.pose);
  EXPECT_EQ(a.fallback_image, b.fallback_image);
  EXPECT_EQ(a.failure, b.failure);
  EXPECT_EQ(a.num_pairs, b.num_pairs);
  EXPECT_EQ(a.num_matches, b.num_matches);
  EXPECT_EQ(a.num_correspondences, b.num_correspondences);
  EXPECT_EQ(a.num_inliers, b.num_inliers);
  EXPECT_EQ(a.mean_inlier_error, b.mean_inlier_error);
  EXPECT_EQ(a.num_trials, b.num_trials);
}

LocalizerOptions Options(const std::string& match_source = "auto", int num_threads = 1) {
  LocalizerOptions o;
  o.match_source = match_source;
  o.num_threads = num_threads;
  return o;
}

TEST(LocalizerTest, LocalizesQueryOfKnownPoseFromRawMatchesWithOutliers) {
  SyntheticScene scene(test::TestDir("localization_localizer"));
  const int q = scene.AddQuery("query/q0.jpg", QueryPose0());
  std::map<int, FeatureMatches> raw;
  int num_matches = 0;
  for (int r = 0; r < 4; ++r) {
    const FeatureMatches truth = scene.TrueMatches(q, r);
    ASSERT_GT(truth.size(), 100u) << "the generated scene should overlap";
    raw[r] = scene.WithWrongMatches(q, r, truth, 0.3);
    scene.WriteMatches(q, r, raw[r]);
    num_matches += static_cast<int>(raw[r].size());
  }
  scene.Close();
  const auto [num_correspondences, num_true] = scene.CountCorrespondences(q, raw);
  ASSERT_GT(num_true, 200);

  const std::vector<QueryResult> results = LocalizeQueries(
      scene.db_path(), scene.model(), {scene.Query(q)}, scene.PairsWithAll(q), Options());
  ASSERT_EQ(results.size(), 1u);
  const QueryResult& r = results[0];
  EXPECT_EQ(r.name, "query/q0.jpg");
  ASSERT_TRUE(r.localized) << r.failure;
  EXPECT_EQ(r.failure, "");
  EXPECT_EQ(r.fallback_image, "");
  ExpectNearPose(r.pose, scene.query(q).pose, 0.5, 0.02);
  EXPECT_EQ(r.num_pairs, 4);
  EXPECT_EQ(r.num_matches, num_matches);
  EXPECT_EQ(r.num_correspondences, num_correspondences);
  // Every true correspondence (0.3 px noise, 12 px threshold) and at most a few wrong ones
  // that happen to fall near the projection of their point.
  EXPECT_GE(r.num_inliers, num_true - 2);
  EXPECT_LE(r.num_inliers, num_true + 10);
  EXPECT_GT(r.num_trials, 0);
  EXPECT_GT(r.mean_inlier_error, 0);
  EXPECT_LT(r.mean_inlier_error, 1.0);
  EXPECT_GE(r.seconds, 0);

  // match_source "raw" reads the same matches table.
  const QueryResult raw_result = LocalizeQueries(scene.db_path(), scene.model(), {scene.Query(q)},
                                                 scene.PairsWithAll(q), Options("raw"))[0];
  ExpectSameResult(raw_result, r);
  // The reference model is not modified (it is const, but its contents must be intact).
  EXPECT_EQ(scene.model().images.size(), 4u);
}

TEST(LocalizerTest, VerifiedMatchesComeFromTwoViewGeometryInliers) {
  SyntheticScene scene(test::TestDir("localization_localizer"));
  const int q = scene.AddQuery("query/q0.jpg", QueryPose0());
  std::map<int, FeatureMatches> raw, verified;
  int num_raw = 0, num_verified = 0;
  for (int r = 0; r < 4; ++r) {
    verified[r] = scene.TrueMatches(q, r);
    raw[r] = scene.WithWrongMatches(q, r, verified[r], 0.3);
    scene.WriteMatches(q, r, raw[r]);
    scene.WriteInlierMatches(q, r, verified[r]);
    num_raw += static_cast<int>(raw[r].size());
    num_verified += static_cast<int>(verified[r].size());
  }
  scene.Close();
  const auto [num_correspondences, num_true] = scene.CountCorrespondences(q, verified);
  ASSERT_EQ(num_correspondences, num_true);
  const auto [num_raw_correspondences, num_raw_true] = scene.CountCorrespondences(q, raw);
  ASSERT_EQ(num_raw_true, num_true);

  for (const std::string source : {"verified", "auto"}) {
    SCOPED_TRACE(source);
    const QueryResult r = LocalizeQueries(scene.db_path(), scene.model(), {scene.Query(q)},
                                          scene.PairsWithAll(q), Options(source))[0];
    ASSERT_TRUE(r.localized) << r.failure;
    EXPECT_EQ(r.num_pairs, 4);
    EXPECT_EQ(r.num_matches, num_verified);
    EXPECT_EQ(r.num_correspondences, num_correspondences);
    EXPECT_EQ(r.num_inliers, num_correspondences);  // all of them true
    ExpectNearPose(r.pose, scene.query(q).pose, 0.5, 0.02);
  }
  const QueryResult r = LocalizeQueries(scene.db_path(), scene.model(), {scene.Query(q)},
                                        scene.PairsWithAll(q), Options("raw"))[0];
  ASSERT_TRUE(r.localized) << r.failure;
  EXPECT_EQ(r.num_matches, num_raw);
  EXPECT_EQ(r.num_correspondences, num_raw_correspondences);
}

TEST(LocalizerTest, VerifiedWithoutGeometryRowsGivesNoCorrespondencesAndFallback) {
  SyntheticScene scene(test::TestDir("localization_localizer"));
  const int q = scene.AddQuery("query/q0.jpg", QueryPose0());
  scene.MatchAllReferences(q, 0);
  scene.Close();
  const QueryResult r = LocalizeQueries(scene.db_path(), scene.model(), {scene.Query(q)},
                                        scene.PairsWithAll(q), Options("verified"))[0];
  EXPECT_FALSE(r.localized);
  EXPECT_EQ(r.num_pairs, 0);
  EXPECT_EQ(r.num_matches, 0);
  EXPECT_EQ(r.num_correspondences, 0);
  EXPECT_FALSE(r.failure.empty());
  const ModelImage* fallback = scene.model().FindImageWithName(r.fallback_image);
  ASSERT_NE(fallback, nullptr) << "fallback '" << r.fallback_image << "'";
  ExpectSamePose(r.pose, fallback->pose);

  // The same database with "auto" uses the raw matches (no geometry rows) and localises.
  const QueryResult a = LocalizeQueries(scene.db_path(), scene.model(), {scene.Query(q)},
                                        scene.PairsWithAll(q), Options("auto"))[0];
  EXPECT_TRUE(a.localized) << a.failure;
}

// Query 0 localisable, query 1 with a handful of matches to reference 2 only (pairs with
// every reference), query 2 with keypoints but no pairs at all.
class FallbackTest : public ::testing::Test {
 protected:
  void SetUp() override {
    scene_ = std::make_unique<SyntheticScene>(test::TestDir("localization_localizer"));
    SyntheticScene& s = *scene_;
    s.AddQuery("query/q0.jpg", QueryPose0());
    s.AddQuery("query/q1.jpg", QueryPose1());
    s.AddQuery("query/q2.jpg", QueryPose1());
    s.MatchAllReferences(0, 0.3);
    FeatureMatches few;
    const ModelImage& ref2 = s.model().images.at(s.reference(2).image_id);
    for (const FeatureMatch& m : s.TrueMatches(1, 2))
      if (few.size() < 5 && ref2.point3D_ids[m.second] != kInvalidPoint3DId) few.push_back(m);
    ASSERT_EQ(few.size(), 5u);
    s.WriteMatches(1, 2, few);
    s.Close();
    queries_ = {s.Query(0), s.Query(1), s.Query(2)};
    pairs_ = s.PairsWithAll(0);
    for (const auto& p : s.PairsWithAll(1)) pairs_.push_back(p);
  }
  std::unique_ptr<SyntheticScene> scene_;
  std::vector<LocalizationQuery> queries_;
  std::vector<std::pair<std::string, std::string>> pairs_;
};

TEST_F(FallbackTest, QueryWithoutEnoughMatchesGetsBestReferencePoseAndFlag) {
  const std::vector<QueryResult> results =
      LocalizeQueries(scene_->db_path(), scene_->model(), queries_, pairs_, Options());
  ASSERT_EQ(results.size(), 3u);
  EXPECT_EQ(results[0].name, "query/q0.jpg");
  EXPECT_EQ(results[1].name, "query/q1.jpg");
  EXPECT_EQ(results[2].name, "query/q2.jpg");
  EXPECT_TRUE(results[0].localized) << results[0].failure;

  const QueryResult& few = results[1];
  EXPECT_FALSE(few.localized);
  EXPECT_FALSE(few.failure.empty());
  EXPECT_EQ(few.fallback_image, scene_->reference(2).name);  // the most matches
  ExpectSamePose(few.pose, scene_->reference(2).pose);
  EXPECT_EQ(few.num_pairs, 1);
  EXPECT_EQ(few.num_matches, 5);
  EXPECT_EQ(few.num_correspondences, 5);

  const QueryResult& none = results[2];
  EXPECT_FALSE(none.localized);
  EXPECT_FALSE(none.failure.empty());
  EXPECT_EQ(none.num_pairs, 0);
  EXPECT_EQ(none.num_matches, 0);
  EXPECT_EQ(none.num_correspondences, 0);
  const ModelImage* fallback = scene_->model().FindImageWithName(none.fallback_image);
  ASSERT_NE(fallback, nullptr) << "fallback '" << none.fallback_image << "'";
  ExpectSamePose(none.pose, fallback->pose);
}

TEST_F(FallbackTest, ResultsFileHasOneLinePerQueryInOrderAndReportMarksFallbacks) {
  const std::vector<QueryResult> results =
      LocalizeQueries(scene_->db_path(), scene_->model(), queries_, pairs_, Options());
  const std::string dir = scene_->dir();
  const std::string poses_path = (fs::path(dir) / "poses.txt").string();
  const std::string report_path = (fs::path(dir) / "report.tsv").string();
  WriteLocalizationResults(results, poses_path, report_path);

  const PoseList poses = ReadPoseFile(poses_path);
  ASSERT_EQ(poses.size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(poses[i].first, queries_[i].name);
    EXPECT_LT((poses[i].second.R - results[i].pose.R).norm(), 1e-12);
    EXPECT_LT((poses[i].second.t - results[i].pose.t).norm(), 1e-12);
  }
  const std::vector<std::string> lines = test::DataLines(test::ReadText(report_path));
  ASSERT_EQ(lines.size(), 3u);
  const std::vector<std::string> expected_status = {"localized", "fallback", "fallback"};
  for (size_t i = 0; i < 3; ++i) {
    const std::vector<std::string> f = test::SplitTabs(lines[i]);
    ASSERT_GE(f.size(), 3u) << lines[i];
    EXPECT_EQ(f[0], queries_[i].name);
    EXPECT_EQ(f[1], expected_status[i]);
    EXPECT_EQ(f[2], i == 0 ? std::string("-") : results[i].fallback_image);
  }
  // Without a report path only the poses are written.
  const std::string poses2 = (fs::path(dir) / "poses2.txt").string();
  WriteLocalizationResults(results, poses2, "");
  EXPECT_EQ(test::ReadText(poses2), test::ReadText(poses_path));
}

TEST_F(FallbackTest, DeterministicAndIndependentOfThreadCount) {
  const auto once = LocalizeQueries(scene_->db_path(), scene_->model(), queries_, pairs_, Options("auto", 1));
  const auto twice = LocalizeQueries(scene_->db_path(), scene_->model(), queries_, pairs_, Options("auto", 1));
  const auto threads = LocalizeQueries(scene_->db_path(), scene_->model(), queries_, pairs_, Options("auto", 2));
  ASSERT_EQ(once.size(), 3u);
  ASSERT_EQ(twice.size(), 3u);
  ASSERT_EQ(threads.size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    SCOPED_TRACE(queries_[i].name);
    ExpectSameResult(once[i], twice[i]);
    ExpectSameResult(once[i], threads[i]);
  }
}

TEST(LocalizerTest, TwoLocalisableQueriesOnTwoThreadsMatchOneThread) {
  SyntheticScene scene(test::TestDir("localization_localizer"));
  scene.AddQuery("query/a.jpg", QueryPose0());
  scene.AddQuery("query/b.jpg", QueryPose1());
  std::vector<std::pair<std::string, std::string>> pairs;
  for (int q = 0; q < 2; ++q) {
    scene.MatchAllReferences(q, 0.3);
    for (const auto& p : scene.PairsWithAll(q)) pairs.push_back(p);
  }
  scene.Close();
  const std::vector<LocalizationQuery> queries = {scene.Query(0), scene.Query(1)};
  const auto one = LocalizeQueries(scene.db_path(), scene.model(), queries, pairs, Options("auto", 1));
  const auto two = LocalizeQueries(scene.db_path(), scene.model(), queries, pairs, Options("auto", 2));
  ASSERT_EQ(one.size(), 2u);
  ASSERT_EQ(two.size(), 2u);
  for (int q = 0; q < 2; ++q) {
    ASSERT_TRUE(one[q].localized) << one[q].failure;
    ExpectNearPose(one[q].pose, scene.query(q).pose, 0.5, 0.02);
    ExpectSameResult(one[q], two[q]);
  }
}

TEST(LocalizerTest, DuplicatePairsCountOnce) {
  SyntheticScene scene(test::TestDir("localization_localizer"));
  const int q = scene.AddQuery("query/q0.jpg", QueryPose0());
  scene.MatchAllReferences(q, 0.3);
  scene.Close();
  const auto pairs = scene.PairsWithAll(q);
  auto doubled = pairs;
  doubled.insert(doubled.end(), pairs.rbegin(), pairs.rend());
  const QueryResult once = LocalizeQueries(scene.db_path(), scene.model(), {scene.Query(q)}, pairs,
                                           Options())[0];
  const QueryResult twice = LocalizeQueries(scene.db_path(), scene.model(), {scene.Query(q)},
                                            doubled, Options())[0];
  ASSERT_TRUE(once.localized) << once.failure;
  ExpectSameResult(once, twice);
}

// localizer.h: "pairs of two reference images are ignored".
TEST(LocalizerTest, ReferenceReferencePairsAreIgnored) {
  SyntheticScene scene(test::TestDir("localization_localizer"));
  const int q = scene.AddQuery("query/q0.jpg", QueryPose0());
  scene.MatchAllReferences(q, 0.3);
  scene.Close();
  const auto pairs = scene.PairsWithAll(q);
  auto with_references = pairs;
  with_references.insert(with_references.begin() + 1,
                         {scene.reference(0).name, scene.reference(1).name});
  with_references.emplace_back(scene.reference(3).name, scene.reference(2).name);
  const QueryResult base = LocalizeQueries(scene.db_path(), scene.model(), {scene.Query(q)}, pairs,
                                           Options())[0];
  std::vector<QueryResult> results;
  const std::string e = ErrorText([&] {
    results = LocalizeQueries(scene.db_path(), scene.model(), {scene.Query(q)}, with_references,
                              Options());
  });
  EXPECT_EQ(e, "") << "a reference-reference pair must be ignored, not an error";
  ASSERT_EQ(results.size(), 1u);
  ExpectSameResult(results[0], base);
}

// ---------------------------------------------------------------- bad input

TEST(LocalizerTest, ReadQueryPairsAcceptsEitherOrderAndSkipsReferencePairs) {
  SyntheticScene scene(test::TestDir("localization_localizer"));
  scene.AddQuery("query/q0.jpg", QueryPose0());
  scene.Close();
  const std::string dir = scene.dir();
  const std::string r0 = scene.reference(0).name, r1 = scene.reference(1).name;
  const std::string path = test::WriteText(dir + "/pairs.txt",
                                           "# query-reference pairs\n"
                                           "query/q0.jpg " + r0 + "\n"
                                           "\n" +
                                           r1 + " query/q0.jpg\n" +
                                           r0 + " " + r1 + "\n");
  const auto pairs = ReadQueryPairs(path, {scene.Query(0)}, scene.model());
  ASSERT_EQ(pairs.size(), 2u);
  EXPECT_EQ(pairs[0], std::make_pair(std::string("query/q0.jpg"), r0));
  EXPECT_EQ(pairs[1], std::make_pair(std::string("query/q0.jpg"), r1));
}

TEST(LocalizerTest, ReadQueryPairsErrorsNameFileAndLine) {
  SyntheticScene scene(test::TestDir("localization_localizer"));
  scene.AddQuery("query/q0.jpg", QueryPose0());
  scene.Close();
  const std::string dir = scene.dir();
  const std::string r0 = scene.reference(0).name;
  const std::vector<LocalizationQuery> queries = {scene.Query(0), {"query/q1.jpg", kPinhole, kParams}};

  const std::string unknown = test::WriteText(
      dir + "/unknown.txt", "query/q0.jpg " + r0 + "\n# comment\nquery/q0.jpg db/nope.png\n");
  std::string e = ErrorText([&] { ReadQueryPairs(unknown, queries, scene.model()); });
  EXPECT_NE(e.find(unknown), std::string::npos) << e;
  EXPECT_NE(e.find(":3"), std::string::npos) << e;
  EXPECT_NE(e.find("db/nope.png"), std::string::npos) << e;

  const std::string two_queries =
      test::WriteText(dir + "/two_queries.txt", "query/q0.jpg " + r0 + "\nquery/q0.jpg query/q1.jpg\n");
  e = ErrorText([&] { ReadQueryPairs(two_queries, queries, scene.model()); });
  EXPECT_NE(e.find(two_queries), std::string::npos) << e;
  EXPECT_NE(e.find(":2"), std::string::npos) << e;

  const std::string one_name = test::WriteText(dir + "/one_name.txt", "query/q0.jpg\n");
  e = ErrorText([&] { ReadQueryPairs(one_name, queries, scene.model()); });
  EXPECT_NE(e.find(one_name), std::string::npos) << e;
  EXPECT_NE(e.find(":1"), std::string::npos) << e;

  EXPECT_NE(ErrorText([&] { ReadQueryPairs(dir + "/missing.txt", queries, scene.model()); }), "");
}

TEST(LocalizerTest, ModelWithoutPointsIsAnError) {
  SyntheticScene scene(test::TestDir("localization_localizer"));
  const int q = scene.AddQuery("query/q0.jpg", QueryPose0());
  scene.MatchAllReferences(q, 0);
  scene.Close();
  Reconstruction empty = scene.model();
  empty.points3D.clear();
  for (auto& [id, image] : empty.images)
    std::fill(image.point3D_ids.begin(), image.point3D_ids.end(), kInvalidPoint3DId);
  const std::string e = ErrorText([&] {
    LocalizeQueries(scene.db_path(), empty, {scene.Query(q)}, scene.PairsWithAll(q), Options());
  });
  EXPECT_NE(e.find("point_triangulator"), std::string::npos) << e;
}

TEST(LocalizerTest, ReferenceKeypointCountDifferentFromDatabaseIsAnError) {
  SyntheticScene scene(test::TestDir("localization_localizer"));
  const int q = scene.AddQuery("query/q0.jpg", QueryPose0());
  scene.MatchAllReferences(q, 0);
  scene.Close();
  Reconstruction model = scene.model();
  ModelImage& ref1 = model.images.at(scene.reference(1).image_id);
  ref1.points2D.emplace_back(1, 1);
  ref1.point3D_ids.push_back(kInvalidPoint3DId);
  const std::string e = ErrorText([&] {
    LocalizeQueries(scene.db_path(), model, {scene.Query(q)}, scene.PairsWithAll(q), Options());
  });
  EXPECT_NE(e.find(scene.reference(1).name), std::string::npos) << e;
  EXPECT_NE(e.find("keypoints"), std::string::npos) << e;
}

// COLMAP's point_triangulator leaves a reference image without a verified pair with its
// pose and no 2D points: partial data, skipped and reported, not the mismatch error above.
TEST(LocalizerTest, ReferenceWithoutPointsInTheModelIsSkippedAndReported) {
  SyntheticScene scene(test::TestDir("localization_localizer"));
  const int q = scene.AddQuery("query/q0.jpg", QueryPose0());
  scene.MatchAllReferences(q, 0.2);
  scene.Close();
  Reconstruction model = scene.model();
  ModelImage& ref1 = model.images.at(scene.reference(1).image_id);
  ref1.points2D.clear();
  ref1.point3D_ids.clear();
  for (const int threads : {1, 2}) {
    SCOPED_TRACE(threads);
    std::vector<SkippedReference> skipped;
    const QueryResult r = LocalizeQueries(scene.db_path(), model, {scene.Query(q)},
                                          scene.PairsWithAll(q), Options("auto", threads),
                                          &skipped).at(0);
    ASSERT_EQ(skipped.size(), 1u);
    EXPECT_EQ(skipped[0].name, scene.reference(1).name);
    EXPECT_NE(skipped[0].reason.find("no 2D points"), std::string::npos) << skipped[0].reason;
    ASSERT_TRUE(r.localized) << r.failure;
    EXPECT_EQ(r.num_pairs, 3);  // the other three references
    ExpectNearPose(r.pose, scene.query(q).pose, 0.5, 0.02);
    // The report names it, in a comment line before the queries' lines.
    const std::string poses = (fs::path(scene.dir()) / "poses.txt").string();
    const std::string report = poses + ".report.tsv";
    WriteLocalizationResults({r}, poses, report, skipped);
    const std::string text = test::ReadText(report);
    EXPECT_NE(text.find("# skipped_reference\t" + scene.reference(1).name + "\tno 2D points"),
              std::string::npos) << text;
    EXPECT_EQ(test::DataLines(text).size(), 1u);
  }
  // Every paired reference without points: the fallback, and a reason that says why.
  for (auto& [id, image] : model.images) {
    image.points2D.clear();
    image.point3D_ids.clear();
  }
  std::vector<SkippedReference> skipped;
  const QueryResult r = LocalizeQueries(scene.db_path(), model, {scene.Query(q)},
                                        scene.PairsWithAll(q), Options(), &skipped).at(0);
  EXPECT_EQ(skipped.size(), 4u);
  EXPECT_FALSE(r.localized);
  EXPECT_NE(r.failure.find("no usable reference image (4"), std::string::npos) << r.failure;
  EXPECT_FALSE(r.fallback_image.empty());
}

TEST(LocalizerTest, QueryWithoutKeypointsGetsTheFallbackAndAReason) {
  SyntheticScene scene(test::TestDir("localization_localizer"));
  const int q = scene.AddQuery("query/q0.jpg", QueryPose0());
  scene.MatchAllReferences(q, 0);
  const int blank = scene.AddQueryWithoutKeypoints("query/blank.jpg", /*empty_row=*/true);
  const int failed = scene.AddQueryWithoutKeypoints("query/failed.jpg", /*empty_row=*/false);
  scene.Close();
  std::vector<std::pair<std::string, std::string>> pairs = scene.PairsWithAll(q);
  for (const int i : {blank, failed})
    for (const auto& p : scene.PairsWithAll(i)) pairs.push_back(p);
  const std::vector<QueryResult> results = LocalizeQueries(
      scene.db_path(), scene.model(), {scene.Query(q), scene.Query(blank), scene.Query(failed)},
      pairs, Options());
  ASSERT_EQ(results.size(), 3u);
  EXPECT_TRUE(results[0].localized) << results[0].failure;
  for (const int i : {1, 2}) {
    EXPECT_FALSE(results[i].localized);
    EXPECT_EQ(results[i].failure, "no keypoints in the database");
    EXPECT_FALSE(results[i].fallback_image.empty());
    EXPECT_EQ(results[i].num_correspondences, 0);
  }
}

TEST(LocalizerTest, QueryOrReferenceMissingFromDatabaseIsAnError) {
  SyntheticScene scene(test::TestDir("localization_localizer"));
  const int q = scene.AddQuery("query/q0.jpg", QueryPose0());
  scene.MatchAllReferences(q, 0);
  scene.Close();
  const LocalizationQuery ghost{"query/ghost.jpg", kPinhole, kParams};
  for (int threads : {1, 2}) {
    SCOPED_TRACE(threads);
    // With pairs and without.
    std::string e = ErrorText([&] {
      LocalizeQueries(scene.db_path(), scene.model(), {scene.Query(q), ghost},
                      {{"query/ghost.jpg", scene.reference(0).name}}, Options("auto", threads));
    });
    EXPECT_NE(e.find("query/ghost.jpg"), std::string::npos) << e;
    e = ErrorText([&] {
      LocalizeQueries(scene.db_path(), scene.model(), {ghost, scene.Query(q)}, scene.PairsWithAll(q),
                      Options("auto", threads));
    });
    EXPECT_NE(e.find("query/ghost.jpg"), std::string::npos) << e;
  }
  // A reference image of the model that the database lacks.
  Reconstruction model = scene.model();
  ModelImage extra = model.images.begin()->second;
  extra.image_id = 99;
  extra.name = "db/not_in_database.png";
  model.images[extra.image_id] = extra;
  const std::string e = ErrorText([&] {
    LocalizeQueries(scene.db_path(), model, {scene.Query(q)},
                    {{scene.query(q).name, "db/not_in_database.png"}}, Options());
  });
  EXPECT_NE(e.find("db/not_in_database.png"), std::string::npos) << e;
}

TEST(LocalizerTest, BadOptionsAreErrors) {
  LocalizerOptions o;
  o.match_source = "geometric";
  EXPECT_NE(ErrorText([&] { o.Check(); }).find("match_source"), std::string::npos);
  o = LocalizerOptions();
  o.num_threads = 0;
  EXPECT_NE(ErrorText([&] { o.Check(); }).find("num_threads"), std::string::npos);
  EXPECT_EQ(ErrorText([] { LocalizerOptions().Check(); }), "");
}

}  // namespace
}  // namespace hddnet
