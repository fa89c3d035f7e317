#include "database/database.h"

#include "database/write_lock.h"

#include <Eigen/Geometry>

#include <sqlite3.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/statvfs.h>

#include <algorithm>
#include <numeric>
#include <sstream>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>

#include <Eigen/LU>

#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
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

// The likely cause of an I/O failure, e.g. " (a file-size limit of 32768 bytes is set
// (ulimit -f))": "disk I/O error" alone does not tell a full disk from a file-size limit
// or a read-only mount. SQLite's saved errno is often overwritten by later calls, so the
// limit and the file system are looked up too. Other errors get nothing.
std::string SystemReason(sqlite3* db, const std::string& path) {
  if (db == nullptr) return "";
  const int code = sqlite3_errcode(db) & 0xff;
  if (code != SQLITE_IOERR && code != SQLITE_FULL && code != SQLITE_CANTOPEN &&
      code != SQLITE_READONLY)
    return "";
  std::vector<std::string> reasons;
  const int sys = sqlite3_system_errno(db);
  if (sys != 0) reasons.push_back(std::strerror(sys));
  struct rlimit limit;
  if (::getrlimit(RLIMIT_FSIZE, &limit) == 0 && limit.rlim_cur != RLIM_INFINITY)
    reasons.push_back(Msg("a file-size limit of ", limit.rlim_cur, " bytes is set (ulimit -f)"));
  struct statvfs fs;
  const std::string folder = std::filesystem::path(path).parent_path().string();
  if (::statvfs(folder.empty() ? "." : folder.c_str(), &fs) == 0) {
    const uint64_t free_bytes = static_cast<uint64_t>(fs.f_bavail) * fs.f_frsize;
    if (free_bytes < (uint64_t{64} << 20))
      reasons.push_back(Msg("its file system has ", free_bytes, " bytes free"));
    if (fs.f_flag & ST_RDONLY) reasons.push_back("its file system is mounted read-only");
  }
  std::string text;
  for (const auto& r : reasons) text += (text.empty() ? " (" : "; ") + r;
  return text.empty() ? "" : text + ")";
}

std::string SqliteMessage(sqlite3* db, const std::string& path, const std::string& what) {
  return Msg("Database ", path, ": SQLite error while ", what, ": ",
             db ? sqlite3_errmsg(db) : "out of memory", SystemReason(db, path));
}

// A prepared statement bound to one connection; errors name the database path.
class Statement {
 public:
  Statement(sqlite3* db, const std::string& path, const std::string& sql)
      : db_(db), path_(path), sql_(sql) {
    if (sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt_, nullptr) != SQLITE_OK) {
      throw Error(SqliteMessage(db_, path_, Msg("preparing '", sql_, "'")));
    }
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  void BindInt64(int i, int64_t v) { Check(sqlite3_bind_int64(stmt_, i, v)); }
  void BindNull(int i) { Check(sqlite3_bind_null(stmt_, i)); }
  // NaN becomes NULL, as in COLMAP.
  void BindDouble(int i, double v) {
    if (std::isnan(v)) {
      BindNull(i);
    } else {
      Check(sqlite3_bind_double(stmt_, i, v));
    }
  }
  void BindText(int i, const std::string& s) {
    Check(sqlite3_bind_text(stmt_, i, s.data(), static_cast<int>(s.size()), SQLITE_TRANSIENT));
  }
  // An empty blob is stored as a zero-length blob, never NULL (COLMAP reads both).
  void BindBlob(int i, const void* data, size_t num_bytes) {
    HDDNET_CHECK(num_bytes <= static_cast<size_t>(std::numeric_limits<int>::max()),
                 "Database ", path_, ": blob of ", num_bytes, " bytes is too large");
    if (num_bytes == 0) {
      Check(sqlite3_bind_zeroblob(stmt_, i, 0));
    } else {
      Check(sqlite3_bind_blob(stmt_, i, data, static_cast<int>(num_bytes), SQLITE_TRANSIENT));
    }
  }

  // True when a row is available, false when done.
  bool Step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw Error(SqliteMessage(db_, path_, Msg("running '", sql_, "'")));
  }

  bool IsNull(int col) const { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }
  int64_t Int64(int col) const { return sqlite3_column_int64(stmt_, col); }
  double Double(int col) const {
    return IsNull(col) ? std::nan("") : sqlite3_column_double(stmt_, col);
  }
  std::string Text(int col) const {
    const unsigned char* p = sqlite3_column_text(stmt_, col);
    const int n = sqlite3_column_bytes(stmt_, col);
    return p ? std::string(reinterpret_cast<const char*>(p), static_cast<size_t>(n))
             : std::string();
  }
  // Blob bytes (valid until the next Step / destruction).
  std::pair<const void*, size_t> Blob(int col) const {
    const void* p = sqlite3_column_blob(stmt_, col);
    const int n = sqlite3_column_bytes(stmt_, col);
    return {p, static_cast<size_t>(n)};
  }

 private:
  void Check(int rc) {
    if (rc != SQLITE_OK) throw Error(SqliteMessage(db_, path_, Msg("binding '", sql_, "'")));
  }

  sqlite3* db_;
  const std::string& path_;
  std::string sql_;
  sqlite3_stmt* stmt_ = nullptr;
};

std::string PairName(image_t id1, image_t id2) { return Msg("(", id1, ", ", id2, ")"); }

// Matches blob in COLMAP's (smaller id, larger id) column order.
std::vector<uint32_t> MatchesToBlob(const FeatureMatches& matches, bool swap) {
  std::vector<uint32_t> blob(2 * matches.size());
  for (size_t i = 0; i < matches.size(); ++i) {
    blob[2 * i + 0] = swap ? matches[i].second : matches[i].first;
    blob[2 * i + 1] = swap ? matches[i].first : matches[i].second;
  }
  return blob;
}

FeatureMatches MatchesFromBlob(const std::string& path, const std::string& what, int64_t rows,
                               int64_t cols, const std::pair<const void*, size_t>& blob,
                               bool swap) {
  if (rows == 0 && blob.second == 0) return {};
  HDDNET_CHECK(rows >= 0 && cols == 2 &&
                   blob.second == static_cast<size_t>(rows) * 2 * sizeof(uint32_t),
               "Database ", path, ": ", what, " is not a uint32 N x 2 blob (rows ", rows,
               ", cols ", cols, ", ", blob.second, " bytes)");
  const uint32_t* data = static_cast<const uint32_t*>(blob.first);
  FeatureMatches matches(static_cast<size_t>(rows));
  for (size_t i = 0; i < matches.size(); ++i) {
    std::memcpy(&matches[i].first, &data[2 * i + (swap ? 1 : 0)], sizeof(uint32_t));
    std::memcpy(&matches[i].second, &data[2 * i + (swap ? 0 : 1)], sizeof(uint32_t));
  }
  return matches;
}

std::array<double, 9> MatrixToRowMajor(const Eigen::Matrix3d& m) {
  std::array<double, 9> a;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) a[3 * r + c] = m(r, c);
  return a;
}

Eigen::Matrix3d MatrixFromBlob(const std::pair<const void*, size_t>& blob) {
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
  if (blob.second != 9 * sizeof(double)) return m;
  double a[9];
  std::memcpy(a, blob.first, sizeof(a));
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = a[3 * r + c];
  return m;
}

// (q, t) maps image 1's camera frame to image 2's: x2 = R(q) x1 + t. The other order is
// x1 = R^T x2 - R^T t. An all-zero quaternion (none stored) stays as it is.
void InvertRelativePose(Eigen::Vector4d* qvec, Eigen::Vector3d* tvec) {
  if (qvec->squaredNorm() == 0) return;
  const Eigen::Quaterniond q((*qvec)(0), (*qvec)(1), (*qvec)(2), (*qvec)(3));
  *tvec = -(q.normalized().conjugate() * *tvec);
  *qvec = Eigen::Vector4d(q.w(), -q.x(), -q.y(), -q.z());
}

// H maps image 1 to image 2; the other order needs its inverse. A zero (absent) or
// singular H is left as it is.
Eigen::Matrix3d InvertHomography(const Eigen::Matrix3d& H) {
  const double det = H.determinant();
  if (det == 0 || !std::isfinite(det)) return H;
  return H.inverse();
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

bool HasTable(sqlite3* handle, const std::string& path, const char* table) {
  Statement stmt(handle, path,
                 "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?1 COLLATE NOCASE");
  stmt.BindText(1, table);
  return stmt.Step();
}

bool HasColumn(sqlite3* handle, const std::string& path, const char* table, const char* column) {
  Statement stmt(handle, path, Msg("PRAGMA table_info(\"", table, "\")"));
  while (stmt.Step())
    if (ToLower(stmt.Text(1)) == column) return true;
  return false;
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

// --- Cameras -------------------------------------------------------------------------

namespace {

void CheckCamera(const std::string& path, const Camera& camera) {
  HDDNET_CHECK(ExistsCameraModelWithId(camera.model_id), "Database ", path, ": camera model id ",
               camera.model_id, " is not a COLMAP 3.8 model");
  const int num_params = CameraModelNumParams(camera.model_id);
  HDDNET_CHECK(static_cast<int>(camera.params.size()) == num_params, "Database ", path,
               ": camera model ", camera.model_id, " needs ", num_params, " params, got ",
               camera.params.size());
  HDDNET_CHECK(camera.width > 0 && camera.height > 0, "Database ", path,
               ": camera size must be positive, got ", camera.width, "x", camera.height);
}

Camera ReadCameraRow(const Statement& stmt) {
  Camera camera;
  camera.camera_id = static_cast<camera_t>(stmt.Int64(0));
  camera.model_id = static_cast<int>(stmt.Int64(1));
  camera.width = static_cast<uint64_t>(stmt.Int64(2));
  camera.height = static_cast<uint64_t>(stmt.Int64(3));
  const auto blob = stmt.Blob(4);
  camera.params.resize(blob.second / sizeof(double));
  if (!camera.params.empty()) {
    std::memcpy(camera.params.data(), blob.first, camera.params.size() * sizeof(double));
  }
  camera.prior_focal_length = stmt.Int64(5) != 0;
  return camera;
}

constexpr const char* kCameraColumns =
    "camera_id, model, width, height, params, prior_focal_length";

}  // namespace

camera_t Database::WriteCamera(const Camera& camera, bool use_camera_id) {
  CheckCamera(path_, camera);
  if (use_camera_id) {
    HDDNET_CHECK(camera.camera_id > 0, "Database ", path_, ": camera id must be > 0");
    HDDNET_CHECK(!ExistsCamera(camera.camera_id), "Database ", path_, ": camera ",
                 camera.camera_id, " already exists");
  }
  Statement stmt(db_, path_,
                 Msg("INSERT INTO cameras(", kCameraColumns, ") VALUES(?1, ?2, ?3, ?4, ?5, ?6)"));
  if (use_camera_id) {
    stmt.BindInt64(1, camera.camera_id);
  } else {
    stmt.BindNull(1);
  }
  stmt.BindInt64(2, camera.model_id);
  stmt.BindInt64(3, static_cast<int64_t>(camera.width));
  stmt.BindInt64(4, static_cast<int64_t>(camera.height));
  stmt.BindBlob(5, camera.params.data(), camera.params.size() * sizeof(double));
  stmt.BindInt64(6, camera.prior_focal_length ? 1 : 0);
  stmt.Step();
  return static_cast<camera_t>(sqlite3_last_insert_rowid(db_));
}

void Database::UpdateCamera(const Camera& camera) {
  CheckCamera(path_, camera);
  Statement stmt(db_, path_,
                 "UPDATE cameras SET model = ?2, width = ?3, height = ?4, params = ?5, "
                 "prior_focal_length = ?6 WHERE camera_id = ?1");
  stmt.BindInt64(1, camera.camera_id);
  stmt.BindInt64(2, camera.model_id);
  stmt.BindInt64(3, static_cast<int64_t>(camera.width));
  stmt.BindInt64(4, static_cast<int64_t>(camera.height));
  stmt.BindBlob(5, camera.params.data(), camera.params.size() * sizeof(double));
  stmt.BindInt64(6, camera.prior_focal_length ? 1 : 0);
  stmt.Step();
  HDDNET_CHECK(sqlite3_changes(db_) == 1, "Database ", path_, ": no camera ", camera.camera_id,
               " to update");
}

std::optional<Camera> Database::ReadCamera(camera_t camera_id) const {
  Statement stmt(db_, path_, Msg("SELECT ", kCameraColumns, " FROM cameras WHERE camera_id = ?1"));
  stmt.BindInt64(1, camera_id);
  if (!stmt.Step()) return std::nullopt;
  return ReadCameraRow(stmt);
}

std::vector<Camera> Database::ReadAllCameras() const {
  Statement stmt(db_, path_, Msg("SELECT ", kCameraColumns, " FROM cameras ORDER BY camera_id"));
  std::vector<Camera> cameras;
  while (stmt.Step()) cameras.push_back(ReadCameraRow(stmt));
  return cameras;
}

bool Database::ExistsCamera(camera_t camera_id) const {
  return ExistsRow("cameras", "camera_id", camera_id);
}

// --- Images --------------------------------------------------------------------------

namespace {

constexpr const char* kImageColumns =
    "image_id, name, camera_id, prior_qw, prior_qx, prior_qy, prior_qz, prior_tx, prior_ty, "
    "prior_tz";

// The columns to read: 3.10+ images have no priors (they stay NaN).
std::string ImageColumns(const ColmapSchema& schema) {
  return schema.images_have_priors ? kImageColumns : "image_id, name, camera_id";
}

ImageRecord ReadImageRow(const Statement& stmt, const ColmapSchema& schema) {
  ImageRecord image;
  image.image_id = static_cast<image_t>(stmt.Int64(0));
  image.name = stmt.Text(1);
  image.camera_id = static_cast<camera_t>(stmt.Int64(2));
  if (schema.images_have_priors) {
    for (int i = 0; i < 4; ++i) image.prior_q[i] = stmt.Double(3 + i);
    for (int i = 0; i < 3; ++i) image.prior_t[i] = stmt.Double(7 + i);
  }
  return image;
}

}  // namespace

image_t Database::WriteImage(const ImageRecord& image, bool use_image_id) {
  HDDNET_CHECK(!image.name.empty(), "Database ", path_, ": image name is empty");
  HDDNET_CHECK(ExistsCamera(image.camera_id), "Database ", path_, ": image '", image.name,
               "' refers to camera ", image.camera_id, ", which does not exist");
  HDDNET_CHECK(!ExistsImageWithName(image.name), "Database ", path_, ": an image named '",
               image.name, "' already exists");
  if (use_image_id) {
    HDDNET_CHECK(image.image_id > 0 && image.image_id < kMaxNumImages, "Database ", path_,
                 ": image id ", image.image_id, " is outside [1, ", kMaxNumImages, ")");
    HDDNET_CHECK(!ExistsImage(image.image_id), "Database ", path_, ": image id ",
                 image.image_id, " already exists");
  }
  const bool priors = schema_.images_have_priors;
  if (!priors) {
    bool any = false;
    for (double v : image.prior_q) any |= !std::isnan(v);
    for (double v : image.prior_t) any |= !std::isnan(v);
    HDDNET_CHECK(!any, "Database ", path_, ": image '", image.name, "' has a pose prior, but ",
                 schema_.version, " keeps priors in pose_priors, which hddnet does not write");
  }
  // Written before the image: an image whose frame is missing would fail COLMAP's checks,
  // and both land in the caller's transaction or in neither.
  auto any_rows = [&](const char* table) {
    return Statement(db_, path_, Msg("SELECT 1 FROM ", table, " LIMIT 1")).Step();
  };
  const bool frame = schema_.has_frames && (any_rows("frames") || !any_rows("images"));
  std::optional<Transaction> transaction;
  if (frame) transaction.emplace(this);
  Statement stmt(db_, path_,
                 priors ? Msg("INSERT INTO images(", kImageColumns,
                              ") VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)")
                        : std::string("INSERT INTO images(image_id, name, camera_id) "
                                      "VALUES(?1, ?2, ?3)"));
  if (use_image_id) {
    stmt.BindInt64(1, image.image_id);
  } else {
    stmt.BindNull(1);
  }
  stmt.BindText(2, image.name);
  stmt.BindInt64(3, image.camera_id);
  if (priors) {
    for (int i = 0; i < 4; ++i) stmt.BindDouble(4 + i, image.prior_q[i]);
    for (int i = 0; i < 3; ++i) stmt.BindDouble(8 + i, image.prior_t[i]);
  }
  stmt.Step();
  const image_t image_id = static_cast<image_t>(sqlite3_last_insert_rowid(db_));
  if (frame) {
    WriteFrameForImage(image_id, image.camera_id);
    transaction->Commit();
  }
  return image_id;
}

void Database::WriteFrameForImage(image_t image_id, camera_t camera_id) {
  // COLMAP's SensorType::CAMERA; a camera's rig has it as reference sensor (or as one of
  // its rig_sensors, when a user grouped cameras with rig_configurator).
  constexpr int kCameraSensor = 0;
  int64_t rig_id = -1;
  {
    Statement stmt(db_, path_,
                   "SELECT rig_id FROM rigs WHERE ref_sensor_id = ?1 AND ref_sensor_type = ?2 "
                   "UNION ALL SELECT rig_id FROM rig_sensors WHERE sensor_id = ?1 AND "
                   "sensor_type = ?2 LIMIT 1");
    stmt.BindInt64(1, camera_id);
    stmt.BindInt64(2, kCameraSensor);
    if (stmt.Step()) rig_id = stmt.Int64(0);
  }
  if (rig_id < 0) {
    Statement stmt(db_, path_, "INSERT INTO rigs(ref_sensor_id, ref_sensor_type) VALUES(?1, ?2)");
    stmt.BindInt64(1, camera_id);
    stmt.BindInt64(2, kCameraSensor);
    stmt.Step();
    rig_id = sqlite3_last_insert_rowid(db_);
  }
  {
    Statement stmt(db_, path_, "INSERT INTO frames(rig_id) VALUES(?1)");
    stmt.BindInt64(1, rig_id);
    stmt.Step();
  }
  const int64_t frame_id = sqlite3_last_insert_rowid(db_);
  Statement stmt(db_, path_,
                 "INSERT INTO frame_data(frame_id, data_id, sensor_id, sensor_type) "
                 "VALUES(?1, ?2, ?3, ?4)");
  stmt.BindInt64(1, frame_id);
  stmt.BindInt64(2, image_id);
  stmt.BindInt64(3, camera_id);
  stmt.BindInt64(4, kCameraSensor);
  stmt.Step();
}

std::optional<ImageRecord> Database::ReadImage(image_t image_id) const {
  Statement stmt(db_, path_, Msg("SELECT ", ImageColumns(schema_), " FROM images WHERE image_id = ?1"));
  stmt.BindInt64(1, image_id);
  if (!stmt.Step()) return std::nullopt;
  return ReadImageRow(stmt, schema_);
}

std::optional<ImageRecord> Database::ReadImageWithName(const std::string& name) const {
  Statement stmt(db_, path_, Msg("SELECT ", ImageColumns(schema_), " FROM images WHERE name = ?1"));
  stmt.BindText(1, name);
  if (!stmt.Step()) return std::nullopt;
  return ReadImageRow(stmt, schema_);
}

std::vector<ImageRecord> Database::ReadAllImages() const {
  Statement stmt(db_, path_, Msg("SELECT ", ImageColumns(schema_), " FROM images ORDER BY image_id"));
  std::vector<ImageRecord> images;
  while (stmt.Step()) images.push_back(ReadImageRow(stmt, schema_));
  return images;
}

bool Database::ExistsImage(image_t image_id) const {
  return ExistsRow("images", "image_id", image_id);
}

bool Database::ExistsImageWithName(const std::string& name) const {
  Statement stmt(db_, path_, "SELECT 1 FROM images WHERE name = ?1");
  stmt.BindText(1, name);
  return stmt.Step();
}

// --- Keypoints -----------------------------------------------------------------------

void Database::WriteKeypoints(image_t image_id, const FeatureKeypoints& keypoints) {
  HDDNET_CHECK(ExistsImage(image_id), "Database ", path_, ": cannot write keypoints of image ",
               image_id, ", which does not exist");
  HDDNET_CHECK(!ExistsKeypoints(image_id), "Database ", path_, ": image ", image_id,
               " already has keypoints (delete its features first)");
  std::vector<float> blob(4 * keypoints.size());
  for (size_t i = 0; i < keypoints.size(); ++i) {
    const FeatureKeypoint& kp = keypoints[i];
    // COLMAP CHECK-aborts on a negative scale when it reads 4-column keypoints.
    HDDNET_CHECK(std::isfinite(kp.x) && std::isfinite(kp.y) && std::isfinite(kp.scale) &&
                     std::isfinite(kp.orientation) && kp.scale >= 0,
                 "Database ", path_, ": keypoint ", i, " of image ", image_id,
                 " is invalid (x ", kp.x, ", y ", kp.y, ", scale ", kp.scale, ", orientation ",
                 kp.orientation, ")");
    blob[4 * i + 0] = kp.x;
    blob[4 * i + 1] = kp.y;
    blob[4 * i + 2] = kp.scale;
    blob[4 * i + 3] = kp.orientation;
  }
  Statement stmt(db_, path_,
                 "INSERT INTO keypoints(image_id, rows, cols, data) VALUES(?1, ?2, ?3, ?4)");
  stmt.BindInt64(1, image_id);
  stmt.BindInt64(2, static_cast<int64_t>(keypoints.size()));
  stmt.BindInt64(3, 4);
  stmt.BindBlob(4, blob.data(), blob.size() * sizeof(float));
  stmt.Step();
}

FeatureKeypoints Database::ReadKeypoints(image_t image_id) const {
  Statement stmt(db_, path_, "SELECT rows, cols, data FROM keypoints WHERE image_id = ?1");
  stmt.BindInt64(1, image_id);
  HDDNET_CHECK(stmt.Step(), "Database ", path_, ": image ", image_id, " has no keypoints");
  const int64_t rows = stmt.Int64(0);
  const int64_t cols = stmt.Int64(1);
  const auto blob = stmt.Blob(2);
  if (rows == 0 && blob.second == 0) return {};
  HDDNET_CHECK(rows >= 0 && (cols == 2 || cols == 4 || cols == 6) &&
                   blob.second == static_cast<size_t>(rows * cols) * sizeof(float),
               "Database ", path_, ": keypoints of image ", image_id,
               " are not a float32 N x {2,4,6} blob (rows ", rows, ", cols ", cols, ", ",
               blob.second, " bytes)");
  std::vector<float> data(static_cast<size_t>(rows * cols));
  std::memcpy(data.data(), blob.first, blob.second);
  FeatureKeypoints keypoints(static_cast<size_t>(rows));
  for (size_t i = 0; i < keypoints.size(); ++i) {
    const float* r = &data[i * static_cast<size_t>(cols)];
    FeatureKeypoint& kp = keypoints[i];
    kp.x = r[0];
    kp.y = r[1];
    if (cols == 4) {
      kp.scale = r[2];
      kp.orientation = r[3];
    } else if (cols == 6) {
      // (a11, a12, a21, a22): COLMAP's FeatureKeypoint::ComputeScale / ComputeOrientation.
      const float a11 = r[2], a12 = r[3], a21 = r[4], a22 = r[5];
      kp.scale = 0.5f * (std::sqrt(a11 * a11 + a21 * a21) + std::sqrt(a12 * a12 + a22 * a22));
      kp.orientation = std::atan2(a21, a11);
    }
  }
  return keypoints;
}

bool Database::KeepLargestScaleFeatures(image_t image_id, size_t max_num_features) {
  HDDNET_CHECK(!HasFeatureRecordsTable() || !ReadFeatureRecord(image_id).has_value(), "Database ",
               path_, ": image ", image_id,
               " has HDD-Net features; extract them with --HDDNetExtraction.max_num_features "
               "instead of cutting them");
  const FeatureKeypoints keypoints = ReadKeypoints(image_id);  // checks the blob
  if (keypoints.size() <= max_num_features) return false;
  Statement kq(db_, path_, "SELECT cols, data FROM keypoints WHERE image_id = ?1");
  kq.BindInt64(1, image_id);
  HDDNET_CHECK(kq.Step(), "Database ", path_, ": image ", image_id, " has no keypoints");
  const int64_t kcols = kq.Int64(0);
  const auto kblob = kq.Blob(1);
  Statement dq(db_, path_, "SELECT rows, data FROM descriptors WHERE image_id = ?1");
  dq.BindInt64(1, image_id);
  HDDNET_CHECK(dq.Step(), "Database ", path_, ": image ", image_id,
               " has keypoints but no descriptors");
  const auto dblob = dq.Blob(1);
  HDDNET_CHECK(dq.Int64(0) == static_cast<int64_t>(keypoints.size()) &&
                   dblob.second % keypoints.size() == 0,
               "Database ", path_, ": image ", image_id, " has ", keypoints.size(),
               " keypoints but ", dq.Int64(0), " descriptor rows (", dblob.second, " bytes)");
  std::vector<size_t> order(keypoints.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return keypoints[a].scale > keypoints[b].scale; });
  order.resize(max_num_features);
  std::sort(order.begin(), order.end());
  const size_t krow = static_cast<size_t>(kcols) * sizeof(float);
  const size_t drow = dblob.second / keypoints.size();
  std::vector<uint8_t> k(order.size() * krow), d(order.size() * drow);
  for (size_t i = 0; i < order.size(); ++i) {
    std::memcpy(&k[i * krow], static_cast<const uint8_t*>(kblob.first) + order[i] * krow, krow);
    std::memcpy(&d[i * drow], static_cast<const uint8_t*>(dblob.first) + order[i] * drow, drow);
  }
  for (const auto& [table, blob] : {std::pair<const char*, const std::vector<uint8_t>*>{"keypoints", &k},
                                    {"descriptors", &d}}) {
    Statement u(db_, path_, Msg("UPDATE ", table, " SET rows = ?1, data = ?2 WHERE image_id = ?3"));
    u.BindInt64(1, static_cast<int64_t>(order.size()));
    u.BindBlob(2, blob->data(), blob->size());
    u.BindInt64(3, image_id);
    u.Step();
  }
  return true;
}

bool Database::ExistsKeypoints(image_t image_id) const {
  return ExistsRow("keypoints", "image_id", image_id);
}

size_t Database::NumKeypoints(image_t image_id) const {
  Statement stmt(db_, path_, "SELECT rows FROM keypoints WHERE image_id = ?1");
  stmt.BindInt64(1, image_id);
  HDDNET_CHECK(stmt.Step(), "Database ", path_, ": image ", image_id, " has no keypoints");
  const int64_t rows = stmt.Int64(0);
  HDDNET_CHECK(rows >= 0, "Database ", path_, ": keypoints of image ", image_id, " have ", rows,
               " rows");
  return static_cast<size_t>(rows);
}

// --- Descriptors ---------------------------------------------------------------------

void Database::WriteDescriptors(image_t image_id, const FeatureDescriptors& descriptors) {
  HDDNET_CHECK(ExistsImage(image_id), "Database ", path_,
               ": cannot write descriptors of image ", image_id, ", which does not exist");
  HDDNET_CHECK(!ExistsDescriptors(image_id), "Database ", path_, ": image ", image_id,
               " already has descriptors (delete its features first)");
  const bool typed = schema_.descriptors_have_type;
  Statement stmt(db_, path_,
                 typed ? "INSERT INTO descriptors(image_id, rows, cols, data, type) "
                         "VALUES(?1, ?2, ?3, ?4, ?5)"
                       : "INSERT INTO descriptors(image_id, rows, cols, data) VALUES(?1, ?2, ?3, ?4)");
  stmt.BindInt64(1, image_id);
  stmt.BindInt64(2, descriptors.rows());
  // COLMAP 4 counts a float descriptor's columns in bytes (FeatureDescriptorsFloat).
  stmt.BindInt64(3, descriptors.cols() * (typed ? int64_t{sizeof(float)} : 1));
  // Row-major storage is exactly COLMAP's blob layout.
  stmt.BindBlob(4, descriptors.data(), static_cast<size_t>(descriptors.size()) * sizeof(float));
  if (typed) stmt.BindInt64(5, kColmap4UndefinedDescriptorType);
  stmt.Step();
}

FeatureDescriptors Database::ReadDescriptorsFloat(image_t image_id) const {
  const bool typed = schema_.descriptors_have_type;
  Statement stmt(db_, path_,
                 typed ? "SELECT rows, cols, data, type FROM descriptors WHERE image_id = ?1"
                       : "SELECT rows, cols, data FROM descriptors WHERE image_id = ?1");
  stmt.BindInt64(1, image_id);
  HDDNET_CHECK(stmt.Step(), "Database ", path_, ": image ", image_id, " has no descriptors");
  const int64_t rows = stmt.Int64(0);
  int64_t cols = stmt.Int64(1);
  const auto blob = stmt.Blob(2);
  // A row written as 3.8 before COLMAP 4 upgraded the database got the new column's
  // default (0, SIFT) but kept cols = D and 4 bytes per value: still ours (the
  // hddnet_features check below decides), where a real SIFT row has 1 byte per value.
  const bool pre_upgrade_row =
      typed && stmt.Int64(3) == 0 && rows >= 0 && cols >= 0 &&
      blob.second == static_cast<size_t>(rows) * static_cast<size_t>(cols) * sizeof(float) &&
      rows * cols > 0;
  if (typed && !pre_upgrade_row) {
    HDDNET_CHECK(stmt.Int64(3) == kColmap4UndefinedDescriptorType, "Database ", path_,
                 ": descriptors of image ", image_id, " are of COLMAP descriptor type ",
                 stmt.Int64(3), " (0 = SIFT, 1-2 = ALIKED), not hddnet's (",
                 kColmap4UndefinedDescriptorType, ")");
    HDDNET_CHECK(cols % sizeof(float) == 0, "Database ", path_, ": descriptors of image ",
                 image_id, " have ", cols, " byte columns, not a whole number of floats");
    cols /= sizeof(float);
  }
  HDDNET_CHECK(rows >= 0 && cols >= 0, "Database ", path_, ": descriptors of image ", image_id,
               " have a negative size");
  const size_t num_values = static_cast<size_t>(rows) * static_cast<size_t>(cols);
  if (blob.second != num_values * sizeof(float)) {
    HDDNET_CHECK(blob.second != num_values, "Database ", path_, ": descriptors of image ",
                 image_id, " are uint8 (", rows, " x ", cols,
                 ", e.g. COLMAP SIFT), not float32: they were not written by hddnet");
    throw Error(Msg("Database ", path_, ": descriptors of image ", image_id,
                    " are not a float32 N x D blob (rows ", rows, ", cols ", cols, ", ",
                    blob.second, " bytes)"));
  }
  // Sizes alone cannot prove the element type; our own record of the image must agree.
  const std::optional<FeatureRecord> record = ReadFeatureRecord(image_id);
  HDDNET_CHECK(record.has_value(), "Database ", path_, ": image ", image_id,
               " has descriptors but no hddnet_features row: they were not written by hddnet");
  HDDNET_CHECK(record->descriptor_type == kDescriptorTypeFloat32, "Database ", path_,
               ": hddnet_features says the descriptors of image ", image_id, " are '",
               record->descriptor_type, "', not '", kDescriptorTypeFloat32, "'");
  HDDNET_CHECK(record->num_keypoints == rows && (rows == 0 || record->descriptor_dim == cols),
               "Database ", path_, ": descriptors of image ", image_id, " (", rows, " x ", cols,
               ") disagree with its hddnet_features row (", record->num_keypoints, " x ",
               record->descriptor_dim, ")");
  FeatureDescriptors descriptors(rows, cols);
  if (blob.second > 0) std::memcpy(descriptors.data(), blob.first, blob.second);
  return descriptors;
}

bool Database::ExistsDescriptors(image_t image_id) const {
  return ExistsRow("descriptors", "image_id", image_id);
}

// --- Feature records -----------------------------------------------------------------

namespace {

constexpr const char* kFeatureColumns =
    "image_id, descriptor_type, descriptor_dim, model_hash, options_text, num_keypoints, "
    "created_utc";

FeatureRecord ReadFeatureRow(const Statement& stmt) {
  FeatureRecord r;
  r.image_id = static_cast<image_t>(stmt.Int64(0));
  r.descriptor_type = stmt.Text(1);
  r.descriptor_dim = static_cast<int>(stmt.Int64(2));
  r.model_hash = stmt.Text(3);
  r.options_text = stmt.Text(4);
  r.num_keypoints = static_cast<int>(stmt.Int64(5));
  r.created_utc = stmt.Text(6);
  return r;
}

}  // namespace

void Database::WriteFeatureRecord(const FeatureRecord& record) {
  HDDNET_CHECK(ExistsImage(record.image_id), "Database ", path_,
               ": cannot write the feature record of image ", record.image_id,
               ", which does not exist");
  HDDNET_CHECK(!record.descriptor_type.empty() && record.descriptor_dim >= 0 &&
                   record.num_keypoints >= 0,
               "Database ", path_, ": invalid feature record for image ", record.image_id);
  Statement stmt(db_, path_,
                 Msg("INSERT OR REPLACE INTO hddnet_features(", kFeatureColumns,
                     ") VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7)"));
  stmt.BindInt64(1, record.image_id);
  stmt.BindText(2, record.descriptor_type);
  stmt.BindInt64(3, record.descriptor_dim);
  stmt.BindText(4, record.model_hash);
  stmt.BindText(5, record.options_text);
  stmt.BindInt64(6, record.num_keypoints);
  stmt.BindText(7, record.created_utc);
  stmt.Step();
}

std::optional<FeatureRecord> Database::ReadFeatureRecord(image_t image_id) const {
  Statement stmt(db_, path_,
                 Msg("SELECT ", kFeatureColumns, " FROM hddnet_features WHERE image_id = ?1"));
  stmt.BindInt64(1, image_id);
  if (!stmt.Step()) return std::nullopt;
  return ReadFeatureRow(stmt);
}

std::vector<FeatureRecord> Database::ReadAllFeatureRecords() const {
  Statement stmt(db_, path_,
                 Msg("SELECT ", kFeatureColumns, " FROM hddnet_features ORDER BY image_id"));
  std::vector<FeatureRecord> records;
  while (stmt.Step()) records.push_back(ReadFeatureRow(stmt));
  return records;
}

void Database::DeleteFeatures(image_t image_id) {
  Transaction transaction(this);
  for (const char* table : {"keypoints", "descriptors", "hddnet_features"}) {
    Statement stmt(db_, path_, Msg("DELETE FROM ", table, " WHERE image_id = ?1"));
    stmt.BindInt64(1, image_id);
    stmt.Step();
  }
  // pair_id = min * K + max with max < K, so pair_id / K = min and pair_id % K = max.
  for (const char* table : {"matches", "two_view_geometries"}) {
    Statement stmt(db_, path_,
                   Msg("DELETE FROM ", table, " WHERE pair_id / ", kMaxNumImages,
                       " = ?1 OR pair_id % ", kMaxNumImages, " = ?1"));
    stmt.BindInt64(1, image_id);
    stmt.Step();
  }
  transaction.Commit();
}

// --- Matches and two-view geometries -------------------------------------------------

namespace {

void CheckPair(const std::string& path, image_t id1, image_t id2) {
  HDDNET_CHECK(id1 != id2, "Database ", path, ": image pair ", PairName(id1, id2),
               " has the same image twice");
  HDDNET_CHECK(id1 > 0 && id2 > 0 && id1 < kMaxNumImages && id2 < kMaxNumImages, "Database ",
               path, ": image pair ", PairName(id1, id2), " has an invalid id");
}

}  // namespace

void Database::WriteMatches(image_t image_id1, image_t image_id2, const FeatureMatches& matches) {
  CheckPair(path_, image_id1, image_id2);
  HDDNET_CHECK(!ExistsMatches(image_id1, image_id2), "Database ", path_, ": image pair ",
               PairName(image_id1, image_id2), " already has matches");
  // Out-of-range indices would make COLMAP read past the keypoints, so check them here.
  int64_t num_keypoints[2] = {0, 0};
  const image_t ids[2] = {image_id1, image_id2};
  for (int k = 0; k < 2; ++k) {
    Statement stmt(db_, path_, "SELECT rows FROM keypoints WHERE image_id = ?1");
    stmt.BindInt64(1, ids[k]);
    HDDNET_CHECK(stmt.Step(), "Database ", path_, ": cannot write matches of pair ",
                 PairName(image_id1, image_id2), ": image ", ids[k], " has no keypoints");
    num_keypoints[k] = stmt.Int64(0);
  }
  for (size_t i = 0; i < matches.size(); ++i) {
    HDDNET_CHECK(matches[i].first < num_keypoints[0] && matches[i].second < num_keypoints[1],
                 "Database ", path_, ": match ", i, " (", matches[i].first, ", ",
                 matches[i].second, ") of pair ", PairName(image_id1, image_id2),
                 " is out of range (", num_keypoints[0], " and ", num_keypoints[1],
                 " keypoints)");
  }
  const std::vector<uint32_t> blob = MatchesToBlob(matches, image_id1 > image_id2);
  Statement stmt(db_, path_,
                 "INSERT INTO matches(pair_id, rows, cols, data) VALUES(?1, ?2, ?3, ?4)");
  stmt.BindInt64(1, static_cast<int64_t>(ImagePairToPairId(image_id1, image_id2)));
  stmt.BindInt64(2, static_cast<int64_t>(matches.size()));
  stmt.BindInt64(3, 2);
  stmt.BindBlob(4, blob.data(), blob.size() * sizeof(uint32_t));
  stmt.Step();
}

FeatureMatches Database::ReadMatches(image_t image_id1, image_t image_id2) const {
  CheckPair(path_, image_id1, image_id2);
  Statement stmt(db_, path_, "SELECT rows, cols, data FROM matches WHERE pair_id = ?1");
  stmt.BindInt64(1, static_cast<int64_t>(ImagePairToPairId(image_id1, image_id2)));
  if (!stmt.Step()) return {};
  return MatchesFromBlob(path_, Msg("matches of pair ", PairName(image_id1, image_id2)),
                         stmt.Int64(0), stmt.Int64(1), stmt.Blob(2), image_id1 > image_id2);
}

bool Database::ExistsMatches(image_t image_id1, image_t image_id2) const {
  return ExistsRow("matches", "pair_id",
                   static_cast<int64_t>(ImagePairToPairId(image_id1, image_id2)));
}

void Database::WriteTwoViewGeometry(image_t image_id1, image_t image_id2,
                                    const TwoViewGeometry& geometry) {
  CheckPair(path_, image_id1, image_id2);
  HDDNET_CHECK(!ExistsTwoViewGeometry(image_id1, image_id2), "Database ", path_,
               ": image pair ", PairName(image_id1, image_id2),
               " already has a two-view geometry");
  const bool swap = image_id1 > image_id2;
  const std::vector<uint32_t> blob = MatchesToBlob(geometry.inlier_matches, swap);
  // Stored in COLMAP's (smaller id, larger id) order, row-major.
  const auto F = MatrixToRowMajor(swap ? Eigen::Matrix3d(geometry.F.transpose()) : geometry.F);
  const auto E = MatrixToRowMajor(swap ? Eigen::Matrix3d(geometry.E.transpose()) : geometry.E);
  const auto H = MatrixToRowMajor(swap ? InvertHomography(geometry.H) : geometry.H);
  Eigen::Vector4d qvec = geometry.qvec;
  Eigen::Vector3d tvec = geometry.tvec;
  if (swap) InvertRelativePose(&qvec, &tvec);
  Statement stmt(db_, path_,
                 "INSERT INTO two_view_geometries(pair_id, rows, cols, data, config, F, E, H, "
                 "qvec, tvec) VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)");
  stmt.BindInt64(1, static_cast<int64_t>(ImagePairToPairId(image_id1, image_id2)));
  stmt.BindInt64(2, static_cast<int64_t>(geometry.inlier_matches.size()));
  stmt.BindInt64(3, 2);
  stmt.BindBlob(4, blob.data(), blob.size() * sizeof(uint32_t));
  stmt.BindInt64(5, geometry.config);
  stmt.BindBlob(6, F.data(), sizeof(F));
  stmt.BindBlob(7, E.data(), sizeof(E));
  stmt.BindBlob(8, H.data(), sizeof(H));
  stmt.BindBlob(9, qvec.data(), 4 * sizeof(double));
  stmt.BindBlob(10, tvec.data(), 3 * sizeof(double));
  stmt.Step();
}

std::optional<TwoViewGeometry> Database::ReadTwoViewGeometry(image_t image_id1,
                                                             image_t image_id2) const {
  CheckPair(path_, image_id1, image_id2);
  Statement stmt(db_, path_,
                 "SELECT rows, cols, data, config, F, E, H, qvec, tvec FROM "
                 "two_view_geometries WHERE pair_id = ?1");
  stmt.BindInt64(1, static_cast<int64_t>(ImagePairToPairId(image_id1, image_id2)));
  if (!stmt.Step()) return std::nullopt;
  const bool swap = image_id1 > image_id2;
  TwoViewGeometry geometry;
  geometry.inlier_matches =
      MatchesFromBlob(path_, Msg("two-view geometry of pair ", PairName(image_id1, image_id2)),
                      stmt.Int64(0), stmt.Int64(1), stmt.Blob(2), swap);
  geometry.config = static_cast<int>(stmt.Int64(3));
  geometry.F = MatrixFromBlob(stmt.Blob(4));
  geometry.E = MatrixFromBlob(stmt.Blob(5));
  geometry.H = MatrixFromBlob(stmt.Blob(6));
  const auto q = stmt.Blob(7), t = stmt.Blob(8);
  if (q.second == 4 * sizeof(double) && t.second == 3 * sizeof(double)) {
    std::memcpy(geometry.qvec.data(), q.first, q.second);
    std::memcpy(geometry.tvec.data(), t.first, t.second);
  }
  if (swap) {
    geometry.F.transposeInPlace();
    geometry.E.transposeInPlace();
    geometry.H = InvertHomography(geometry.H);
    InvertRelativePose(&geometry.qvec, &geometry.tvec);
  }
  return geometry;
}

std::vector<std::pair<image_t, image_t>> Database::ReadPairIds(const char* table) const {
  Statement stmt(db_, path_, Msg("SELECT pair_id FROM ", table, " ORDER BY pair_id"));
  std::vector<std::pair<image_t, image_t>> pairs;
  while (stmt.Step()) {
    image_t a = 0, b = 0;
    PairIdToImagePair(static_cast<pair_t>(stmt.Int64(0)), &a, &b);
    pairs.emplace_back(a, b);
  }
  return pairs;
}

std::vector<std::pair<image_t, image_t>> Database::ReadMatchedPairs() const {
  return ReadPairIds("matches");
}

std::vector<std::pair<image_t, image_t>> Database::ReadTwoViewGeometryPairs() const {
  return ReadPairIds("two_view_geometries");
}

bool Database::HasFeatureRecordsTable() const { return HasTable(db_, path_, "hddnet_features"); }

bool Database::ExistsTwoViewGeometry(image_t image_id1, image_t image_id2) const {
  return ExistsRow("two_view_geometries", "pair_id",
                   static_cast<int64_t>(ImagePairToPairId(image_id1, image_id2)));
}

void Database::ClearMatches() { Exec("DELETE FROM matches"); }
void Database::ClearTwoViewGeometries() { Exec("DELETE FROM two_view_geometries"); }

size_t CutFeaturesToLargestScale(const std::string& path, size_t max_num_features) {
  HDDNET_CHECK(max_num_features >= 1, "max_num_features must be >= 1");
  std::ostringstream quiet;
  const auto lock = DatabaseWriteLock::Acquire(path, "feature_cutter", /*wait=*/false, quiet);
  const auto db = Database::Open(path);
  HDDNET_CHECK(db->NumMatchesRows() == 0 && db->NumTwoViewGeometryRows() == 0, "Database ", path,
               " has matches: cutting features would change their indices (cut before matching)");
  Database::Transaction transaction(db.get());
  size_t cut = 0;
  for (const ImageRecord& image : db->ReadAllImages())
    if (db->ExistsKeypoints(image.image_id) &&
        db->KeepLargestScaleFeatures(image.image_id, max_num_features))
      ++cut;
  transaction.Commit();
  return cut;
}

}  // namespace hddnet
