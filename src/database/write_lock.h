#pragma once
// One writing hddnet_colmap run per database at a time, across processes. SQLite alone
// serialises single transactions, not runs: two extractors on one database would both
// plan the same images, and the loser of a write race fails with "database is locked"
// half-way. The lock is an exclusive flock(2) on "<database>.lock" that the kernel
// releases when the holder dies (kill -9 included), so a crash never leaves it stuck.
#include <atomic>
#include <iosfwd>
#include <memory>
#include <string>

namespace hddnet {

class DatabaseWriteLock {
 public:
  // Takes the lock. If another process holds it: with `wait`, prints once to `log` who
  // holds it (pid and command) and waits, giving up with an Error when `stop` is set
  // (e.g. SIGINT); without, throws an Error naming the holder. Nothing is written to the
  // database either way. `what` (e.g. "feature_extractor") is recorded for waiters.
  static std::unique_ptr<DatabaseWriteLock> Acquire(const std::string& database_path,
                                                    const std::string& what, bool wait,
                                                    std::ostream& log,
                                                    const std::atomic<bool>* stop = nullptr);
  ~DatabaseWriteLock();  // removes the lock file, then releases the lock
  DatabaseWriteLock(const DatabaseWriteLock&) = delete;
  DatabaseWriteLock& operator=(const DatabaseWriteLock&) = delete;

  static std::string LockPath(const std::string& database_path);

 private:
  DatabaseWriteLock(std::string path, int fd) : path_(std::move(path)), fd_(fd) {}
  std::string path_;
  int fd_;
};

}  // namespace hddnet
