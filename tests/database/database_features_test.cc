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

TEST(Database, KeypointsRoundTripAsFourFloatColumns) {
  auto db = Database::Open(TestDir() + "/db.db");
  std::mt19937 rng(1);
  ImageRecord image;
  image.name = "a.jpg";
  image.camera_id = db->WriteCamera(MakeCamera());
  const image_t id = db->WriteImage(image);
  FeatureKeypoints kps = RandomKeypoints(57, &rng);
  kps[3].score = 0.7f;  // not stored
  kps[3].level = 2;
  EXPECT_FALSE(db->ExistsKeypoints(id));
  db->WriteKeypoints(id, kps);
  EXPECT_TRUE(db->ExistsKeypoints(id));
  EXPECT_EQ(db->NumKeypointsRows(), 1u);
  const FeatureKeypoints back = db->ReadKeypoints(id);
  ASSERT_EQ(back.size(), kps.size());
  for (size_t i = 0; i < kps.size(); ++i) {
    EXPECT_EQ(back[i].x, kps[i].x);
    EXPECT_EQ(back[i].y, kps[i].y);
    EXPECT_EQ(back[i].scale, kps[i].scale);
    EXPECT_EQ(back[i].orientation, kps[i].orientation);
    EXPECT_EQ(back[i].score, 0.0f);
    EXPECT_EQ(back[i].level, 0);
  }
  // The raw blob is float32 N x 4 in (x, y, scale, orientation) order.
  RawDb raw(db->path());
  const auto row = raw.ReadBlob("keypoints", "image_id", id);
  EXPECT_EQ(row.rows, 57);
  EXPECT_EQ(row.cols, 4);
  ASSERT_EQ(row.data.size(), 57u * 4u * sizeof(float));
  float r5[4];
  std::memcpy(r5, row.data.data() + 5 * 4 * sizeof(float), sizeof(r5));
  EXPECT_EQ(r5[0], kps[5].x);
  EXPECT_EQ(r5[1], kps[5].y);
  EXPECT_EQ(r5[2], kps[5].scale);
  EXPECT_EQ(r5[3], kps[5].orientation);

  EXPECT_THROW(db->WriteKeypoints(id, kps), Error);  // already there
  EXPECT_THROW(db->WriteKeypoints(999, kps), Error);  // no such image
  EXPECT_THROW(db->ReadKeypoints(999), Error);
  EXPECT_EQ(db->NumKeypoints(id), 57u);
  EXPECT_THROW(db->NumKeypoints(999), Error);
  ImageRecord image2;
  image2.name = "b.jpg";
  image2.camera_id = image.camera_id;
  const image_t id2 = db->WriteImage(image2);
  FeatureKeypoints negative = RandomKeypoints(3, &rng);
  negative[1].scale = -1;  // COLMAP would abort reading this
  EXPECT_THROW(db->WriteKeypoints(id2, negative), Error);
  EXPECT_FALSE(db->ExistsKeypoints(id2));
  db->WriteKeypoints(id2, {});
  EXPECT_TRUE(db->ReadKeypoints(id2).empty());
  EXPECT_EQ(db->NumKeypoints(id2), 0u);
}

TEST(Database, ReadsTwoAndSixColumnKeypoints) {
  auto db = Database::Open(TestDir() + "/db.db");
  const camera_t cam = db->WriteCamera(MakeCamera());
  ImageRecord i2, i6, i5;
  i2.name = "two.jpg";
  i6.name = "six.jpg";
  i5.name = "five.jpg";
  i2.camera_id = i6.camera_id = i5.camera_id = cam;
  const image_t id2 = db->WriteImage(i2), id6 = db->WriteImage(i6), id5 = db->WriteImage(i5);
  RawDb raw(db->path());
  const float two[] = {1.5f, 2.5f, 10.5f, 20.5f};
  raw.InsertBlob("keypoints", id2, 2, 2, two, sizeof(two));
  // Affine (a11, a12, a21, a22) = scale 3 rotated by 0.4 rad; and a sheared one.
  const float s = 3, t = 0.4f;
  const float six[] = {5.5f, 6.5f, s * std::cos(t), -s * std::sin(t), s * std::sin(t),
                       s * std::cos(t),
                       7.5f, 8.5f, 2.0f, 0.0f, 0.0f, 4.0f};
  raw.InsertBlob("keypoints", id6, 2, 6, six, sizeof(six));
  raw.InsertBlob("keypoints", id5, 1, 5, six, 5 * sizeof(float));

  const auto k2 = db->ReadKeypoints(id2);
  ASSERT_EQ(k2.size(), 2u);
  EXPECT_EQ(k2[1].x, 10.5f);
  EXPECT_EQ(k2[1].y, 20.5f);
  EXPECT_EQ(k2[1].scale, 1.0f);
  EXPECT_EQ(k2[1].orientation, 0.0f);
  const auto k6 = db->ReadKeypoints(id6);
  ASSERT_EQ(k6.size(), 2u);
  EXPECT_EQ(db->NumKeypoints(id6), 2u);
  EXPECT_EQ(k6[0].x, 5.5f);
  EXPECT_NEAR(k6[0].scale, 3.0f, 1e-5);
  EXPECT_NEAR(k6[0].orientation, 0.4f, 1e-5);
  EXPECT_NEAR(k6[1].scale, 3.0f, 1e-5);  // (2 + 4) / 2
  EXPECT_NEAR(k6[1].orientation, 0.0f, 1e-6);
  EXPECT_THROW(db->ReadKeypoints(id5), Error);  // 5 columns is no COLMAP layout
}

TEST(Database, DescriptorsRoundTripLosslessly) {
  auto db = Database::Open(TestDir() + "/db.db");
  std::mt19937 rng(2);
  const image_t id = AddImage(db.get(), "a.jpg", 33, 128, &rng);
  ImageRecord b;
  b.name = "b.jpg";
  b.camera_id = db->ReadImage(id)->camera_id;
  const image_t idb = db->WriteImage(b);
  const FeatureDescriptors desc = RandomDescriptors(21, 256, &rng);
  db->WriteKeypoints(idb, RandomKeypoints(21, &rng));
  db->WriteDescriptors(idb, desc);
  db->WriteFeatureRecord(MakeRecord(idb, 21, 256));
  EXPECT_TRUE(db->ExistsDescriptors(idb));
  EXPECT_EQ(db->NumDescriptorsRows(), 2u);
  const FeatureDescriptors back = db->ReadDescriptorsFloat(idb);
  ASSERT_EQ(back.rows(), 21);
  ASSERT_EQ(back.cols(), 256);
  EXPECT_EQ(std::memcmp(back.data(), desc.data(), sizeof(float) * desc.size()), 0);
  RawDb raw(db->path());
  const auto row = raw.ReadBlob("descriptors", "image_id", idb);
  EXPECT_EQ(row.rows, 21);
  EXPECT_EQ(row.cols, 256);
  ASSERT_EQ(row.data.size(), 21u * 256u * 4u);
  float v;
  std::memcpy(&v, row.data.data() + (3 * 256 + 7) * 4, 4);  // row-major
  EXPECT_EQ(v, desc(3, 7));
  EXPECT_THROW(db->WriteDescriptors(idb, desc), Error);  // already there
}

TEST(Database, ReadDescriptorsFloatRejectsForeignBlobs) {
  auto db = Database::Open(TestDir() + "/db.db");
  std::mt19937 rng(4);
  const image_t ours = AddImage(db.get(), "ours.jpg", 10, 64, &rng);
  const camera_t cam = db->ReadImage(ours)->camera_id;
  RawDb raw(db->path());

  // COLMAP SIFT: uint8 N x 128.
  ImageRecord sift;
  sift.name = "sift.jpg";
  sift.camera_id = cam;
  const image_t id_sift = db->WriteImage(sift);
  std::vector<unsigned char> bytes(12 * 128, 7);
  raw.InsertBlob("descriptors", id_sift, 12, 128, bytes.data(), bytes.size());
  try {
    db->ReadDescriptorsFloat(id_sift);
    FAIL() << "uint8 descriptors were read as float";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("uint8"), std::string::npos) << e.what();
  }
  // A float-sized blob, but without an hddnet_features row.
  ImageRecord foreign;
  foreign.name = "foreign.jpg";
  foreign.camera_id = cam;
  const image_t id_foreign = db->WriteImage(foreign);
  std::vector<float> floats(4 * 16, 0.25f);
  raw.InsertBlob("descriptors", id_foreign, 4, 16, floats.data(), floats.size() * 4);
  EXPECT_THROW(db->ReadDescriptorsFloat(id_foreign), Error);
  // ... and with a record that disagrees on the dimension, or on the type.
  db->WriteFeatureRecord(MakeRecord(id_foreign, 4, 32));
  EXPECT_THROW(db->ReadDescriptorsFloat(id_foreign), Error);
  FeatureRecord uint8_record = MakeRecord(id_foreign, 4, 16);
  uint8_record.descriptor_type = "uint8";
  db->WriteFeatureRecord(uint8_record);
  EXPECT_THROW(db->ReadDescriptorsFloat(id_foreign), Error);
  db->WriteFeatureRecord(MakeRecord(id_foreign, 4, 16));
  EXPECT_EQ(db->ReadDescriptorsFloat(id_foreign)(3, 15), 0.25f);
  EXPECT_THROW(db->ReadDescriptorsFloat(12345), Error);
  EXPECT_EQ(db->ReadDescriptorsFloat(ours).cols(), 64);
}

TEST(Database, FeatureRecordsRoundTrip) {
  auto db = Database::Open(TestDir() + "/db.db");
  std::mt19937 rng(5);
  const image_t id = AddImage(db.get(), "a.jpg", 5, 8, &rng);
  auto r = db->ReadFeatureRecord(id);
  ASSERT_TRUE(r.has_value());
  const FeatureRecord expected = MakeRecord(id, 5, 8);
  EXPECT_EQ(r->image_id, id);
  EXPECT_EQ(r->descriptor_type, kDescriptorTypeFloat32);
  EXPECT_EQ(r->descriptor_dim, 8);
  EXPECT_EQ(r->model_hash, expected.model_hash);
  EXPECT_EQ(r->options_text, expected.options_text);
  EXPECT_EQ(r->num_keypoints, 5);
  EXPECT_EQ(r->created_utc, expected.created_utc);
  FeatureRecord changed = expected;
  changed.model_hash = "ffff";
  db->WriteFeatureRecord(changed);  // replaces
  EXPECT_EQ(db->ReadFeatureRecord(id)->model_hash, "ffff");
  EXPECT_EQ(db->NumFeatureRecords(), 1u);
  EXPECT_EQ(db->ReadAllFeatureRecords().size(), 1u);
  EXPECT_FALSE(db->ReadFeatureRecord(id + 1).has_value());
  FeatureRecord orphan = expected;
  orphan.image_id = 999;
  EXPECT_THROW(db->WriteFeatureRecord(orphan), Error);
}

TEST(Database, DeleteFeaturesRemovesEverythingOfTheImage) {
  auto db = Database::Open(TestDir() + "/db.db");
  std::mt19937 rng(8);
  std::vector<image_t> ids;
  for (int i = 0; i < 4; ++i) ids.push_back(AddImage(db.get(), Msg("im", i, ".jpg"), 10, 8, &rng));
  for (size_t i = 0; i < ids.size(); ++i) {
    for (size_t j = i + 1; j < ids.size(); ++j) {
      // Both orders, so the deleted image is sometimes the larger, sometimes the smaller id.
      if ((i + j) % 2) {
        db->WriteMatches(ids[i], ids[j], {{0, 1}});
      } else {
        db->WriteMatches(ids[j], ids[i], {{0, 1}});
      }
      TwoViewGeometry g;
      g.config = kTwoViewCalibrated;
      g.inlier_matches = {{0, 1}};
      db->WriteTwoViewGeometry(ids[i], ids[j], g);
    }
  }
  ASSERT_EQ(db->NumMatchesRows(), 6u);
  ASSERT_EQ(db->NumTwoViewGeometryRows(), 6u);
  const image_t victim = ids[1];  // neither the smallest nor the largest id
  db->DeleteFeatures(victim);
  EXPECT_FALSE(db->ExistsKeypoints(victim));
  EXPECT_FALSE(db->ExistsDescriptors(victim));
  EXPECT_FALSE(db->ReadFeatureRecord(victim).has_value());
  EXPECT_TRUE(db->ExistsImage(victim));  // the image itself stays
  EXPECT_EQ(db->NumMatchesRows(), 3u);
  EXPECT_EQ(db->NumTwoViewGeometryRows(), 3u);
  for (image_t other : ids) {
    if (other == victim) continue;
    EXPECT_FALSE(db->ExistsMatches(victim, other));
    EXPECT_FALSE(db->ExistsTwoViewGeometry(other, victim));
    EXPECT_TRUE(db->ExistsKeypoints(other));
  }
  EXPECT_TRUE(db->ExistsMatches(ids[0], ids[2]));
  EXPECT_TRUE(db->ExistsMatches(ids[2], ids[3]));
  EXPECT_TRUE(db->ExistsMatches(ids[0], ids[3]));
  // The features can be written again.
  db->WriteKeypoints(victim, RandomKeypoints(4, &rng));
  EXPECT_EQ(db->ReadKeypoints(victim).size(), 4u);
  db->ClearMatches();
  EXPECT_EQ(db->NumMatchesRows(), 0u);
}

// COLMAP SIFT at equal keypoint counts: the largest scales are kept with their own
// descriptor rows, in their order; HDD-Net features and matched databases are refused.
TEST(Database, CutKeepsTheLargestScaleFeatures) {
  const std::string path = TestDir() + "/cut.db";
  image_t a = 0, b = 0;
  {
    auto db = Database::Open(path);
    ImageRecord image;
    image.camera_id = db->WriteCamera(MakeCamera());
    image.name = "a.jpg";
    a = db->WriteImage(image);
    image.name = "b.jpg";
    b = db->WriteImage(image);
    FeatureKeypoints k(5);
    FeatureDescriptors d(5, 3);
    const float scales[5] = {1, 5, 3, 5, 2};
    for (int i = 0; i < 5; ++i) {
      k[i].x = static_cast<float>(i);
      k[i].scale = scales[i];
      d.row(i).setConstant(static_cast<float>(i));
    }
    db->WriteKeypoints(a, k);
    db->WriteDescriptors(a, d);
    k.resize(2);
    db->WriteKeypoints(b, k);
    db->WriteDescriptors(b, d.topRows(2));
  }
  EXPECT_EQ(CutFeaturesToLargestScale(path, 3), 1u);  // b has 2: untouched
  {
    auto db = Database::Open(path);
    const FeatureKeypoints k = db->ReadKeypoints(a);
    db->WriteFeatureRecord(MakeRecord(a, 3, 3));  // ReadDescriptorsFloat reads only ours
    const FeatureDescriptors d = db->ReadDescriptorsFloat(a);
    ASSERT_EQ(k.size(), 3u);
    ASSERT_EQ(d.rows(), 3);
    // Scales 5, 5 and 3: rows 1, 2 and 3, in their order.
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(k[i].x, static_cast<float>(i + 1));
      EXPECT_EQ(d(i, 0), static_cast<float>(i + 1));
    }
    EXPECT_EQ(db->ReadKeypoints(b).size(), 2u);
  }
  {
    auto db = Database::Open(path);
    db->WriteMatches(a, b, {{0, 1}});  // checked before any image
  }
  EXPECT_NE(testing::ErrorText([&] { CutFeaturesToLargestScale(path, 1); }).find("has matches"),
            std::string::npos);
  // HDD-Net features (with their record) are extracted at the budget instead.
  const std::string ours = TestDir() + "/ours.db";
  std::mt19937 rng(3);
  {
    auto db = Database::Open(ours);
    AddImage(db.get(), "c.jpg", 6, 4, &rng);
  }
  EXPECT_NE(testing::ErrorText([&] { CutFeaturesToLargestScale(ours, 2); }).find("HDD-Net features"),
            std::string::npos);
  EXPECT_EQ(Database::OpenReadOnly(ours)->NumKeypoints(1), 6u);  // nothing written
}

}  // namespace
}  // namespace hddnet
