// The SQLite plumbing the database's files share (not a public header): a prepared
// statement whose errors name the database path, and schema lookups.
#pragma once

#include <sqlite3.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <utility>

#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace database_internal {

// The likely cause of an I/O failure, e.g. " (a file-size limit of 32768 bytes is set
// (ulimit -f))", or "" for other errors.
std::string SystemReason(sqlite3* db, const std::string& path);

// "Database <path>: SQLite error while <what>: <SQLite's message>[ (likely cause)]".
std::string SqliteMessage(sqlite3* db, const std::string& path, const std::string& what);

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

bool HasTable(sqlite3* handle, const std::string& path, const char* table);
bool HasColumn(sqlite3* handle, const std::string& path, const char* table, const char* column);

}  // namespace database_internal
}  // namespace hddnet
