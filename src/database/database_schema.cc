#include "database/database.h"

#include "database/statement.h"

#include <sqlite3.h>
#include <sys/stat.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>

namespace hddnet {

using database_internal::HasColumn;
using database_internal::HasTable;
using database_internal::SqliteMessage;
using database_internal::SystemReason;
using database_internal::Statement;

// Opening, schema detection and creation, transactions and row counts. Cameras and images
// are in database_images.cc, keypoints and descriptors in database_features.cc, matches
// and two-view geometries in database_matches.cc.

namespace {

// COLMAP 3.8's DDL, character for character (SQLite stores it in sqlite_master with
// "IF NOT EXISTS" dropped, so a file we create has the same schema text as one made by
// `colmap database_creator`).
const char* const kCreateCamerasSql =
    "CREATE TABLE IF NOT EXISTS cameras"
    "   (camera_id            INTEGER  PRIMARY KEY AUTOINCREMENT  NOT NULL,"
    "    model                INTEGER                             NOT NULL,"
    "    width                INTEGER                             NOT NULL,"
    "    height               INTEGER                             NOT NULL,"
    "    params               BLOB,"
    "    prior_focal_length   INTEGER                             NOT NULL)";
const char* const kCreateImagesSql =
    "CREATE TABLE IF NOT EXISTS images"
    "   (image_id   INTEGER  PRIMARY KEY AUTOINCREMENT  NOT NULL,"
    "    name       TEXT                                NOT NULL UNIQUE,"
    "    camera_id  INTEGER                             NOT NULL,"
    "    prior_qw   REAL,"
    "    prior_qx   REAL,"
    "    prior_qy   REAL,"
    "    prior_qz   REAL,"
    "    prior_tx   REAL,"
    "    prior_ty   REAL,"
    "    prior_tz   REAL,"
    "CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < 2147483647),"
    "FOREIGN KEY(camera_id) REFERENCES cameras(camera_id))";
const char* const kCreateImagesIndexSql =
    "CREATE UNIQUE INDEX IF NOT EXISTS index_name ON images(name)";
const char* const kCreateKeypointsSql =
    "CREATE TABLE IF NOT EXISTS keypoints"
    "   (image_id  INTEGER  PRIMARY KEY  NOT NULL,"
    "    rows      INTEGER               NOT NULL,"
    "    cols      INTEGER               NOT NULL,"
    "    data      BLOB,"
    "FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE)";
const char* const kCreateDescriptorsSql =
    "CREATE TABLE IF NOT EXISTS descriptors"
    "   (image_id  INTEGER  PRIMARY KEY  NOT NULL,"
    "    rows      INTEGER               NOT NULL,"
    "    cols      INTEGER               NOT NULL,"
    "    data      BLOB,"
    "FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE)";
const char* const kCreateMatchesSql =
    "CREATE TABLE IF NOT EXISTS matches"
    "   (pair_id  INTEGER  PRIMARY KEY  NOT NULL,"
    "    rows     INTEGER               NOT NULL,"
    "    cols     INTEGER               NOT NULL,"
    "    data     BLOB)";
const char* const kCreateTwoViewGeometriesSql =
    "CREATE TABLE IF NOT EXISTS two_view_geometries"
    "   (pair_id  INTEGER  PRIMARY KEY  NOT NULL,"
    "    rows     INTEGER               NOT NULL,"
    "    cols     INTEGER               NOT NULL,"
    "    data     BLOB,"
    "    config   INTEGER               NOT NULL,"
    "    F        BLOB,"
    "    E        BLOB,"
    "    H        BLOB,"
    "    qvec     BLOB,"
    "    tvec     BLOB)";
const char* const kCreateFeaturesSql =
    "CREATE TABLE IF NOT EXISTS hddnet_features"
    "   (image_id         INTEGER  PRIMARY KEY  NOT NULL,"
    "    descriptor_type  TEXT                  NOT NULL,"
    "    descriptor_dim   INTEGER               NOT NULL,"
    "    model_hash       TEXT                  NOT NULL,"
    "    options_text     TEXT                  NOT NULL,"
    "    num_keypoints    INTEGER               NOT NULL,"
    "    created_utc      TEXT                  NOT NULL,"
    "FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE)";

constexpr int kUserVersion = 3800;  // what COLMAP 3.8 writes

enum class Affinity { kInteger, kText, kBlob, kReal, kNumeric };

// SQLite's rules for the affinity of a declared column type (section 3.1 of its docs).
Affinity AffinityOf(const std::string& declared_type) {
  const std::string t = ToLower(declared_type);
  if (t.find("int") != std::string::npos) return Affinity::kInteger;
  if (t.find("char") != std::string::npos || t.find("clob") != std::string::npos ||
      t.find("text") != std::string::npos)
    return Affinity::kText;
  if (t.empty() || t.find("blob") != std::string::npos) return Affinity::kBlob;
  if (t.find("real") != std::string::npos || t.find("floa") != std::string::npos ||
      t.find("doub") != std::string::npos)
    return Affinity::kReal;
  return Affinity::kNumeric;
}

const char* AffinityName(Affinity a) {
  switch (a) {
    case Affinity::kInteger: return "INTEGER";
    case Affinity::kText: return "TEXT";
    case Affinity::kBlob: return "BLOB";
    case Affinity::kReal: return "REAL";
    case Affinity::kNumeric: return "NUMERIC";
  }
  return "?";
}

struct ColumnSpec {
  const char* name;
  Affinity affinity;
  bool optional;  // may be missing: added with ALTER TABLE, as COLMAP's UpdateSchema does
};

struct TableSpec {
  const char* name;
  const char* key;  // the INTEGER PRIMARY KEY column
  std::vector<ColumnSpec> columns;
  bool colmap;  // one of COLMAP's own tables (vs hddnet_features)
};

const std::vector<TableSpec>& TableSpecs() {
  static const std::vector<TableSpec> specs = {
      {"cameras", "camera_id",
       {{"camera_id", Affinity::kInteger, false},
        {"model", Affinity::kInteger, false},
        {"width", Affinity::kInteger, false},
        {"height", Affinity::kInteger, false},
        {"params", Affinity::kBlob, false},
        {"prior_focal_length", Affinity::kInteger, false}},
       true},
      {"images", "image_id",
       {{"image_id", Affinity::kInteger, false},
        {"name", Affinity::kText, false},
        {"camera_id", Affinity::kInteger, false},
        {"prior_qw", Affinity::kReal, false},
        {"prior_qx", Affinity::kReal, false},
        {"prior_qy", Affinity::kReal, false},
        {"prior_qz", Affinity::kReal, false},
        {"prior_tx", Affinity::kReal, false},
        {"prior_ty", Affinity::kReal, false},
        {"prior_tz", Affinity::kReal, false}},
       true},
      {"keypoints", "image_id",
       {{"image_id", Affinity::kInteger, false},
        {"rows", Affinity::kInteger, false},
        {"cols", Affinity::kInteger, false},
        {"data", Affinity::kBlob, false}},
       true},
      {"descriptors", "image_id",
       {{"image_id", Affinity::kInteger, false},
        {"rows", Affinity::kInteger, false},
        {"cols", Affinity::kInteger, false},
        {"data", Affinity::kBlob, false}},
       true},
      {"matches", "pair_id",
       {{"pair_id", Affinity::kInteger, false},
        {"rows", Affinity::kInteger, false},
        {"cols", Affinity::kInteger, false},
        {"data", Affinity::kBlob, false}},
       true},
      {"two_view_geometries", "pair_id",
       {{"pair_id", Affinity::kInteger, false},
        {"rows", Affinity::kInteger, false},
        {"cols", Affinity::kInteger, false},
        {"data", Affinity::kBlob, false},
        {"config", Affinity::kInteger, false},
        {"F", Affinity::kBlob, true},
        {"E", Affinity::kBlob, true},
        {"H", Affinity::kBlob, true},
        {"qvec", Affinity::kBlob, true},
        {"tvec", Affinity::kBlob, true}},
       true},
      {"hddnet_features", "image_id",
       {{"image_id", Affinity::kInteger, false},
        {"descriptor_type", Affinity::kText, false},
        {"descriptor_dim", Affinity::kInteger, false},
        {"model_hash", Affinity::kText, false},
        {"options_text", Affinity::kText, false},
        {"num_keypoints", Affinity::kInteger, false},
        {"created_utc", Affinity::kText, false}},
       false},
  };
  return specs;
}

// Rejects files that SQLite would refuse (or, worse, treat as empty) before SQLite
// touches them. Returns false when the file does not exist or is empty (a new database).
bool CheckExistingFile(const std::string& path) {
  struct stat st;
  if (stat(path.c_str(), &st) != 0) return false;
  HDDNET_CHECK(S_ISREG(st.st_mode), "Database ", path, ": exists but is not a regular file");
  if (st.st_size == 0) return false;
  static const char kHeader[16] = "SQLite format 3";  // 15 chars + NUL, as in the file
  char header[16] = {};
  std::ifstream in(path, std::ios::binary);
  HDDNET_CHECK(in.good(), "Database ", path, ": cannot be read");
  in.read(header, sizeof(header));
  HDDNET_CHECK(in.gcount() == static_cast<std::streamsize>(sizeof(header)) &&
                   std::memcmp(header, kHeader, sizeof(header)) == 0,
               "Database ", path,
               ": is not an SQLite database (wrong file header); refusing to open it, the "
               "file was not modified");
  return true;
}

}  // namespace

ColmapSchema DetectColmapSchema(sqlite3* handle, const std::string& path) {
  ColmapSchema schema;
  {
    Statement stmt(handle, path, "PRAGMA user_version");
    if (stmt.Step()) schema.user_version = stmt.Int64(0);
  }
  // Newest first: a newer COLMAP that opens an older database adds its tables and columns
  // (4.x: rigs, frames, descriptors.type DEFAULT 0) and leaves the old ones in place.
  auto tables = [&](std::initializer_list<const char*> names) {
    std::string found;
    for (const char* n : names)
      if (HasTable(handle, path, n)) found += (found.empty() ? "" : ", ") + std::string(n);
    return found;
  };
  const bool has_images = HasTable(handle, path, "images");
  const std::string rigs = tables({"rigs", "rig_sensors", "frames", "frame_data"});
  schema.images_have_priors = !has_images || HasColumn(handle, path, "images", "prior_qw");
  schema.has_frames = !rigs.empty();
  schema.descriptors_have_type =
      HasTable(handle, path, "descriptors") && HasColumn(handle, path, "descriptors", "type");
  if (schema.descriptors_have_type) {
    schema.version = "COLMAP 4.x";
    schema.evidence = "column descriptors.type";
  } else if (schema.has_frames) {
    schema.version = "COLMAP 3.12 or a later 3.x";
    schema.evidence = "tables " + rigs;
  } else if (HasTable(handle, path, "pose_priors") || !schema.images_have_priors) {
    schema.version = "COLMAP 3.10 or 3.11";
    schema.evidence = HasTable(handle, path, "pose_priors") ? "table pose_priors"
                                                             : "images without prior_qw";
  } else {
    schema.version = schema.user_version > 0 && schema.user_version < 3800
                         ? "COLMAP 3.x before 3.8"  // upgraded as 3.8's UpdateSchema does
                         : "COLMAP 3.8";
    schema.evidence = has_images ? "images.prior_*, no pose_priors, rigs or frames"
                                 : "no COLMAP tables yet";
  }
  if (schema.user_version != 0) schema.evidence += Msg("; user_version ", schema.user_version);
  return schema;
}

bool ColmapSchema::Is38Layout() const {
  return images_have_priors && !has_frames && !descriptors_have_type;
}

void CheckDatabaseForColmap38(const std::string& path, const std::string& command) {
  sqlite3* handle = nullptr;
  if (sqlite3_open_v2(path.c_str(), &handle, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    sqlite3_close_v2(handle);
    return;  // the command itself reports a missing or unreadable database
  }
  ColmapSchema schema;
  try {
    schema = DetectColmapSchema(handle, path);
  } catch (...) {
    sqlite3_close_v2(handle);
    throw;
  }
  sqlite3_close_v2(handle);
  HDDNET_CHECK(schema.Is38Layout(), "Database ", path, " has the ", schema.version,
               " schema (", schema.evidence, "): not running '", command,
               "' of COLMAP 3.8 on it, which would rewrite its schema version and misread its "
               "images. Run that step with your newer COLMAP instead (matchers: "
               "--skip_geometric_verification 1, then its matches_importer --match_type "
               "pairs).");
}

pair_t ImagePairToPairId(image_t image_id1, image_t image_id2) {
  if (image_id1 > image_id2) std::swap(image_id1, image_id2);
  return static_cast<pair_t>(image_id1) * kMaxNumImages + image_id2;
}

void PairIdToImagePair(pair_t pair_id, image_t* image_id1, image_t* image_id2) {
  *image_id2 = static_cast<image_t>(pair_id % kMaxNumImages);
  *image_id1 = static_cast<image_t>((pair_id - *image_id2) / kMaxNumImages);
}

// --- Open / schema -------------------------------------------------------------------

Database::Database(const std::string& path, sqlite3* db) : path_(path), db_(db) {}

Database::~Database() {
  if (db_ != nullptr) {
    if (sqlite3_close_v2(db_) != SQLITE_OK) {
      std::cerr << "Warning: closing database " << path_ << ": " << sqlite3_errmsg(db_) << "\n";
    }
  }
}

std::unique_ptr<Database> Database::Open(const std::string& path) {
  return OpenImpl(path, false);
}

std::unique_ptr<Database> Database::OpenReadOnly(const std::string& path) {
  return OpenImpl(path, true);
}

std::unique_ptr<Database> Database::OpenImpl(const std::string& path, bool read_only) {
  HDDNET_CHECK(!path.empty(), "Database path is empty");
  const bool exists = CheckExistingFile(path);
  HDDNET_CHECK(exists || !read_only, "Database ", path, ": does not exist (or is empty)");
  std::error_code ec;
  const bool created = !std::filesystem::exists(path, ec);

  sqlite3* handle = nullptr;
  // Without SQLITE_OPEN_CREATE for existing files: nothing can be created by accident.
  const int flags = read_only ? SQLITE_OPEN_READONLY | SQLITE_OPEN_NOMUTEX
                              : SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX |
                                    (exists ? 0 : SQLITE_OPEN_CREATE);
  const int rc = sqlite3_open_v2(path.c_str(), &handle, flags, nullptr);
  std::unique_ptr<Database> database(new Database(path, handle));  // closes on error
  if (rc != SQLITE_OK) throw Error(SqliteMessage(handle, path, "opening it"));
  sqlite3_extended_result_codes(handle, 1);
  // COLMAP may hold the file briefly (e.g. a checkpoint); wait rather than fail.
  sqlite3_busy_timeout(handle, 30000);
  HDDNET_CHECK(read_only || sqlite3_db_readonly(handle, "main") != 1, "Database ", path,
               ": is read-only (no write permission?)");

  // Validate everything before the first write, so a foreign database stays untouched.
  const ColmapSchema schema = DetectColmapSchema(handle, path);
  database->schema_ = schema;
  // Columns a newer layout does not have, or has and we fill (see ColmapSchema).
  auto layout_skips = [&](const TableSpec& spec, const std::string& column) {
    if (std::string(spec.name) == "images" && !schema.images_have_priors)
      return column.rfind("prior_", 0) == 0;
    return std::string(spec.name) == "descriptors" && schema.descriptors_have_type &&
           column == "type";
  };
  bool had_colmap_tables = false;
  std::vector<std::string> alters;
  for (const TableSpec& spec : TableSpecs()) {
    std::string type;
    {
      Statement stmt(handle, path, "SELECT type FROM sqlite_master WHERE name = ?1 COLLATE NOCASE");
      stmt.BindText(1, spec.name);
      if (stmt.Step()) type = stmt.Text(0);
    }
    if (type.empty()) continue;
    const std::string bad = Msg("Database ", path, ": '", spec.name,
                                "' is incompatible with the COLMAP 3.8 schema: ");
    const std::string untouched = "; refusing to open it, the file was not modified";
    HDDNET_CHECK(type == "table", bad, "it is a ", type, ", not a table", untouched);
    if (spec.colmap) had_colmap_tables = true;

    struct Column {
      std::string type;
      bool notnull, has_default;
      int pk;
    };
    std::vector<std::pair<std::string, Column>> columns;
    {
      Statement stmt(handle, path, Msg("PRAGMA table_info(\"", spec.name, "\")"));
      while (stmt.Step()) {
        columns.push_back({ToLower(stmt.Text(1)),
                           {stmt.Text(2), stmt.Int64(3) != 0, !stmt.IsNull(4),
                            static_cast<int>(stmt.Int64(5))}});
      }
    }
    auto find = [&](const std::string& name) -> const Column* {
      for (const auto& c : columns)
        if (c.first == ToLower(name)) return &c.second;
      return nullptr;
    };
    for (const ColumnSpec& col : spec.columns) {
      if (layout_skips(spec, col.name)) continue;
      const Column* c = find(col.name);
      if (c == nullptr) {
        HDDNET_CHECK(col.optional, bad, "column '", col.name,
                     "' is missing (a database of another COLMAP version?)", untouched);
        alters.push_back(Msg("ALTER TABLE ", spec.name, " ADD COLUMN ", col.name, " BLOB"));
        continue;
      }
      HDDNET_CHECK(AffinityOf(c->type) == col.affinity, bad, "column '", col.name,
                   "' has type '", c->type, "', expected ", AffinityName(col.affinity),
                   untouched);
      const bool is_key = ToLower(col.name) == ToLower(spec.key);
      HDDNET_CHECK(!is_key || (c->pk == 1 && ToLower(Trim(c->type)) == "integer"), bad,
                   "column '", col.name, "' is not its INTEGER PRIMARY KEY", untouched);
      HDDNET_CHECK(is_key || c->pk == 0, bad, "column '", col.name,
                   "' is part of the primary key", untouched);
    }
    // Columns we do not know are fine unless our INSERTs could not fill them.
    for (const auto& c : columns) {
      bool known = false;
      for (const ColumnSpec& col : spec.columns) known |= ToLower(col.name) == c.first;
      known |= layout_skips(spec, c.first);
      HDDNET_CHECK(known || !c.second.notnull || c.second.has_default, bad, "unknown column '",
                   c.first, "' is NOT NULL without a default (a newer COLMAP's schema?)",
                   untouched);
    }
  }
  int user_version = 0;
  {
    Statement stmt(handle, path, "PRAGMA user_version");
    if (stmt.Step()) user_version = static_cast<int>(stmt.Int64(0));
  }

  if (read_only) return database;
  try {
    database->InitializeSchema(alters, !had_colmap_tables && user_version == 0);
  } catch (const Error&) {
    // A database this call created and could not set up (e.g. a full disk) is removed:
    // the user finds the folder as it was, not an empty file that looks like a database.
    if (created) {
      database.reset();
      for (const char* suffix : {"", "-wal", "-shm", "-journal"})
        std::filesystem::remove(path + suffix, ec);
    }
    throw;
  }
  return database;
}

void Database::InitializeSchema(const std::vector<std::string>& alters, bool set_user_version) {
  // COLMAP 3.8's pragmas, in its order (Database::Open).
  Exec("PRAGMA synchronous=OFF");
  Exec("PRAGMA journal_mode=WAL");
  Exec("PRAGMA temp_store=MEMORY");
  Exec("PRAGMA foreign_keys=ON");
  Exec("PRAGMA auto_vacuum=1");

  Transaction transaction(this);
  for (const char* sql : {kCreateCamerasSql, kCreateImagesSql, kCreateImagesIndexSql,
                          kCreateKeypointsSql, kCreateDescriptorsSql, kCreateMatchesSql,
                          kCreateTwoViewGeometriesSql, kCreateFeaturesSql}) {
    Exec(sql);
  }
  for (const std::string& sql : alters) Exec(sql);
  if (set_user_version) Exec(Msg("PRAGMA user_version=", kUserVersion));
  transaction.Commit();
}

void Database::Exec(const std::string& sql) const {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string message = Msg("Database ", path_, ": SQLite error while running '", sql,
                                    "': ", err ? err : sqlite3_errmsg(db_), SystemReason(db_, path_));
    sqlite3_free(err);
    throw Error(message);
  }
}

// --- Transactions --------------------------------------------------------------------

Database::Transaction::Transaction(Database* database)
    : database_(database), depth_(database->transaction_depth_) {
  HDDNET_CHECK(database_ != nullptr, "Transaction on a null database");
  // IMMEDIATE: take the write lock now (waiting up to the busy timeout). A deferred
  // BEGIN that reads first fails at once with SQLITE_BUSY when another connection
  // committed in between, which is the "database is locked" users see mid-run.
  database_->Exec(depth_ == 0 ? std::string("BEGIN IMMEDIATE")
                              : Msg("SAVEPOINT hddnet_sp", depth_));
  ++database_->transaction_depth_;
}

void Database::Transaction::Commit() {
  HDDNET_CHECK(!done_, "Database ", database_->path_, ": transaction committed twice");
  HDDNET_CHECK(database_->transaction_depth_ == depth_ + 1, "Database ", database_->path_,
               ": committing a transaction while an inner one is still open");
  database_->Exec(depth_ == 0 ? std::string("COMMIT") : Msg("RELEASE hddnet_sp", depth_));
  done_ = true;
  --database_->transaction_depth_;
}

Database::Transaction::~Transaction() {
  if (done_) return;
  try {
    // SQLite may already have rolled back by itself (e.g. disk full): then there is
    // nothing left to undo.
    if (depth_ == 0) {
      if (!sqlite3_get_autocommit(database_->db_)) database_->Exec("ROLLBACK");
    } else {
      database_->Exec(Msg("ROLLBACK TO hddnet_sp", depth_, "; RELEASE hddnet_sp", depth_));
    }
  } catch (const Error& e) {
    std::cerr << "Warning: " << e.what() << "\n";
  }
  --database_->transaction_depth_;
}

// --- Helpers -------------------------------------------------------------------------

size_t Database::CountRows(const char* table) const {
  Statement stmt(db_, path_, Msg("SELECT COUNT(*) FROM ", table));
  return stmt.Step() ? static_cast<size_t>(stmt.Int64(0)) : 0;
}

bool Database::ExistsRow(const char* table, const char* key_column, int64_t key) const {
  Statement stmt(db_, path_, Msg("SELECT 1 FROM ", table, " WHERE ", key_column, " = ?1"));
  stmt.BindInt64(1, key);
  return stmt.Step();
}

size_t Database::NumCameras() const { return CountRows("cameras"); }
size_t Database::NumImages() const { return CountRows("images"); }
size_t Database::NumKeypointsRows() const { return CountRows("keypoints"); }
size_t Database::NumDescriptorsRows() const { return CountRows("descriptors"); }
size_t Database::NumMatchesRows() const { return CountRows("matches"); }
size_t Database::NumTwoViewGeometryRows() const { return CountRows("two_view_geometries"); }
size_t Database::NumFeatureRecords() const { return CountRows("hddnet_features"); }
}  // namespace hddnet
