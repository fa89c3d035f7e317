#include "database/write_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <ostream>
#include <thread>

#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace {

std::string Holder(const std::string& lock_path) {
  std::string text;
  try {
    text = Trim(ReadFileToString(lock_path));
  } catch (const Error&) {
  }
  return text.empty() ? "another process" : text;
}

}  // namespace

std::string DatabaseWriteLock::LockPath(const std::string& database_path) {
  return database_path + ".lock";
}

std::unique_ptr<DatabaseWriteLock> DatabaseWriteLock::Acquire(const std::string& database_path,
                                                              const std::string& what,
                                                              bool wait, std::ostream& log,
                                                              const std::atomic<bool>* stop) {
  const std::string path = LockPath(database_path);
  bool told = false;
  for (;;) {
    // O_CLOEXEC: a COLMAP child must not inherit (and so outlive us holding) the lock.
    const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    const int open_errno = errno;
    HDDNET_CHECK(fd >= 0, "Database ", database_path, ": cannot create its lock file ", path,
                 ": ", std::strerror(open_errno),
                 open_errno == EACCES || open_errno == EROFS || open_errno == EPERM
                     ? " (the database's folder is read-only or not writable)"
                     : "");
    if (::flock(fd, LOCK_EX | LOCK_NB) == 0) {
      // The previous holder unlinks the file before unlocking: if ours is no longer the
      // file at `path`, we locked a dead inode and must start again.
      struct stat held, current;
      if (::fstat(fd, &held) == 0 && ::stat(path.c_str(), &current) == 0 &&
          held.st_ino == current.st_ino && held.st_dev == current.st_dev) {
        const std::string text = Msg("pid ", ::getpid(), " (hddnet_colmap ", what, ")\n");
        if (::ftruncate(fd, 0) != 0 || ::pwrite(fd, text.data(), text.size(), 0) < 0) {
          // Only waiters' messages lose the holder's name; the lock itself holds.
        }
        return std::unique_ptr<DatabaseWriteLock>(new DatabaseWriteLock(path, fd));
      }
      ::close(fd);
      continue;
    }
    const int err = errno;
    ::close(fd);
    HDDNET_CHECK(err == EWOULDBLOCK || err == EINTR, "Database ", database_path,
                 ": cannot lock ", path, ": ", std::strerror(err));
    const std::string holder = Holder(path);
    HDDNET_CHECK(wait, "Database ", database_path, " is being written by ", holder,
                 "; nothing was changed. Run again when it has finished");
    HDDNET_CHECK(!(stop && stop->load()), "Database ", database_path,
                 ": interrupted while waiting for ", holder, "; nothing was changed");
    if (!told) {
      log << "Database " << database_path << " is being written by " << holder
          << "; waiting for it to finish (Ctrl-C to give up)" << std::endl;
      told = true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
}

DatabaseWriteLock::~DatabaseWriteLock() {
  ::unlink(path_.c_str());
  ::close(fd_);
}

}  // namespace hddnet
