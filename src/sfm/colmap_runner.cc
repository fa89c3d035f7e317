#include "sfm/colmap_runner.h"

#include "database/database.h"

#include <fcntl.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>

#include "util/error.h"

namespace hddnet {

std::string ColmapExecutable(const std::string& configured) {
  if (!configured.empty()) return configured;
  const char* env = std::getenv("HDDNET_COLMAP_EXECUTABLE");
  if (env && *env) return env;
  return "colmap";
}

namespace {
std::string Quote(const std::string& s) {
  if (!s.empty() && s.find_first_of(" \t\n'\"\\$`*?;&|<>()[]{}#~!") == std::string::npos) return s;
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') out += "'\\''";
    else out += c;
  }
  return out + "'";
}
// execvp's search, done in the parent: "" when not found or not executable.
std::string FindExecutable(const std::string& name) {
  auto executable = [](const std::string& p) {
    struct stat st;
    return ::stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode) && ::access(p.c_str(), X_OK) == 0;
  };
  if (name.find('/') != std::string::npos) return executable(name) ? name : "";
  const char* path = std::getenv("PATH");
  std::string dirs = path ? path : "/usr/local/bin:/usr/bin:/bin";
  size_t start = 0;
  while (start <= dirs.size()) {
    size_t end = dirs.find(':', start);
    if (end == std::string::npos) end = dirs.size();
    const std::string dir = end > start ? dirs.substr(start, end - start) : ".";
    const std::string candidate = dir + "/" + name;
    if (executable(candidate)) return candidate;
    start = end + 1;
  }
  return "";
}
}  // namespace

std::string FormatCommandLine(const std::string& executable, const std::vector<std::string>& args) {
  std::string line = Quote(executable);
  for (const auto& a : args) line += " " + Quote(a);
  return line;
}

int RunProcess(const std::string& executable, const std::vector<std::string>& args,
               const std::string& log_path) {
  namespace fs = std::filesystem;
  const fs::path parent = fs::path(log_path).parent_path();
  if (!parent.empty()) {
    std::error_code ec;
    fs::create_directories(parent, ec);
    HDDNET_CHECK(!ec, "cannot create the log folder ", parent.string(), ": ", ec.message());
  }
  {
    std::ofstream log(log_path, std::ios::app);
    HDDNET_CHECK(log.good(), "cannot write the log file ", log_path);
    log << "$ " << FormatCommandLine(executable, args) << "\n";
  }
  // Everything the child needs is prepared before fork(): between fork and exec a
  // multi-threaded parent's child may only make async-signal-safe calls.
  const std::string program = FindExecutable(executable);
  HDDNET_CHECK(!program.empty(), "cannot start ", FormatCommandLine(executable, args),
               ": not found (on PATH: ", std::getenv("PATH") ? std::getenv("PATH") : "", ")");
  const int out_fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  HDDNET_CHECK(out_fd >= 0, "cannot write the log file ", log_path, ": ", std::strerror(errno));
  const int in_fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
  std::vector<std::string> storage;
  storage.push_back(executable);
  storage.insert(storage.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& s : storage) argv.push_back(s.data());
  argv.push_back(nullptr);
  const pid_t parent_pid = ::getpid();
  const pid_t pid = ::fork();
  if (pid == 0) {
    // The child dies with us: a COLMAP verifier or mapper left running after the parent
    // was killed (-9 included) would go on writing the database the rerun resumes.
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent_pid) ::_exit(127);  // the parent died before prctl
    ::dup2(out_fd, STDOUT_FILENO);
    ::dup2(out_fd, STDERR_FILENO);
    if (in_fd >= 0) ::dup2(in_fd, STDIN_FILENO);
    ::execv(program.c_str(), argv.data());
    ::_exit(127);
  }
  const int fork_errno = errno;
  ::close(out_fd);
  if (in_fd >= 0) ::close(in_fd);
  HDDNET_CHECK(pid > 0, "cannot start ", FormatCommandLine(executable, args), ": ",
               std::strerror(fork_errno));
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    HDDNET_CHECK(errno == EINTR, "waitpid failed for ", executable, ": ", std::strerror(errno));
  }
  if (WIFEXITED(status)) {
    // 127: exec failed in the child (as a shell reports it).
    return WEXITSTATUS(status);
  }
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return 1;
}

std::string TailOfFile(const std::string& path, int max_lines) {
  std::ifstream in(path);
  if (!in) return "";
  std::deque<std::string> lines;
  std::string line;
  while (std::getline(in, line)) {
    lines.push_back(line);
    if (static_cast<int>(lines.size()) > max_lines) lines.pop_front();
  }
  std::string out;
  for (const auto& l : lines) out += "  " + l + "\n";
  return out;
}

void RunColmap(const std::string& executable, const std::vector<std::string>& args,
               const std::string& log_path) {
  // The COLMAP this project drives is Debian's 3.8: never on a newer database.
  for (size_t i = 0; i + 1 < args.size(); ++i)
    if (args[i] == "--database_path") CheckDatabaseForColmap38(args[i + 1], args.at(0));
  const int code = RunProcess(executable, args, log_path);
  if (code != 0) {
    throw Error(Msg("command failed (exit status ", code, "): ",
                    FormatCommandLine(executable, args), "\nlog: ", log_path, ", last lines:\n",
                    TailOfFile(log_path)));
  }
}

}  // namespace hddnet
