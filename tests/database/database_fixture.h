// What the database tests share: a fresh directory per test, raw SQLite access to look at
// what the Database class really stored, and random features.
#pragma once

#include "database/database.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <filesystem>
#include <map>
#include <random>
#include <string>
#include <vector>

namespace hddnet {
namespace database_test {

namespace fs = std::filesystem;

// A fresh directory per test, under the build tree's test_tmp.
inline std::string TestDir() {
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

inline Camera MakeCamera(double f = 500) {
  Camera camera;
  camera.model_id = kPinhole;
  camera.width = 640;
  camera.height = 480;
  camera.params = {f, f + 1, 320, 240};
  camera.prior_focal_length = true;
  return camera;
}

inline FeatureKeypoints RandomKeypoints(size_t n, std::mt19937* rng) {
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

inline FeatureDescriptors RandomDescriptors(int n, int d, std::mt19937* rng) {
  std::normal_distribution<float> g;
  FeatureDescriptors desc(n, d);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < d; ++j) desc(i, j) = g(*rng);
    desc.row(i).normalize();
  }
  return desc;
}

inline FeatureRecord MakeRecord(image_t image_id, int n, int d) {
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
inline image_t AddImage(Database* db, const std::string& name, int n, int d, std::mt19937* rng) {
  ImageRecord image;
  image.name = name;
  image.camera_id = db->WriteCamera(MakeCamera());
  const image_t id = db->WriteImage(image);
  db->WriteKeypoints(id, RandomKeypoints(static_cast<size_t>(n), rng));
  db->WriteDescriptors(id, RandomDescriptors(n, d, rng));
  db->WriteFeatureRecord(MakeRecord(id, n, d));
  return id;
}

inline std::map<std::string, std::string> SchemaSql(const std::string& path) {
  RawDb raw(path);
  std::map<std::string, std::string> schema;
  for (const std::string& name : raw.Column("SELECT name FROM sqlite_master")) {
    schema[name] = raw.Scalar("SELECT sql FROM sqlite_master WHERE name = '" + name + "'");
  }
  return schema;
}

}  // namespace database_test
}  // namespace hddnet
