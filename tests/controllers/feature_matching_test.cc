#include "controllers/feature_matching.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "controllers/feature_extraction.h"
#include "database/database.h"
#include "geometry/alignment.h"
#include "localization/reconstruction.h"
#include "sfm/mapper.h"
#include "synth/scene.h"
#include "testing/blob_model.h"
#include "util/error.h"
#include "testing/colmap.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

using testing::HaveColmap;

fs::path TestDir() {
  const fs::path d = fs::path(HDDNET_TEST_TMP_DIR) / "controllers_matching" /
                     ::testing::UnitTest::GetInstance()->current_test_info()->name();
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

FeatureDescriptors RandomUnit(int n, int dim, std::mt19937* rng) {
  std::normal_distribution<float> g;
  FeatureDescriptors d(n, dim);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < dim; ++j) d(i, j) = g(*rng);
    d.row(i).normalize();
  }
  return d;
}

// Writes an image with planted keypoints and descriptors (and its hddnet_features row).
image_t AddImage(Database* db, const std::string& name, const FeatureDescriptors& d) {
  Camera cam;
  cam.model_id = kSimplePinhole;
  cam.width = 100;
  cam.height = 100;
  cam.params = {100, 50, 50};
  ImageRecord r;
  r.name = name;
  r.camera_id = db->WriteCamera(cam);
  const image_t id = db->WriteImage(r);
  FeatureKeypoints k(d.rows());
  for (Eigen::Index i = 0; i < d.rows(); ++i) {
    k[i].x = 0.5f + i % 100;
    k[i].y = 0.5f + (i / 100) % 100;
  }
  db->WriteKeypoints(id, k);
  db->WriteDescriptors(id, d);
  FeatureRecord rec;
  rec.image_id = id;
  rec.descriptor_dim = static_cast<int>(d.cols());
  rec.num_keypoints = static_cast<int>(d.rows());
  rec.model_hash = "test";
  db->WriteFeatureRecord(rec);
  return id;
}

// Image "b" holds a shuffled, noisy copy of 200 of "a"'s 300 descriptors plus 100 others:
// the matcher must find exactly the planted correspondences, in the order asked for,
// whatever the id order.
class PlantedMatchingTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = TestDir();
    o_.database_path = (dir_ / "db.db").string();
    o_.skip_geometric_verification = true;
    o_.matching.num_threads = 2;
    std::mt19937 rng(1);
    const FeatureDescriptors a = RandomUnit(300, 64, &rng);
    FeatureDescriptors b = RandomUnit(300, 64, &rng);
    std::vector<int> perm(300);
    for (int i = 0; i < 300; ++i) perm[i] = i;
    std::shuffle(perm.begin(), perm.end(), rng);
    std::normal_distribution<float> g;
    for (int i = 0; i < 200; ++i) {  // a's row i is b's row perm[i]
      for (int j = 0; j < 64; ++j) b(perm[i], j) = a(i, j) + 0.02f * g(rng);
      b.row(perm[i]).normalize();
      truth_.emplace_back(i, perm[i]);
    }
    std::sort(truth_.begin(), truth_.end());
    auto db = Database::Open(o_.database_path);
    id_b_ = AddImage(db.get(), "b.png", b);  // the smaller id
    id_a_ = AddImage(db.get(), "a.png", a);
    id_c_ = AddImage(db.get(), "c.png", RandomUnit(300, 64, &rng));  // unrelated
  }
  fs::path dir_;
  FeatureMatchingOptions o_;
  FeatureMatches truth_;
  image_t id_a_ = 0, id_b_ = 0, id_c_ = 0;
  std::ostringstream log_;
};

TEST_F(PlantedMatchingTest, FindsThePlantedCorrespondencesInBothIdOrders) {
  ASSERT_GT(id_a_, id_b_);
  const auto s = MatchImagePairs(o_, {{id_a_, id_b_}, {id_b_, id_a_}, {id_a_, id_c_}}, log_);
  EXPECT_EQ(s.num_pairs, 2);
  EXPECT_EQ(s.num_duplicate_pairs, 1);
  EXPECT_EQ(s.num_matched, 1);
  EXPECT_EQ(s.num_too_few, 1);
  auto db = Database::Open(o_.database_path);
  // Asked as (a, b): indices of a first, although a has the larger id.
  EXPECT_EQ(db->ReadMatches(id_a_, id_b_), truth_);
  FeatureMatches swapped;
  for (const auto& m : truth_) swapped.emplace_back(m.second, m.first);
  std::sort(swapped.begin(), swapped.end());
  FeatureMatches read = db->ReadMatches(id_b_, id_a_);
  std::sort(read.begin(), read.end());
  EXPECT_EQ(read, swapped);
  // Random descriptors: a row for the pair, empty (COLMAP then never matches it itself).
  EXPECT_TRUE(db->ExistsMatches(id_a_, id_c_));
  EXPECT_TRUE(db->ReadMatches(id_a_, id_c_).empty());
  EXPECT_FALSE(db->ExistsMatches(id_b_, id_c_));
}

TEST_F(PlantedMatchingTest, RerunSkipsDonePairs) {
  auto s = RunExhaustiveMatching(o_, log_);
  EXPECT_EQ(s.num_pairs, 3);
  EXPECT_EQ(s.num_matched + s.num_too_few, 3);
  s = RunExhaustiveMatching(o_, log_);
  EXPECT_EQ(s.num_already_done, 3);
  EXPECT_EQ(s.num_matched + s.num_too_few, 0);
  EXPECT_EQ(Database::Open(o_.database_path)->ReadMatches(id_a_, id_b_), truth_);
}

TEST_F(PlantedMatchingTest, MinNumMatchesAndRatioOptions) {
  o_.min_num_matches = 201;  // one more than the planted matches
  auto s = MatchImagePairs(o_, {{id_a_, id_b_}}, log_);
  EXPECT_EQ(s.num_too_few, 1);
  EXPECT_TRUE(Database::Open(o_.database_path)->ReadMatches(id_a_, id_b_).empty());
  FeatureMatchingOptions bad = o_;
  bad.min_num_matches = -1;
  EXPECT_THROW(bad.Check(), Error);
  bad = o_;
  bad.matching.max_ratio = 1.5;
  EXPECT_THROW(MatchImagePairs(bad, {{id_a_, id_b_}}, log_), Error);
}

TEST_F(PlantedMatchingTest, ListWithMissingNamesMatchesTheRest) {
  std::ofstream(dir_ / "pairs.txt") << "a.png b.png\nb.png a.png\na.png ghost.png\n";
  const auto s = RunListMatching(o_, (dir_ / "pairs.txt").string(), log_);
  EXPECT_EQ(s.missing_names, std::vector<std::string>{"ghost.png"});
  EXPECT_FALSE(s.Complete());
  EXPECT_EQ(s.num_matched, 1);
  EXPECT_EQ(s.num_duplicate_pairs, 1);
  EXPECT_NE(log_.str().find("'ghost.png' is not in the database"), std::string::npos) << log_.str();
  EXPECT_EQ(Database::Open(o_.database_path)->ReadMatches(id_a_, id_b_), truth_);
}

TEST_F(PlantedMatchingTest, ImagesWithoutHddnetFeaturesAreRefused) {
  {
    auto db = Database::Open(o_.database_path);
    Camera cam;
    cam.model_id = kSimplePinhole;
    cam.width = cam.height = 10;
    cam.params = {10, 5, 5};
    ImageRecord r;
    r.name = "sift.png";
    r.camera_id = db->WriteCamera(cam);
    db->WriteImage(r);
  }
  try {
    RunExhaustiveMatching(o_, log_);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'sift.png'"), std::string::npos) << e.what();
  }
  EXPECT_EQ(Database::Open(o_.database_path)->NumMatchesRows(), 0u);  // nothing written
}

// Random-feature descriptors of a 3D point (random Fourier features of a Gaussian kernel,
// sigma in world units): keypoints on the same surface point get nearly equal descriptors,
// others nearly orthogonal ones. A stand-in for a trained descriptor (the test model's
// descriptor has random weights and cannot match).
FeatureDescriptors PlantedDescriptors(const synth::Scene& scene, const synth::SceneCamera& camera,
                                      const FeatureKeypoints& kps, int dim, double sigma) {
  std::mt19937 rng(42);  // the same features for every image
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> u(0, 2 * M_PI);
  Eigen::MatrixXd W(dim, 3);
  Eigen::VectorXd b(dim);
  for (int i = 0; i < dim; ++i) {
    W.row(i) = Eigen::Vector3d(g(rng), g(rng), g(rng)) / sigma;
    b(i) = u(rng);
  }
  std::mt19937 noise(static_cast<uint32_t>(camera.t.norm() * 1000));
  FeatureDescriptors d(kps.size(), dim);
  for (size_t k = 0; k < kps.size(); ++k) {
    const synth::RayHit hit = synth::CastRay(scene, camera, Eigen::Vector2d(kps[k].x, kps[k].y));
    if (hit.quad < 0) {
      for (int i = 0; i < dim; ++i) d(k, i) = static_cast<float>(g(noise));
    } else {
      const Eigen::VectorXd f = ((W * hit.point) + b).array().cos();
      d.row(k) = f.cast<float>().transpose();
    }
    d.row(k).normalize();
  }
  return d;
}

// The whole pipeline on a generated scene: HDD-Net extraction (test detector), descriptors
// planted from the ground truth, our exhaustive matcher, COLMAP's verifier, COLMAP's
// mapper: every image registered, cameras where the truth says.
TEST(FeatureMatchingPipeline, ExtractionMatchingMapperRegistersAllImages) {
  if (!HaveColmap()) GTEST_SKIP() << "colmap not found";
  const fs::path dir = TestDir();
  synth::SceneOptions so;
  so.num_images = 5;
  so.width = 320;
  so.height = 240;
  so.focal = 280;
  const synth::Scene scene = synth::BuildScene(so);
  synth::WriteScene(synth::RenderScene(scene), dir.string());

  FeatureExtractionOptions eo;
  eo.database_path = (dir / "db.db").string();
  eo.image_path = (dir / "images").string();
  eo.extraction.model_path = (dir / "blob.hddnet").string();
  testing::WriteBlobDetectorModel(eo.extraction.model_path);
  eo.extraction.allow_untrained_model = true;
  eo.extraction.num_threads = 2;
  eo.extraction.max_num_features = 600;
  eo.extraction.num_levels_down = 2;
  eo.extraction.num_levels_up = 0;  // the up level alone costs twice the image
  eo.extraction.nms_size = 5;
  eo.extraction.border_size = 8;
  eo.reader.camera_model = "PINHOLE";
  eo.reader.single_camera = true;
  eo.reader.camera_params = "280,280,160,120";
  std::ostringstream log;
  ASSERT_TRUE(RunFeatureExtraction(eo, log).Complete()) << log.str();

  {  // Replace the random-weight descriptors by planted ones.
    auto db = Database::Open(eo.database_path);
    for (const auto& camera : scene.cameras) {
      const auto image = db->ReadImageWithName(camera.name);
      ASSERT_TRUE(image) << camera.name;
      const FeatureKeypoints kps = db->ReadKeypoints(image->image_id);
      ASSERT_GT(kps.size(), 100u) << camera.name;
      FeatureRecord rec = *db->ReadFeatureRecord(image->image_id);
      const FeatureDescriptors d = PlantedDescriptors(scene, camera, kps, rec.descriptor_dim, 0.04);
      db->DeleteFeatures(image->image_id);
      db->WriteKeypoints(image->image_id, kps);
      db->WriteDescriptors(image->image_id, d);
      db->WriteFeatureRecord(rec);
    }
  }

  FeatureMatchingOptions mo;
  mo.database_path = eo.database_path;
  mo.matching.num_threads = 2;
  mo.verification.colmap_executable = COLMAP_EXECUTABLE;
  mo.verification.num_threads = 2;
  const FeatureMatchingSummary ms = RunExhaustiveMatching(mo, log);
  EXPECT_EQ(ms.num_pairs, 10);
  EXPECT_TRUE(ms.verified);
  EXPECT_GE(ms.num_inlier_pairs, 7) << log.str();
  EXPECT_GT(ms.num_inlier_matches, 7 * 50);

  MapperOptions mapper;
  mapper.database_path = eo.database_path;
  mapper.image_path = eo.image_path;
  mapper.output_path = (dir / "sparse").string();
  mapper.colmap_executable = COLMAP_EXECUTABLE;
  mapper.num_threads = 2;
  mapper.extra_args = {"--Mapper.ba_refine_focal_length", "0", "--Mapper.ba_refine_principal_point",
                       "0", "--Mapper.ba_refine_extra_params", "0"};
  const MapperResult mr = RunMapper(mapper);
  ASSERT_NE(mr.Best(), nullptr);
  EXPECT_EQ(mr.Best()->registered_images, 5);
  EXPECT_GT(mr.Best()->points, 100);
  EXPECT_LT(mr.Best()->mean_reprojection_error, 1.0);

  const PoseErrors pe = ComputePoseErrors(
      ReadModelPoses(mr.Best()->path),
      ReadGroundTruthPoses((dir / "sparse_gt").string()));
  EXPECT_EQ(pe.num_compared, 5);
  EXPECT_LT(pe.median_relative_position_error, 0.01);
  EXPECT_LT(pe.median_rotation_error_deg, 0.5);
  std::cout << "registered " << mr.Best()->registered_images << ", points " << mr.Best()->points
            << ", median position error " << 100 * pe.median_relative_position_error
            << " % of the scene, rotation " << pe.median_rotation_error_deg << " deg\n";
}

}  // namespace
}  // namespace hddnet
