#include "database/merge.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <random>
#include <sstream>
#include <unistd.h>

#include "database/database.h"
#include "testing/test_dir.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

FeatureKeypoints Keypoints(int n, int seed) {
  FeatureKeypoints k(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    k[i].x = static_cast<float>(seed * 100 + i) + 0.5f;
    k[i].y = static_cast<float>(i) * 2.5f;
    k[i].scale = 1.5f;
  }
  return k;
}

FeatureDescriptors Descriptors(int n, int seed) {
  std::mt19937 rng(static_cast<unsigned>(seed));
  std::normal_distribution<float> g;
  FeatureDescriptors d(n, 8);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < 8; ++j) d(i, j) = g(rng);
  return d;
}

// An image with its own camera and features made from `seed` (same seed, same features).
image_t AddImage(Database* db, const std::string& name, int seed, double focal = 500) {
  Camera camera;
  camera.model_id = kSimplePinhole;
  camera.width = 640;
  camera.height = 480;
  camera.params = {focal, 320, 240};
  ImageRecord image;
  image.name = name;
  image.camera_id = db->WriteCamera(camera);
  const image_t id = db->WriteImage(image);
  db->WriteKeypoints(id, Keypoints(10, seed));
  db->WriteDescriptors(id, Descriptors(10, seed));
  FeatureRecord record;
  record.image_id = id;
  record.descriptor_dim = 8;
  record.num_keypoints = 10;
  db->WriteFeatureRecord(record);
  return id;
}

image_t IdOf(const Database& db, const std::string& name) {
  return db.ReadImageWithName(name)->image_id;
}

TEST(DatabaseMerge, JoinsByNameRemapsIdsAndKeepsGeometryInEitherOrder) {
  const std::string dir = testing::FreshTestDir("database_merge/join").string();
  const std::string a_path = dir + "/a.db", b_path = dir + "/b.db", out_path = dir + "/out.db";
  {
    auto a = Database::Open(a_path);
    const image_t x = AddImage(a.get(), "x.jpg", 1), y = AddImage(a.get(), "y.jpg", 2);
    a->WriteMatches(x, y, {{0, 1}, {2, 3}});
  }
  TwoViewGeometry g;
  g.config = 2;
  g.inlier_matches = {{4, 5}, {6, 7}};
  g.F << 1, 2, 3, 4, 5, 6, 7, 8, 9;
  g.H << 2, 0, 1, 0, 2, 3, 0, 0, 1;
  const Eigen::Quaterniond q(Eigen::AngleAxisd(0.3, Eigen::Vector3d(0, 1, 0)));
  g.qvec << q.w(), q.x(), q.y(), q.z();
  g.tvec << 1, 0, 0;
  {
    // b has z before x (smaller id): the merged ids (name order) swap the pair.
    auto b = Database::Open(b_path);
    const image_t z = AddImage(b.get(), "z.jpg", 3);
    const image_t x = AddImage(b.get(), "x.jpg", 1);  // the same x as in a
    b->WriteMatches(x, z, {{1, 2}, {3, 4}, {5, 6}});
    b->WriteTwoViewGeometry(x, z, g);
  }
  const std::string a_before = ReadFileToString(a_path), b_before = ReadFileToString(b_path);
  DatabaseMergeOptions o;
  o.input_paths = {a_path, b_path};
  o.output_path = out_path;
  std::ostringstream log;
  const DatabaseMergeSummary s = MergeDatabases(o, log);
  EXPECT_EQ(s.num_images, 3);
  EXPECT_EQ(s.num_shared_images, 1);
  EXPECT_EQ(s.num_cameras, 3);
  EXPECT_EQ(s.num_matches_rows, 2);
  EXPECT_EQ(s.num_two_view_rows, 1);
  EXPECT_EQ(ReadFileToString(a_path), a_before);  // inputs only read
  EXPECT_EQ(ReadFileToString(b_path), b_before);
  EXPECT_FALSE(fs::exists(out_path + ".partial-" + std::to_string(getpid())));

  auto out = Database::OpenReadOnly(out_path);
  const image_t x = IdOf(*out, "x.jpg"), y = IdOf(*out, "y.jpg"), z = IdOf(*out, "z.jpg");
  EXPECT_EQ(x, 1u);  // name order
  EXPECT_EQ(y, 2u);
  EXPECT_EQ(z, 3u);
  for (const auto& [name, seed] : {std::pair<std::string, int>{"x.jpg", 1}, {"y.jpg", 2}, {"z.jpg", 3}}) {
    const image_t id = IdOf(*out, name);
    EXPECT_EQ(out->ReadKeypoints(id).size(), 10u);
    EXPECT_EQ(out->ReadKeypoints(id)[3].x, Keypoints(10, seed)[3].x) << name;
    EXPECT_EQ(out->ReadDescriptorsFloat(id), Descriptors(10, seed)) << name;
  }
  EXPECT_EQ(out->ReadMatches(x, y), (FeatureMatches{{0, 1}, {2, 3}}));
  EXPECT_EQ(out->ReadMatches(x, z), (FeatureMatches{{1, 2}, {3, 4}, {5, 6}}));
  const TwoViewGeometry m = *out->ReadTwoViewGeometry(x, z);
  EXPECT_EQ(m.config, 2);
  EXPECT_EQ(m.inlier_matches, g.inlier_matches);
  EXPECT_TRUE(m.F.isApprox(g.F));
  EXPECT_TRUE(m.H.isApprox(g.H));
  EXPECT_TRUE(m.qvec.isApprox(g.qvec));
  EXPECT_TRUE(m.tvec.isApprox(g.tvec));
  // And seen from z, the inverse pose.
  const TwoViewGeometry r = *out->ReadTwoViewGeometry(z, x);
  const Eigen::Vector3d p(0.2, -0.4, 3);
  const Eigen::Quaterniond qr(r.qvec(0), r.qvec(1), r.qvec(2), r.qvec(3));
  EXPECT_TRUE((qr * (q * p + g.tvec) + r.tvec).isApprox(p));

  // The output exists now: a second merge refuses and leaves it as it is.
  const std::string out_before = ReadFileToString(out_path);
  EXPECT_THROW(MergeDatabases(o, log), Error);
  EXPECT_EQ(ReadFileToString(out_path), out_before);
}

TEST(DatabaseMerge, RefusesConflictsNamingTheImageAndWritesNothing) {
  const std::string dir = testing::FreshTestDir("database_merge/conflict").string();
  {
    auto a = Database::Open(dir + "/a.db");
    AddImage(a.get(), "x.jpg", 1);
    auto b = Database::Open(dir + "/b.db");
    AddImage(b.get(), "x.jpg", 7);  // same name, other features
    auto c = Database::Open(dir + "/c.db");
    AddImage(c.get(), "x.jpg", 1, 900);  // same features, other camera
  }
  for (const char* other : {"b.db", "c.db"}) {
    DatabaseMergeOptions o;
    o.input_paths = {dir + "/a.db", dir + "/" + other};
    o.output_path = dir + "/out.db";
    std::ostringstream log;
    try {
      MergeDatabases(o, log);
      ADD_FAILURE() << other << ": merged";
    } catch (const Error& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("'x.jpg'"), std::string::npos) << what;
      EXPECT_NE(what.find(other), std::string::npos) << what;
    }
    EXPECT_FALSE(fs::exists(dir + "/out.db")) << other;
    for (const auto& entry : fs::directory_iterator(dir))
      EXPECT_EQ(entry.path().string().find("partial"), std::string::npos) << entry.path();
  }
}

TEST(DatabaseMerge, MergesIdenticalCamerasOnlyWhenAsked) {
  const std::string dir = testing::FreshTestDir("database_merge/cameras").string();
  {
    auto a = Database::Open(dir + "/a.db");
    AddImage(a.get(), "x.jpg", 1);
    auto b = Database::Open(dir + "/b.db");
    AddImage(b.get(), "y.jpg", 2);
  }
  for (bool merge : {false, true}) {
    DatabaseMergeOptions o;
    o.input_paths = {dir + "/a.db", dir + "/b.db"};
    o.output_path = dir + (merge ? "/merged.db" : "/apart.db");
    o.merge_identical_cameras = merge;
    std::ostringstream log;
    EXPECT_EQ(MergeDatabases(o, log).num_cameras, merge ? 1 : 2);
  }
  DatabaseMergeOptions bad;
  bad.input_paths = {dir + "/a.db", dir + "/a.db"};
  bad.output_path = dir + "/twice.db";
  EXPECT_THROW(bad.Check(), Error);
  bad.input_paths = {dir + "/missing.db"};
  EXPECT_THROW(bad.Check(), Error);
}

}  // namespace
}  // namespace hddnet
