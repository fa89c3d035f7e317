#include "database/database.h"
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

namespace fs = std::filesystem;

// A fresh directory per test, under the build tree's test_tmp.
std::string TestDir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "database_test" /
                       (std::string(info->test_suite_name()) + "." + info->name());
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir.string();
}

// Direct SQLite access, to look at what the Database class really stored.
class RawDb {
 public:
  explicit RawDb(const std::string& path) {
    EXPECT_EQ(sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE,
                              nullptr),
              SQLITE_OK);
  }
  ~RawDb() { sqlite3_close_v2(db_); }
  void Exec(const std::string& sql) {
    char* err = nullptr;
    ASSERT_EQ(sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err), SQLITE_OK)
        << sql << ": " << (err ? err : "");
  }
  // First column of every row as text ("NULL" for NULL).
  std::vector<std::string> Column(const std::string& sql) {
    std::vector<std::string> out;
    sqlite3_stmt* stmt = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK) << sql;
    while (stmt && sqlite3_step(stmt) == SQLITE_ROW) {
      const unsigned char* t = sqlite3_column_text(stmt, 0);
      out.push_back(t ? reinterpret_cast<const char*>(t) : "NULL");
    }
    sqlite3_finalize(stmt);
    return out;
  }
  std::string Scalar(const std::string& sql) {
    const auto c = Column(sql);
    return c.empty() ? "" : c[0];
  }
  // (rows, cols, blob bytes) of a blob table row.
  struct BlobRow {
    int64_t rows = -1, cols = -1;
    std::vector<unsigned char> data;
  };
  BlobRow ReadBlob(const std::string& table, const std::string& key, int64_t id) {
    BlobRow row;
    sqlite3_stmt* stmt = nullptr;
    const std::string sql = "SELECT rows, cols, data FROM " + table + " WHERE " + key + " = ?";
    EXPECT_EQ(sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK);
    sqlite3_bind_int64(stmt, 1, id);
    if (sqlite3_step(stmt) == SQLITE_ROW) {
      row.rows = sqlite3_column_int64(stmt, 0);
      row.cols = sqlite3_column_int64(stmt, 1);
      const auto* p = static_cast<const unsigned char*>(sqlite3_column_blob(stmt, 2));
      row.data.assign(p, p + sqlite3_column_bytes(stmt, 2));
    }
    sqlite3_finalize(stmt);
    return row;
  }
  void InsertBlob(const std::string& table, int64_t id, int64_t rows, int64_t cols,
                  const void* data, size_t bytes) {
    sqlite3_stmt* stmt = nullptr;
    const std::string sql =
        "INSERT INTO " + table + "(image_id, rows, cols, data) VALUES(?, ?, ?, ?)";
    ASSERT_EQ(sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK);
    sqlite3_bind_int64(stmt, 1, id);
    sqlite3_bind_int64(stmt, 2, rows);
    sqlite3_bind_int64(stmt, 3, cols);
    sqlite3_bind_blob(stmt, 4, data, static_cast<int>(bytes), SQLITE_TRANSIENT);
    EXPECT_EQ(sqlite3_step(stmt), SQLITE_DONE) << sqlite3_errmsg(db_);
    sqlite3_finalize(stmt);
  }

 private:
  sqlite3* db_ = nullptr;
};

Camera MakeCamera(double f = 500) {
  Camera camera;
  camera.model_id = kPinhole;
  camera.width = 640;
  camera.height = 480;
  camera.params = {f, f + 1, 320, 240};
  camera.prior_focal_length = true;
  return camera;
}

FeatureKeypoints RandomKeypoints(size_t n, std::mt19937* rng) {
  std::uniform_real_distribution<float> u(0.5f, 639.5f);
  std::uniform_real_distribution<float> s(1.0f, 8.0f);
  std::uniform_real_distribution<float> o(-3.0f, 3.0f);
  FeatureKeypoints kps(n);
  for (auto& kp : kps) {
    kp.x = u(*rng);
    kp.y = u(*rng) * 0.75f;
    kp.scale = s(*rng);
    kp.orientation = o(*rng);
  }
  return kps;
}

FeatureDescriptors RandomDescriptors(int n, int d, std::mt19937* rng) {
  std::normal_distribution<float> g;
  FeatureDescriptors desc(n, d);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < d; ++j) desc(i, j) = g(*rng);
    desc.row(i).normalize();
  }
  return desc;
}

FeatureRecord MakeRecord(image_t image_id, int n, int d) {
  FeatureRecord r;
  r.image_id = image_id;
  r.descriptor_dim = d;
  r.model_hash = "0123456789abcdef";
  r.options_text = "max_keypoints=2048\nnms=15\n";
  r.num_keypoints = n;
  r.created_utc = "2024-05-06T07:08:09Z";
  return r;
}

// Writes a camera, an image and features; returns the image id.
image_t AddImage(Database* db, const std::string& name, int n, int d, std::mt19937* rng) {
  ImageRecord image;
  image.name = name;
  image.camera_id = db->WriteCamera(MakeCamera());
  const image_t id = db->WriteImage(image);
  db->WriteKeypoints(id, RandomKeypoints(static_cast<size_t>(n), rng));
  db->WriteDescriptors(id, RandomDescriptors(n, d, rng));
  db->WriteFeatureRecord(MakeRecord(id, n, d));
  return id;
}

std::map<std::string, std::string> SchemaSql(const std::string& path) {
  RawDb raw(path);
  std::map<std::string, std::string> schema;
  for (const std::string& name : raw.Column("SELECT name FROM sqlite_master")) {
    schema[name] = raw.Scalar("SELECT sql FROM sqlite_master WHERE name = '" + name + "'");
  }
  return schema;
}

TEST(PairId, MatchesColmapFormula) {
  EXPECT_EQ(ImagePairToPairId(1, 2), 2147483649ULL);
  EXPECT_EQ(ImagePairToPairId(2, 1), 2147483649ULL);
  EXPECT_EQ(ImagePairToPairId(7, 3), 3ULL * 2147483647ULL + 7ULL);
  const pair_t big = ImagePairToPairId(2147483646, 2147483645);
  EXPECT_EQ(big, 2147483645ULL * 2147483647ULL + 2147483646ULL);
  std::mt19937 rng(3);
  std::uniform_int_distribution<image_t> id(1, 2147483646);
  for (int i = 0; i < 1000; ++i) {
    const image_t a = id(rng), b = id(rng);
    image_t x = 0, y = 0;
    PairIdToImagePair(ImagePairToPairId(a, b), &x, &y);
    EXPECT_EQ(x, std::min(a, b));
    EXPECT_EQ(y, std::max(a, b));
  }
}

TEST(Database, NewDatabaseHasColmapSchemaAndPragmas) {
  const std::string path = TestDir() + "/new.db";
  { auto db = Database::Open(path); }
  RawDb raw(path);
  EXPECT_EQ(raw.Scalar("PRAGMA user_version"), "3800");
  EXPECT_EQ(raw.Scalar("PRAGMA journal_mode"), "wal");
  const auto tables = raw.Column("SELECT name FROM sqlite_master WHERE type = 'table'");
  const std::set<std::string> names(tables.begin(), tables.end());
  for (const char* t : {"cameras", "images", "keypoints", "descriptors", "matches",
                        "two_view_geometries", "hddnet_features", "sqlite_sequence"}) {
    EXPECT_TRUE(names.count(t)) << t;
  }
  EXPECT_EQ(raw.Scalar("SELECT sql FROM sqlite_master WHERE name = 'index_name'"),
            "CREATE UNIQUE INDEX index_name ON images(name)");
  // Reopening an existing database of ours changes nothing in the schema.
  const auto before = SchemaSql(path);
  { auto db = Database::Open(path); }
  EXPECT_EQ(SchemaSql(path), before);
}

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

TEST(Database, MatchesSwapColumnsForTheLargerIdFirst) {
  auto db = Database::Open(TestDir() + "/db.db");
  std::mt19937 rng(6);
  const image_t id1 = AddImage(db.get(), "a.jpg", 50, 8, &rng);
  const image_t id2 = AddImage(db.get(), "b.jpg", 60, 8, &rng);
  const image_t id3 = AddImage(db.get(), "c.jpg", 70, 8, &rng);
  ASSERT_LT(id1, id2);
  const FeatureMatches m21 = {{3, 40}, {59, 0}, {10, 11}};  // indices (in id2, in id1)
  db->WriteMatches(id2, id1, m21);
  EXPECT_TRUE(db->ExistsMatches(id1, id2));
  EXPECT_TRUE(db->ExistsMatches(id2, id1));
  EXPECT_EQ(db->ReadMatches(id2, id1), m21);
  const FeatureMatches m12 = db->ReadMatches(id1, id2);
  ASSERT_EQ(m12.size(), 3u);
  for (size_t i = 0; i < m21.size(); ++i) {
    EXPECT_EQ(m12[i].first, m21[i].second);
    EXPECT_EQ(m12[i].second, m21[i].first);
  }
  // Raw blob: uint32 N x 2, column 0 = keypoints of the smaller id.
  RawDb raw(db->path());
  const auto row = raw.ReadBlob("matches", "pair_id",
                                static_cast<int64_t>(ImagePairToPairId(id1, id2)));
  EXPECT_EQ(row.rows, 3);
  EXPECT_EQ(row.cols, 2);
  ASSERT_EQ(row.data.size(), 3u * 2u * 4u);
  uint32_t blob[6];
  std::memcpy(blob, row.data.data(), sizeof(blob));
  EXPECT_EQ(blob[0], 40u);
  EXPECT_EQ(blob[1], 3u);
  EXPECT_EQ(blob[2], 0u);
  EXPECT_EQ(blob[3], 59u);
  // In-order writes are not swapped.
  db->WriteMatches(id1, id3, {{1, 2}});
  const auto row13 = raw.ReadBlob("matches", "pair_id",
                                  static_cast<int64_t>(ImagePairToPairId(id1, id3)));
  ASSERT_EQ(row13.data.size(), 8u);
  std::memcpy(blob, row13.data.data(), 8);
  EXPECT_EQ(blob[0], 1u);
  EXPECT_EQ(blob[1], 2u);
  EXPECT_EQ(db->NumMatchesRows(), 2u);
  EXPECT_TRUE(db->ReadMatches(id2, id3).empty());

  EXPECT_THROW(db->WriteMatches(id1, id2, m12), Error);   // already there
  EXPECT_THROW(db->WriteMatches(id1, id1, {}), Error);    // self pair
  EXPECT_THROW(db->WriteMatches(id2, id3, {{60, 0}}), Error);  // index out of range
  EXPECT_THROW(db->WriteMatches(id2, 999, {}), Error);    // no keypoints
  EXPECT_FALSE(db->ExistsMatches(id2, id3));
}

TEST(Database, TwoViewGeometryRoundTripInBothOrders) {
  auto db = Database::Open(TestDir() + "/db.db");
  std::mt19937 rng(7);
  const image_t id1 = AddImage(db.get(), "a.jpg", 20, 8, &rng);
  const image_t id2 = AddImage(db.get(), "b.jpg", 20, 8, &rng);
  TwoViewGeometry g;
  g.config = kTwoViewCalibrated;
  g.inlier_matches = {{1, 2}, {5, 19}};
  g.F << 0, -1, 2, 1, 0, -3, -2, 3, 0;
  g.E << 1, 2, 3, 4, 5, 6, 7, 8, 10;
  g.H << 2, 0, 5, 0, 2, -1, 0, 0, 1;
  db->WriteTwoViewGeometry(id2, id1, g);  // given in the (id2, id1) order
  EXPECT_TRUE(db->ExistsTwoViewGeometry(id1, id2));
  EXPECT_EQ(db->NumTwoViewGeometryRows(), 1u);
  const auto same = db->ReadTwoViewGeometry(id2, id1);
  ASSERT_TRUE(same.has_value());
  EXPECT_EQ(same->config, kTwoViewCalibrated);
  EXPECT_EQ(same->inlier_matches, g.inlier_matches);
  EXPECT_TRUE(same->F.isApprox(g.F));
  EXPECT_TRUE(same->E.isApprox(g.E));
  EXPECT_TRUE(same->H.isApprox(g.H));
  const auto other = db->ReadTwoViewGeometry(id1, id2);
  ASSERT_TRUE(other.has_value());
  EXPECT_EQ(other->inlier_matches, (FeatureMatches{{2, 1}, {19, 5}}));
  EXPECT_TRUE(other->F.isApprox(g.F.transpose()));
  EXPECT_TRUE(other->E.isApprox(g.E.transpose()));
  EXPECT_TRUE((other->H * g.H).isApprox(Eigen::Matrix3d::Identity()));
  EXPECT_FALSE(db->ReadTwoViewGeometry(id1, 99).has_value());
  // Stored blob: column 0 belongs to the smaller id; F stored row-major for (id1, id2).
  RawDb raw(db->path());
  const auto row = raw.ReadBlob("two_view_geometries", "pair_id",
                                static_cast<int64_t>(ImagePairToPairId(id1, id2)));
  ASSERT_EQ(row.data.size(), 16u);
  uint32_t first[2];
  std::memcpy(first, row.data.data(), 8);
  EXPECT_EQ(first[0], 2u);
  EXPECT_EQ(first[1], 1u);
  EXPECT_EQ(raw.Scalar("SELECT length(F) FROM two_view_geometries"), "72");
  EXPECT_EQ(raw.Scalar("SELECT length(qvec) || ',' || length(tvec) FROM two_view_geometries"),
            "32,24");
  EXPECT_THROW(db->WriteTwoViewGeometry(id1, id2, g), Error);
  db->ClearTwoViewGeometries();
  EXPECT_EQ(db->NumTwoViewGeometryRows(), 0u);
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

TEST(Database, TransactionRollsBackUnlessCommitted) {
  const std::string path = TestDir() + "/db.db";
  std::mt19937 rng(9);
  {
    auto db = Database::Open(path);
    {
      Database::Transaction transaction(db.get());
      AddImage(db.get(), "a.jpg", 10, 8, &rng);
      AddImage(db.get(), "b.jpg", 10, 8, &rng);
      EXPECT_EQ(db->NumImages(), 2u);  // visible inside the transaction
    }
    EXPECT_EQ(db->NumImages(), 0u);
    EXPECT_EQ(db->NumCameras(), 0u);
    EXPECT_EQ(db->NumKeypointsRows(), 0u);
    EXPECT_EQ(db->NumDescriptorsRows(), 0u);
    EXPECT_EQ(db->NumFeatureRecords(), 0u);
    {
      Database::Transaction transaction(db.get());
      AddImage(db.get(), "c.jpg", 10, 8, &rng);
      {
        // Nested: an inner rollback keeps the outer writes.
        Database::Transaction inner(db.get());
        AddImage(db.get(), "d.jpg", 10, 8, &rng);
      }
      EXPECT_FALSE(db->ExistsImageWithName("d.jpg"));
      transaction.Commit();
      EXPECT_THROW(transaction.Commit(), Error);
    }
    // An exception inside the scope rolls back too.
    try {
      Database::Transaction transaction(db.get());
      AddImage(db.get(), "e.jpg", 10, 8, &rng);
      AddImage(db.get(), "c.jpg", 10, 8, &rng);  // duplicate name: throws
      transaction.Commit();
    } catch (const Error&) {
    }
    EXPECT_FALSE(db->ExistsImageWithName("e.jpg"));
  }
  // What was committed is in the file.
  auto db = Database::Open(path);
  EXPECT_EQ(db->NumImages(), 1u);
  EXPECT_TRUE(db->ExistsImageWithName("c.jpg"));
  EXPECT_EQ(db->NumKeypointsRows(), 1u);
}

TEST(Database, RejectsNonSqliteFileWithoutTouchingIt) {
  const std::string dir = TestDir();
  const std::string path = dir + "/not_a_db.db";
  std::string content = "This is a text file, not a database.\n";
  for (int i = 0; i < 200; ++i) content += "line " + std::to_string(i) + "\n";
  WriteFileAtomic(path, content);
  try {
    Database::Open(path);
    FAIL() << "opened a text file";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
  EXPECT_EQ(ReadFileToString(path), content);
  // A short file (less than a header), and random bytes.
  WriteFileAtomic(path, "SQLite");
  EXPECT_THROW(Database::Open(path), Error);
  EXPECT_EQ(ReadFileToString(path), "SQLite");
  std::string noise(4096, '\0');
  std::mt19937 rng(10);
  for (char& c : noise) c = static_cast<char>(rng());
  WriteFileAtomic(path, noise);
  EXPECT_THROW(Database::Open(path), Error);
  EXPECT_EQ(ReadFileToString(path), noise);
  // No side files were left behind.
  for (const char* suffix : {"-wal", "-shm", "-journal"}) {
    EXPECT_FALSE(fs::exists(path + suffix)) << suffix;
  }
  // A directory is not a database either.
  EXPECT_THROW(Database::Open(dir), Error);
  // An empty file is a new database.
  WriteFileAtomic(path, "");
  auto db = Database::Open(path);
  EXPECT_EQ(db->NumImages(), 0u);
}

TEST(Database, RejectsIncompatibleColmapTablesWithoutTouchingTheFile) {
  const std::string dir = TestDir();
  struct Case {
    const char* name;
    const char* ddl;
  };
  const Case cases[] = {
      {"missing column", "CREATE TABLE cameras (camera_id INTEGER PRIMARY KEY, model INTEGER)"},
      {"wrong type", "CREATE TABLE keypoints (image_id INTEGER PRIMARY KEY, rows INTEGER, "
                     "cols INTEGER, data REAL)"},
      {"not a rowid key", "CREATE TABLE matches (pair_id TEXT PRIMARY KEY, rows INTEGER, "
                          "cols INTEGER, data BLOB)"},
      // A future COLMAP's column that our INSERTs could not fill (4.x's descriptors.type
      // is known and written: TellsColmapSchemasApart).
      {"future column", "CREATE TABLE keypoints (image_id INTEGER PRIMARY KEY NOT NULL, "
                        "rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB, "
                        "sensor INTEGER NOT NULL)"},
      {"a view", "CREATE TABLE t (x); CREATE VIEW cameras AS SELECT * FROM t"},
  };
  int n = 0;
  for (const Case& c : cases) {
    const std::string path = dir + "/bad" + std::to_string(n++) + ".db";
    {
      RawDb raw(path);
      raw.Exec(c.ddl);
      raw.Exec("CREATE TABLE foo (x INTEGER); INSERT INTO foo VALUES (1), (2)");
    }
    const std::string before = ReadFileToString(path);
    try {
      Database::Open(path);
      ADD_FAILURE() << c.name << ": opened";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("not modified"), std::string::npos) << e.what();
    }
    EXPECT_EQ(ReadFileToString(path), before) << c.name;
  }
}


ColmapSchema DetectReadOnly(const std::string& path) {
  sqlite3* h = nullptr;
  EXPECT_EQ(sqlite3_open_v2(path.c_str(), &h, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  const ColmapSchema schema = DetectColmapSchema(h, path);
  sqlite3_close_v2(h);
  return schema;
}

TEST(Database, TellsColmapSchemasApart) {
  const std::string dir = TestDir();
  struct Case {
    std::string ddl;
    const char* version;
    bool priors, frames, typed;
  };
  const Case cases[] = {
      {"", "COLMAP 3.8", true, false, false},
      // COLMAP 3.4's two_view_geometries (the 2019 Aachen database.db): no F/E/H/qvec/tvec.
      {"CREATE TABLE two_view_geometries (pair_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER "
       "NOT NULL, cols INTEGER NOT NULL, data BLOB, config INTEGER NOT NULL);"
       "PRAGMA user_version = 3400;",
       "COLMAP 3.x before 3.8", true, false, false},
      {testing::ColmapDdl310(), "COLMAP 3.10 or 3.11", false, false, false},
      {testing::ColmapDdl310() + testing::ddl::kRigsFrames, "COLMAP 3.12 or a later 3.x", false, true, false},
      {testing::ColmapDdl40(), "COLMAP 4.x", false, true, true},
  };
  int n = 0;
  for (const Case& c : cases) {
    const std::string path = dir + "/v" + std::to_string(n++) + ".db";
    if (c.ddl.empty()) {
      Database::Open(path);
    } else {
      RawDb raw(path);
      raw.Exec(c.ddl);
    }
    const ColmapSchema schema = DetectReadOnly(path);
    EXPECT_EQ(schema.version, c.version);
    EXPECT_EQ(schema.images_have_priors, c.priors) << c.version;
    EXPECT_EQ(schema.has_frames, c.frames) << c.version;
    EXPECT_EQ(schema.descriptors_have_type, c.typed) << c.version;
    EXPECT_EQ(schema.Is38Layout(), c.priors && !c.frames && !c.typed) << c.version;
    // Each opens, and its COLMAP tables are what that COLMAP made (ours added beside).
    auto db = Database::Open(path);
    EXPECT_EQ(db->schema().version, c.version);
  }
}

// What COLMAP 4's own extractor writes for a new image: a one-camera rig, a frame, the
// frame_data row linking them; float descriptors with cols in bytes and a type.
TEST(Database, WritesColmap4Layout) {
  const std::string path = TestDir() + "/v40.db";
  {
    RawDb raw(path);
    raw.Exec(testing::ColmapDdl40());
  }
  std::mt19937 rng(3);
  auto db = Database::Open(path);
  const image_t a = AddImage(db.get(), "a.jpg", 17, 128, &rng);
  ImageRecord b;
  b.name = "b.jpg";
  b.camera_id = db->ReadImage(a)->camera_id;
  const image_t ib = db->WriteImage(b);
  const FeatureDescriptors desc = RandomDescriptors(9, 128, &rng);
  db->WriteKeypoints(ib, RandomKeypoints(9, &rng));
  db->WriteDescriptors(ib, desc);
  db->WriteFeatureRecord(MakeRecord(ib, 9, 128));

  RawDb raw(path);
  const std::string cam = std::to_string(b.camera_id);
  EXPECT_EQ(raw.Column("SELECT ref_sensor_id || ' ' || ref_sensor_type FROM rigs"),
            (std::vector<std::string>{cam + " 0"}));
  EXPECT_EQ(raw.Scalar("SELECT COUNT(*) FROM frames"), "2");
  EXPECT_EQ(raw.Column("SELECT data_id || ' ' || sensor_id || ' ' || sensor_type FROM frame_data "
                       "ORDER BY data_id"),
            (std::vector<std::string>{std::to_string(a) + " " + cam + " 0",
                                      std::to_string(ib) + " " + cam + " 0"}));
  EXPECT_EQ(raw.Scalar("SELECT COUNT(*) FROM frames JOIN rigs USING (rig_id)"), "2");
  EXPECT_EQ(raw.Column("SELECT type || ' ' || rows || ' ' || cols || ' ' || length(data) FROM "
                       "descriptors ORDER BY image_id"),
            (std::vector<std::string>{"-1 17 512 8704", "-1 9 512 4608"}));
  EXPECT_EQ(raw.Scalar("PRAGMA user_version"), "4030000");  // left as COLMAP wrote it
  const FeatureDescriptors back = db->ReadDescriptorsFloat(ib);
  ASSERT_EQ(back.rows(), 9);
  ASSERT_EQ(back.cols(), 128);
  EXPECT_EQ(std::memcmp(back.data(), desc.data(), sizeof(float) * desc.size()), 0);
  EXPECT_EQ(db->ReadImage(ib)->name, "b.jpg");

  // A SIFT row (type 0, uint8 N x 128) is not read as ours.
  ImageRecord sift;
  sift.name = "sift.jpg";
  sift.camera_id = b.camera_id;
  const image_t is = db->WriteImage(sift);
  std::vector<unsigned char> bytes(4 * 128, 7);
  raw.Exec("INSERT INTO descriptors (image_id, type, rows, cols, data) VALUES (" +
           std::to_string(is) + ", 0, 4, 128, zeroblob(512))");
  try {
    db->ReadDescriptorsFloat(is);
    ADD_FAILURE() << "SIFT descriptors were read as hddnet's";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("COLMAP descriptor type 0"), std::string::npos)
        << e.what();
  }
  // A pose prior has no column to go to (pose_priors is not written).
  ImageRecord prior;
  prior.name = "prior.jpg";
  prior.camera_id = b.camera_id;
  prior.prior_t = {1, 2, 3};
  EXPECT_THROW(db->WriteImage(prior), Error);
  EXPECT_FALSE(db->ExistsImageWithName("prior.jpg"));
}

// A COLMAP 4 that opened a 3.8 database added empty rig / frame tables and
// descriptors.type NOT NULL DEFAULT 0 (= SIFT). Its images have no frames (COLMAP makes
// them in memory for all images when there are none), so new images get none either; our
// descriptor rows still get type -1, not the default that would call them SIFT.
TEST(Database, WritesA38DatabaseThatColmap4HasUpgraded) {
  const std::string path = TestDir() + "/upgraded.db";
  std::mt19937 rng(5);
  {
    auto db = Database::Open(path);
    AddImage(db.get(), "old.jpg", 5, 64, &rng);
  }
  {
    RawDb raw(path);
    raw.Exec(std::string(testing::ddl::kRigsFrames) +
             "ALTER TABLE descriptors ADD COLUMN type INTEGER NOT NULL DEFAULT 0;"
             "PRAGMA user_version = 4030000;");
  }
  auto db = Database::Open(path);
  EXPECT_EQ(db->schema().version, "COLMAP 4.x");
  EXPECT_TRUE(db->schema().images_have_priors);
  const image_t id = AddImage(db.get(), "new.jpg", 6, 64, &rng);
  RawDb raw(path);
  EXPECT_EQ(raw.Scalar("SELECT COUNT(*) FROM frames"), "0");
  EXPECT_EQ(raw.Scalar("SELECT COUNT(*) FROM frame_data"), "0");
  EXPECT_EQ(raw.Scalar("SELECT type || ' ' || cols FROM descriptors WHERE image_id = " +
                       std::to_string(id)),
            "-1 256");
  EXPECT_EQ(db->ReadDescriptorsFloat(id).cols(), 64);
  // The row written before the upgrade got the default, 0 = SIFT, but is still ours:
  // 4 bytes per value and its hddnet_features row say so.
  EXPECT_EQ(raw.Scalar("SELECT type || ' ' || cols FROM descriptors WHERE image_id = 1"), "0 64");
  EXPECT_EQ(db->ReadDescriptorsFloat(1).cols(), 64);
  EXPECT_EQ(db->ReadDescriptorsFloat(1).rows(), 5);
}

TEST(Database, ColmapThreeEightIsNotRunOnNewerSchemas) {
  const std::string dir = TestDir();
  const std::string v38 = dir + "/v38.db", v40 = dir + "/v40.db", v310 = dir + "/v310.db";
  Database::Open(v38);
  {
    RawDb raw(v40);
    raw.Exec(testing::ColmapDdl40());
    RawDb raw310(v310);
    raw310.Exec(testing::ColmapDdl310());
  }
  EXPECT_NO_THROW(CheckDatabaseForColmap38(v38, "mapper"));
  EXPECT_NO_THROW(CheckDatabaseForColmap38(dir + "/missing.db", "mapper"));
  for (const auto& [path, version] : {std::pair<std::string, std::string>{v40, "COLMAP 4.x"},
                                      {v310, "COLMAP 3.10 or 3.11"}}) {
    const std::string before = ReadFileToString(path);
    try {
      CheckDatabaseForColmap38(path, "matches_importer");
      ADD_FAILURE() << version << ": accepted";
    } catch (const Error& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find(path), std::string::npos) << what;
      EXPECT_NE(what.find(version), std::string::npos) << what;
      EXPECT_NE(what.find("matches_importer"), std::string::npos) << what;
    }
    EXPECT_EQ(ReadFileToString(path), before) << version;
  }
}

TEST(Database, PreservesForeignTablesAndRows) {
  const std::string path = TestDir() + "/user.db";
  {
    RawDb raw(path);
    raw.Exec("PRAGMA user_version = 77");
    raw.Exec("CREATE TABLE foo (id INTEGER PRIMARY KEY, label TEXT NOT NULL)");
    raw.Exec("INSERT INTO foo(label) VALUES ('alpha'), ('beta'), ('gamma')");
  }
  std::mt19937 rng(11);
  {
    auto db = Database::Open(path);
    AddImage(db.get(), "a.jpg", 5, 8, &rng);
  }
  {
    auto db = Database::Open(path);  // and again, now with our tables present
    EXPECT_EQ(db->NumImages(), 1u);
  }
  RawDb raw(path);
  EXPECT_EQ(raw.Column("SELECT label FROM foo ORDER BY id"),
            (std::vector<std::string>{"alpha", "beta", "gamma"}));
  EXPECT_EQ(raw.Scalar("PRAGMA user_version"), "77");  // not ours to change
}

// A user's tables, views and triggers (here an audit log of new images, and a trigger
// that refuses a name) live on: ours write around them, the trigger fires, and a write
// the trigger aborts leaves nothing half-done.
TEST(Database, KeepsForeignTriggersAndViews) {
  const std::string path = TestDir() + "/triggers.db";
  { auto db = Database::Open(path); }
  {
    RawDb raw(path);
    raw.Exec("CREATE TABLE audit (name TEXT NOT NULL)");
    raw.Exec("CREATE TRIGGER log_images AFTER INSERT ON images BEGIN "
             "INSERT INTO audit VALUES (new.name); END");
    raw.Exec("CREATE TRIGGER no_tmp BEFORE INSERT ON images WHEN new.name LIKE 'tmp%' BEGIN "
             "SELECT RAISE(ABORT, 'no tmp images'); END");
    raw.Exec("CREATE VIEW named AS SELECT name FROM images");
  }
  std::mt19937 rng(5);
  {
    auto db = Database::Open(path);
    AddImage(db.get(), "a.jpg", 5, 8, &rng);
    Database::Transaction txn(db.get());
    AddImage(db.get(), "b.jpg", 5, 8, &rng);
    const std::string msg = testing::ErrorText([&] { AddImage(db.get(), "tmp.jpg", 5, 8, &rng); });
    EXPECT_NE(msg.find("no tmp images"), std::string::npos) << msg;
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    // The transaction is abandoned: b.jpg goes with it.
  }
  RawDb raw(path);
  EXPECT_EQ(raw.Column("SELECT name FROM audit"), (std::vector<std::string>{"a.jpg"}));
  EXPECT_EQ(raw.Column("SELECT name FROM named"), (std::vector<std::string>{"a.jpg"}));
  EXPECT_EQ(raw.Scalar("SELECT count(*) FROM sqlite_master WHERE type = 'trigger'"), "2");
  EXPECT_EQ(raw.Scalar("SELECT count(*) FROM keypoints"), "1");
  EXPECT_EQ(raw.Scalar("PRAGMA integrity_check"), "ok");
}

TEST(Database, UpgradesOldTwoViewGeometriesLikeColmap) {
  // COLMAP < 3.5 two_view_geometries had no qvec/tvec; COLMAP's UpdateSchema adds them.
  const std::string path = TestDir() + "/old.db";
  {
    RawDb raw(path);
    raw.Exec("CREATE TABLE two_view_geometries (pair_id INTEGER PRIMARY KEY NOT NULL, "
             "rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB, config INTEGER NOT NULL, "
             "F BLOB, E BLOB, H BLOB)");
    raw.Exec("INSERT INTO two_view_geometries VALUES (2147483649, 0, 2, x'', 2, x'', x'', x'')");
    raw.Exec("PRAGMA user_version = 3400");
  }
  { auto db = Database::Open(path); }
  RawDb raw(path);
  const auto columns = raw.Column("SELECT name FROM pragma_table_info('two_view_geometries')");
  EXPECT_EQ(columns, (std::vector<std::string>{"pair_id", "rows", "cols", "data", "config", "F",
                                               "E", "H", "qvec", "tvec"}));
  EXPECT_EQ(raw.Scalar("SELECT COUNT(*) FROM two_view_geometries"), "1");
  EXPECT_EQ(raw.Scalar("PRAGMA user_version"), "3400");
}

}  // namespace
}  // namespace hddnet
