#include "sfm/colmap_runner.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>

#include "util/error.h"

extern char** environ;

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
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log_path.c_str(),
                                   O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  std::vector<std::string> storage;
  storage.push_back(executable);
  storage.insert(storage.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& s : storage) argv.push_back(s.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, executable.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  HDDNET_CHECK(rc == 0, "cannot start ", FormatCommandLine(executable, args), ": ",
               std::strerror(rc));
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    HDDNET_CHECK(errno == EINTR, "waitpid failed for ", executable, ": ", std::strerror(errno));
  }
  if (WIFEXITED(status)) {
    // posix_spawnp reports a missing executable through exit status 127 of the child.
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
  const int code = RunProcess(executable, args, log_path);
  if (code != 0) {
    throw Error(Msg("command failed (exit status ", code, "): ",
                    FormatCommandLine(executable, args), "\nlog: ", log_path, ", last lines:\n",
                    TailOfFile(log_path)));
  }
}

}  // namespace hddnet
