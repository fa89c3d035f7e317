#include "database/statement.h"

#include <sys/resource.h>
#include <sys/statvfs.h>

#include <cstring>
#include <filesystem>
#include <vector>

namespace hddnet {
namespace database_internal {

// The likely cause of an I/O failure, e.g. " (a file-size limit of 32768 bytes is set
// (ulimit -f))": "disk I/O error" alone does not tell a full disk from a file-size limit
// or a read-only mount. SQLite's saved errno is often overwritten by later calls, so the
// limit and the file system are looked up too.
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

}  // namespace database_internal
}  // namespace hddnet
