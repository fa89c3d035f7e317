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
