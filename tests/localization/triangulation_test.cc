// BuildEmptyReferenceModel and ReadReferenceImages (triangulation.h), and the pair lists
// of pairs.h.
#include "localization/triangulation.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <map>
#include <memory>
#include <random>
#include <set>

#include "database/database.h"
#include "image/camera_models.h"
#include "localization/pairs.h"
#include "test_scene.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;
using test::ErrorText;

CameraPose SomePose(double angle_deg, const Eigen::Vector3d& t) {
  CameraPose p;
  p.R = Eigen::AngleAxisd(test::Rad(angle_deg), Eigen::Vector3d(1, -2, 0.5).normalized())
            .toRotationMatrix();
  p.t = t;
  return p;
}

// Database: a.jpg (id 7, camera A 640x480), b.jpg (id 3) and c.jpg (id 12) sharing camera
// B (800x600), q.jpg (id 5, camera Q 320x240).
class EmptyReferenceModelTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test::TestDir("localization_triangulation");
    db_ = Database::Open(dir_ + "/database.db");
    auto camera = [&](int model, uint64_t w, uint64_t h, std::vector<double> params) {
      Camera c;
      c.model_id = model;
      c.width = w;
      c.height = h;
      c.params = std::move(params);
      return db_->WriteCamera(c);
    };
    cam_a_ = camera(kSimpleRadial, 640, 480, {400, 320, 240, 0});  // overridden below
    cam_b_ = camera(kSimpleRadial, 800, 600, {650, 400, 300, 0});
    cam_q_ = camera(kSimplePinhole, 320, 240, {300, 160, 120});
    auto image = [&](image_t id, const std::string& name, camera_t cam) {
      ImageRecord r;
      r.image_id = id;
      r.name = name;
      r.camera_id = cam;
      db_->WriteImage(r, true);
    };
    image(7, "a.jpg", cam_a_);
    image(3, "b.jpg", cam_b_);
    image(12, "c.jpg", cam_b_);
    image(5, "q.jpg", cam_q_);
    refs_ = {
        {{"a.jpg", kPinhole, 640, 480, {500, 501, 320.5, 240.5}}, SomePose(10, {1, 2, 3})},
        {{"b.jpg", kSimpleRadial, 800, 600, {700, 400, 300, 0.01}}, SomePose(-20, {0, 1, 0})},
        {{"c.jpg", kSimpleRadial, 800, 600, {700, 400, 300, 0.01}}, SomePose(30, {-1, 0, 2})},
    };
    query_ = {"q.jpg", kPinhole, 320, 240, {250, 251, 160, 120}};
  }

  std::string dir_;
  std::unique_ptr<Database> db_;
  camera_t cam_a_ = 0, cam_b_ = 0, cam_q_ = 0;
  std::vector<ReferenceImage> refs_;
  ImageIntrinsics query_;
};

TEST_F(EmptyReferenceModelTest, DatabaseIdsAndIntrinsicsOverride) {
  const Reconstruction m = BuildEmptyReferenceModel(*db_, refs_, {query_});
  ASSERT_EQ(m.images.size(), 3u);
  EXPECT_TRUE(m.points3D.empty());
  const std::map<std::string, std::pair<image_t, camera_t>> expected = {
      {"a.jpg", {7, cam_a_}}, {"b.jpg", {3, cam_b_}}, {"c.jpg", {12, cam_b_}}};
  for (const ReferenceImage& r : refs_) {
    SCOPED_TRACE(r.intrinsics.name);
    const ModelImage* im = m.FindImageWithName(r.intrinsics.name);
    ASSERT_NE(im, nullptr);
    EXPECT_EQ(im->image_id, expected.at(r.intrinsics.name).first);
    EXPECT_EQ(m.images.count(im->image_id), 1u);
    EXPECT_EQ(im->camera_id, expected.at(r.intrinsics.name).second);
    EXPECT_TRUE(im->points2D.empty());
    EXPECT_TRUE(im->point3D_ids.empty());
    EXPECT_EQ(im->pose.R, r.pose.R);
    EXPECT_EQ(im->pose.t, r.pose.t);
  }
  // One camera per database camera used; the given intrinsics win over the database's.
  ASSERT_EQ(m.cameras.size(), 3u);
  const ModelCamera& a = m.cameras.at(cam_a_);
  EXPECT_EQ(a.camera_id, cam_a_);
  EXPECT_EQ(a.model_id, kPinhole);
  EXPECT_EQ(a.width, 640u);
  EXPECT_EQ(a.height, 480u);
  EXPECT_EQ(a.params, std::vector<double>({500, 501, 320.5, 240.5}));
  EXPECT_EQ(m.cameras.at(cam_b_).params, std::vector<double>({700, 400, 300, 0.01}));
  // The query adds its camera only.
  const ModelCamera& q = m.cameras.at(cam_q_);
  EXPECT_EQ(q.model_id, kPinhole);
  EXPECT_EQ(q.params, query_.params);
  EXPECT_EQ(m.FindImageWithName("q.jpg"), nullptr);
  m.CheckConsistency("empty model");

  // Without other cameras the query's camera is absent.
  EXPECT_EQ(BuildEmptyReferenceModel(*db_, refs_, {}).cameras.count(cam_q_), 0u);
  // What point_triangulator reads back.
  WriteColmapTextModel(m, dir_ + "/empty");
  const Reconstruction back = ReadColmapTextModel(dir_ + "/empty");
  EXPECT_EQ(back.images.size(), 3u);
  EXPECT_EQ(back.cameras.size(), 3u);
  EXPECT_EQ(back.images.at(12).name, "c.jpg");
}

TEST_F(EmptyReferenceModelTest, ImageMissingFromDatabase) {
  refs_.push_back({{"missing.jpg", kPinhole, 640, 480, {1, 1, 1, 1}}, CameraPose()});
  std::string e = ErrorText([&] { BuildEmptyReferenceModel(*db_, refs_, {}); });
  EXPECT_NE(e.find("missing.jpg"), std::string::npos) << e;
  EXPECT_NE(e.find(db_->path()), std::string::npos) << e;
  refs_.pop_back();
  query_.name = "other_missing.jpg";
  e = ErrorText([&] { BuildEmptyReferenceModel(*db_, refs_, {query_}); });
  EXPECT_NE(e.find("other_missing.jpg"), std::string::npos) << e;
}

TEST_F(EmptyReferenceModelTest, SizeDifferentFromDatabaseCamera) {
  refs_[0].intrinsics.width = 641;
  std::string e = ErrorText([&] { BuildEmptyReferenceModel(*db_, refs_, {}); });
  EXPECT_NE(e.find("a.jpg"), std::string::npos) << e;
  EXPECT_NE(e.find("641"), std::string::npos) << e;
  refs_[0].intrinsics.width = 640;
  query_.height = 480;
  e = ErrorText([&] { BuildEmptyReferenceModel(*db_, refs_, {query_}); });
  EXPECT_NE(e.find("q.jpg"), std::string::npos) << e;
}

TEST_F(EmptyReferenceModelTest, SharedDatabaseCameraWithDifferentIntrinsics) {
  refs_[2].intrinsics.params[0] = 701;  // c.jpg, sharing camera B with b.jpg
  std::string e = ErrorText([&] { BuildEmptyReferenceModel(*db_, refs_, {}); });
  EXPECT_NE(e.find("b.jpg"), std::string::npos) << e;
  EXPECT_NE(e.find("c.jpg"), std::string::npos) << e;
  refs_[2].intrinsics.params[0] = 700;
  refs_[2].intrinsics.model_id = kRadial;
  refs_[2].intrinsics.params = {700, 400, 300, 0.01, 0};
  e = ErrorText([&] { BuildEmptyReferenceModel(*db_, refs_, {}); });
  EXPECT_NE(e.find("c.jpg"), std::string::npos) << e;
}

TEST(ReadReferenceImagesTest, NvmWithIntrinsicsList) {
  const std::string dir = test::TestDir("localization_triangulation");
  std::vector<NvmCamera> nvm(2);
  nvm[0].name = "db/z.jpg";
  nvm[0].focal_length = 1000;
  nvm[0].pose = SomePose(15, {0.5, -1, 2});
  nvm[1].name = "db/a.jpg";
  nvm[1].focal_length = 900;
  nvm[1].pose = SomePose(-40, {3, 0, 1});
  for (NvmCamera& c : nvm) c.center = c.pose.Center();
  WriteNvmCameras(dir + "/model.nvm", nvm);
  const std::string list = test::WriteText(dir + "/intrinsics.txt",
                                           "# name MODEL W H params\n"
                                           "db/a.jpg SIMPLE_RADIAL 1600 1200 1400 800 600 -0.01\n"
                                           "db/z.jpg PINHOLE 1024 768 990 995 512 384\n"
                                           "db/unused.jpg PINHOLE 10 10 1 1 5 5\n");
  const std::vector<ReferenceImage> refs =
      ReadReferenceImages(dir + "/model.nvm", list);
  ASSERT_EQ(refs.size(), 2u);  // the NVM's images only, sorted by name
  EXPECT_EQ(refs[0].intrinsics.name, "db/a.jpg");
  EXPECT_EQ(refs[0].intrinsics.model_id, kSimpleRadial);
  EXPECT_EQ(refs[0].intrinsics.width, 1600u);
  EXPECT_EQ(refs[0].intrinsics.params, std::vector<double>({1400, 800, 600, -0.01}));
  EXPECT_LT((refs[0].pose.R - nvm[1].pose.R).norm(), 1e-12);
  EXPECT_LT((refs[0].pose.t - nvm[1].pose.t).norm(), 1e-12);
  EXPECT_EQ(refs[1].intrinsics.name, "db/z.jpg");
  EXPECT_EQ(refs[1].intrinsics.model_id, kPinhole);
  EXPECT_EQ(refs[1].intrinsics.params, std::vector<double>({990, 995, 512, 384}));
  EXPECT_LT((refs[1].pose.R - nvm[0].pose.R).norm(), 1e-12);
  EXPECT_LT((refs[1].pose.t - nvm[0].pose.t).norm(), 1e-12);
}

TEST(ReadReferenceImagesTest, NvmImageMissingFromListNamesBothFiles) {
  const std::string dir = test::TestDir("localization_triangulation");
  std::vector<NvmCamera> nvm(2);
  nvm[0].name = "db/a.jpg";
  nvm[1].name = "db/b.jpg";
  for (NvmCamera& c : nvm) c.focal_length = 500;
  WriteNvmCameras(dir + "/model.nvm", nvm);
  const std::string list =
      test::WriteText(dir + "/intrinsics.txt", "db/a.jpg PINHOLE 64 48 50 50 32 24\n");
  std::string e = ErrorText([&] { ReadReferenceImages(dir + "/model.nvm", list); });
  EXPECT_NE(e.find("db/b.jpg"), std::string::npos) << e;
  EXPECT_NE(e.find(dir + "/model.nvm"), std::string::npos) << e;
  EXPECT_NE(e.find(list), std::string::npos) << e;
  // An NVM needs the list at all; a missing path and a file of another kind are errors.
  e = ErrorText([&] { ReadReferenceImages(dir + "/model.nvm", ""); });
  EXPECT_NE(e.find(dir + "/model.nvm"), std::string::npos) << e;
  e = ErrorText([&] { ReadReferenceImages(dir + "/none.nvm", list); });
  EXPECT_NE(e.find(dir + "/none.nvm"), std::string::npos) << e;
  e = ErrorText([&] { ReadReferenceImages(list, list); });
  EXPECT_NE(e.find(list), std::string::npos) << e;
}

// ---------------------------------------------------------------- pairs.h

// Images 1..4 (A, B, C, D) sharing points: A-B 5, A-C 3, A-D 1, B-C 2, C-D 4.
Reconstruction CovisibilityModel() {
  Reconstruction m;
  m.cameras[1] = ModelCamera{1, kPinhole, 10, 10, {10, 10, 5, 5}};
  const std::vector<std::string> names = {"A.jpg", "B.jpg", "C.jpg", "D.jpg"};
  for (uint32_t id = 1; id <= 4; ++id) {
    m.images[id].image_id = id;
    m.images[id].name = names[id - 1];
    m.images[id].camera_id = 1;
  }
  point3D_t next = 1;
  auto share = [&](std::vector<uint32_t> images, int count) {
    for (int i = 0; i < count; ++i) {
      ModelPoint3D p;
      p.point3D_id = next++;
      for (uint32_t im : images) {
        ModelImage& image = m.images[im];
        p.track.emplace_back(im, static_cast<uint32_t>(image.points2D.size()));
        image.points2D.emplace_back(1, 1);
        image.point3D_ids.push_back(p.point3D_id);
      }
      m.points3D[p.point3D_id] = p;
    }
  };
  share({1, 2}, 5);
  share({1, 3}, 3);
  share({1, 4}, 1);
  share({2, 3}, 2);
  share({3, 4}, 4);
  share({2, 2}, 2);  // a point seen twice in one image: no pair
  m.CheckConsistency("covisibility model");
  return m;
}

using Pair = std::pair<std::string, std::string>;

TEST(CovisibilityNamePairsTest, MostSharedPointsEachUnorderedPairOnce) {
  const Reconstruction m = CovisibilityModel();
  EXPECT_EQ(CovisibilityNamePairs(m, 1),
            NamePairs({Pair("A.jpg", "B.jpg"), Pair("C.jpg", "D.jpg")}));
  EXPECT_EQ(CovisibilityNamePairs(m, 2),
            NamePairs({Pair("A.jpg", "B.jpg"), Pair("A.jpg", "C.jpg"), Pair("B.jpg", "C.jpg"),
                       Pair("C.jpg", "D.jpg"), Pair("D.jpg", "A.jpg")}));
  // Enough for all: every covisible pair once (A-B, A-C, A-D, B-C, C-D), none twice.
  const NamePairs all = CovisibilityNamePairs(m, 10);
  EXPECT_EQ(all.size(), 5u);
  std::set<std::set<std::string>> unordered;
  for (const auto& p : all) {
    EXPECT_NE(p.first, p.second);
    unordered.insert({p.first, p.second});
  }
  EXPECT_EQ(unordered.size(), 5u);
  EXPECT_EQ(unordered.count({"B.jpg", "D.jpg"}), 0u);  // they share no point
  EXPECT_NE(ErrorText([&] { CovisibilityNamePairs(m, 0); }).find("num_matched"), std::string::npos);
  EXPECT_TRUE(CovisibilityNamePairs(Reconstruction(), 3).empty());
}

TEST(CovisibilityNamePairsTest, TiesGoByName) {
  Reconstruction m;
  m.cameras[1] = ModelCamera{1, kPinhole, 10, 10, {10, 10, 5, 5}};
  const std::vector<std::string> names = {"x.jpg", "m.jpg", "k.jpg"};
  for (uint32_t id = 1; id <= 3; ++id) {
    m.images[id].image_id = id;
    m.images[id].name = names[id - 1];
    m.images[id].camera_id = 1;
  }
  point3D_t next = 1;
  for (uint32_t other : {2u, 3u}) {
    for (int i = 0; i < 2; ++i) {
      ModelPoint3D p;
      p.point3D_id = next++;
      for (uint32_t im : {1u, other}) {
        p.track.emplace_back(im, static_cast<uint32_t>(m.images[im].points2D.size()));
        m.images[im].points2D.emplace_back(0, 0);
        m.images[im].point3D_ids.push_back(p.point3D_id);
      }
      m.points3D[p.point3D_id] = p;
    }
  }
  // x shares 2 points with m and 2 with k: k first by name.
  EXPECT_EQ(CovisibilityNamePairs(m, 1), NamePairs({Pair("x.jpg", "k.jpg"), Pair("m.jpg", "x.jpg")}));
}

TEST(NamePairsFilesTest, ReadNameColumnAndWriteNamePairs) {
  const std::string dir = test::TestDir("localization_triangulation");
  const std::string list = test::WriteText(dir + "/list.txt",
                                           "# a comment\n"
                                           "query/a.jpg SIMPLE_RADIAL 1600 1200 1400 800 600 0\n"
                                           "\n"
                                           "   query/b.jpg\n"
                                           "query/c.jpg\tPINHOLE 1 1 1 1 1 1\n");
  EXPECT_EQ(ReadNameColumn(list), std::vector<std::string>({"query/a.jpg", "query/b.jpg", "query/c.jpg"}));
  const std::string empty = test::WriteText(dir + "/empty.txt", "# nothing\n\n");
  EXPECT_NE(ErrorText([&] { ReadNameColumn(empty); }).find(empty), std::string::npos);
  EXPECT_NE(ErrorText([&] { ReadNameColumn(dir + "/missing.txt"); }).find(dir + "/missing.txt"),
            std::string::npos);

  const std::string pairs_path = dir + "/pairs.txt";
  WriteNamePairs(pairs_path, {Pair("q/a.jpg", "db/1.jpg"), Pair("q/b.jpg", "db/2.jpg")});
  EXPECT_EQ(test::ReadText(pairs_path), "q/a.jpg db/1.jpg\nq/b.jpg db/2.jpg\n");
  WriteNamePairs(pairs_path, {});
  EXPECT_EQ(test::ReadText(pairs_path), "");
}

// A database with random L2-normalised float descriptors: references r0..r5, queries q0
// (a slightly perturbed copy of r2's descriptors) and q1, and "bare.jpg" without features.
class RetrievalNamePairsTest : public ::testing::Test {
 protected:
  static constexpr int kNum = 120, kDim = 16;
  void SetUp() override {
    dir_ = test::TestDir("localization_triangulation");
    db_path_ = dir_ + "/database.db";
    auto db = Database::Open(db_path_);
    Camera camera;
    camera.model_id = kPinhole;
    camera.width = 64;
    camera.height = 48;
    camera.params = {50, 50, 32, 24};
    const camera_t cam = db->WriteCamera(camera);
    std::mt19937 rng(17);
    std::normal_distribution<float> n;
    std::map<std::string, FeatureDescriptors> descriptors;
    for (int i = 0; i < 6; ++i) references_.push_back("r" + std::to_string(i) + ".jpg");
    queries_ = {"q0.jpg", "q1.jpg"};
    std::vector<std::string> all = references_;
    all.insert(all.end(), queries_.begin(), queries_.end());
    for (const std::string& name : all) {
      FeatureDescriptors d(kNum, kDim);
      for (int r = 0; r < kNum; ++r)
        for (int c = 0; c < kDim; ++c) d(r, c) = n(rng);
      if (name == "q0.jpg") d = descriptors.at("r2.jpg") + 0.05f * d;
      d.rowwise().normalize();
      descriptors[name] = d;
    }
    for (const std::string& name : all) {
      ImageRecord image;
      image.name = name;
      image.camera_id = cam;
      const image_t id = db->WriteImage(image);
      FeatureKeypoints keypoints(kNum);
      db->WriteKeypoints(id, keypoints);
      db->WriteDescriptors(id, descriptors.at(name));
      FeatureRecord record;
      record.image_id = id;
      record.descriptor_dim = kDim;
      record.num_keypoints = kNum;
      record.model_hash = "test";
      record.created_utc = "2024-01-31T12:00:00Z";
      db->WriteFeatureRecord(record);
    }
    ImageRecord bare;
    bare.name = "bare.jpg";
    bare.camera_id = cam;
    db->WriteImage(bare);
    options_.num_neighbors = 3;
    options_.num_words = 4;
    options_.num_iterations = 5;
  }
  std::string dir_, db_path_;
  std::vector<std::string> references_, queries_;
  RetrievalOptions options_;
};

TEST_F(RetrievalNamePairsTest, EachQueryGetsKDistinctReferencesNeverItself) {
  const NamePairs pairs = RetrievalNamePairs(db_path_, queries_, references_, options_);
  const std::set<std::string> refs(references_.begin(), references_.end());
  std::map<std::string, std::set<std::string>> neighbours;
  for (const auto& [q, r] : pairs) {
    EXPECT_TRUE(q == "q0.jpg" || q == "q1.jpg") << q << " " << r;
    EXPECT_EQ(refs.count(r), 1u) << q << " " << r;
    EXPECT_NE(q, r);
    EXPECT_TRUE(neighbours[q].insert(r).second) << "duplicate " << q << " " << r;
  }
  ASSERT_EQ(pairs.size(), 6u);
  EXPECT_EQ(neighbours["q0.jpg"].size(), 3u);
  EXPECT_EQ(neighbours["q1.jpg"].size(), 3u);
  // q0's features are r2's, perturbed: r2 is among its most similar.
  EXPECT_EQ(neighbours["q0.jpg"].count("r2.jpg"), 1u);
  // Deterministic.
  EXPECT_EQ(RetrievalNamePairs(db_path_, queries_, references_, options_), pairs);
  // More neighbours than references: all of them.
  options_.num_neighbors = 10;
  const NamePairs many = RetrievalNamePairs(db_path_, {"q1.jpg"}, references_, options_);
  EXPECT_EQ(many.size(), 6u);
}

TEST_F(RetrievalNamePairsTest, QueriesEqualToReferencesGiveEachUnorderedPairOnce) {
  const NamePairs pairs = RetrievalNamePairs(db_path_, references_, references_, options_);
  std::set<std::set<std::string>> unordered;
  std::map<std::string, std::set<std::string>> partners;
  for (const auto& [a, b] : pairs) {
    EXPECT_NE(a, b);
    EXPECT_TRUE(unordered.insert({a, b}).second) << "twice: " << a << " " << b;
    partners[a].insert(b);
    partners[b].insert(a);
  }
  for (const std::string& r : references_) EXPECT_GE(partners[r].size(), 3u) << r;
}

TEST_F(RetrievalNamePairsTest, MissingImageOrFeaturesAreErrors) {
  std::string e = ErrorText([&] { RetrievalNamePairs(db_path_, {"nope.jpg"}, references_, options_); });
  EXPECT_NE(e.find("nope.jpg"), std::string::npos) << e;
  e = ErrorText([&] { RetrievalNamePairs(db_path_, queries_, {"r0.jpg", "nope2.jpg"}, options_); });
  EXPECT_NE(e.find("nope2.jpg"), std::string::npos) << e;
  e = ErrorText([&] { RetrievalNamePairs(db_path_, {"bare.jpg"}, references_, options_); });
  EXPECT_NE(e.find("bare.jpg"), std::string::npos) << e;
  e = ErrorText([&] { RetrievalNamePairs(db_path_, queries_, {}, options_); });
  EXPECT_NE(e, "");
}

}  // namespace
}  // namespace hddnet
