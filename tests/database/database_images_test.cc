#include "database/database.h"
#include "database_fixture.h"
#include "testing/colmap_schemas.h"
#include "testing/error_text.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>

#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace {

using namespace database_test;  // NOLINT: the shared test helpers

TEST(Database, CamerasRoundTrip) {
  auto db = Database::Open(TestDir() + "/db.db");
  Camera a = MakeCamera(400);
  Camera b;
  b.model_id = kSimpleRadial;
  b.width = 1920;
  b.height = 1080;
  b.params = {1234.5, 960, 540, -0.0324};
  b.prior_focal_length = false;
  b.camera_id = 42;
  const camera_t ida = db->WriteCamera(a);
  const camera_t idb = db->WriteCamera(b, /*use_camera_id=*/true);
  EXPECT_EQ(idb, 42u);
  EXPECT_NE(ida, idb);
  EXPECT_EQ(db->NumCameras(), 2u);
  EXPECT_TRUE(db->ExistsCamera(42));
  EXPECT_FALSE(db->ExistsCamera(7));
  EXPECT_FALSE(db->ReadCamera(7).has_value());
  const auto rb = db->ReadCamera(42);
  ASSERT_TRUE(rb.has_value());
  EXPECT_EQ(rb->model_id, b.model_id);
  EXPECT_EQ(rb->width, b.width);
  EXPECT_EQ(rb->height, b.height);
  EXPECT_EQ(rb->params, b.params);
  EXPECT_FALSE(rb->prior_focal_length);
  const auto all = db->ReadAllCameras();
  ASSERT_EQ(all.size(), 2u);
  EXPECT_EQ(all[0].camera_id, ida);
  EXPECT_EQ(all[0].params, a.params);
  EXPECT_TRUE(all[0].prior_focal_length);

  // Update, and the errors COLMAP would otherwise hit later.
  b.params[0] = 999;
  db->UpdateCamera(b);
  EXPECT_EQ(db->ReadCamera(42)->params[0], 999);
  EXPECT_THROW(db->WriteCamera(b, true), Error);  // id taken
  Camera bad = MakeCamera();
  bad.params.pop_back();
  EXPECT_THROW(db->WriteCamera(bad), Error);
  bad = MakeCamera();
  bad.model_id = 99;
  EXPECT_THROW(db->WriteCamera(bad), Error);
  bad = MakeCamera();
  bad.camera_id = 1000;
  EXPECT_THROW(db->UpdateCamera(bad), Error);
}

TEST(Database, ImagesRoundTrip) {
  auto db = Database::Open(TestDir() + "/db.db");
  const camera_t cam = db->WriteCamera(MakeCamera());
  ImageRecord a;
  a.name = "dir/a.jpg";
  a.camera_id = cam;
  ImageRecord b;
  b.name = "b.png";
  b.camera_id = cam;
  b.image_id = 17;
  b.prior_q = {0.5, 0.5, -0.5, 0.5};
  b.prior_t = {1, 2, 3};
  const image_t ida = db->WriteImage(a);
  const image_t idb = db->WriteImage(b, true);
  EXPECT_EQ(idb, 17u);
  EXPECT_EQ(db->NumImages(), 2u);
  EXPECT_TRUE(db->ExistsImageWithName("dir/a.jpg"));
  EXPECT_FALSE(db->ExistsImageWithName("a.jpg"));
  EXPECT_TRUE(db->ExistsImage(ida));
  const auto ra = db->ReadImage(ida);
  ASSERT_TRUE(ra.has_value());
  EXPECT_EQ(ra->name, "dir/a.jpg");
  EXPECT_EQ(ra->camera_id, cam);
  for (double q : ra->prior_q) EXPECT_TRUE(std::isnan(q));
  for (double t : ra->prior_t) EXPECT_TRUE(std::isnan(t));
  const auto rb = db->ReadImageWithName("b.png");
  ASSERT_TRUE(rb.has_value());
  EXPECT_EQ(rb->image_id, 17u);
  EXPECT_EQ(rb->prior_q, b.prior_q);
  EXPECT_EQ(rb->prior_t, b.prior_t);
  EXPECT_FALSE(db->ReadImageWithName("nope").has_value());
  EXPECT_FALSE(db->ReadImage(5).has_value());
  const auto all = db->ReadAllImages();
  ASSERT_EQ(all.size(), 2u);
  EXPECT_EQ(all[0].image_id, ida);
  EXPECT_EQ(all[1].image_id, 17u);

  // NaN priors are NULL in the file (COLMAP's convention).
  RawDb raw(db->path());
  EXPECT_EQ(raw.Scalar("SELECT prior_qw FROM images WHERE name = 'dir/a.jpg'"), "NULL");

  ImageRecord dup = a;
  EXPECT_THROW(db->WriteImage(dup), Error);  // same name
  ImageRecord orphan;
  orphan.name = "c.jpg";
  orphan.camera_id = 12345;
  EXPECT_THROW(db->WriteImage(orphan), Error);  // camera does not exist
}

}  // namespace
}  // namespace hddnet
