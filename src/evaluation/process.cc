#include "evaluation/process.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>

#include <cerrno>
#include <cstring>

#include "util/error.h"
#include "util/misc.h"

extern char** environ;

namespace hddnet {

int RunProgram(const std::vector<std::string>& args, const std::string& log_path) {
  HDDNET_CHECK(!args.empty() && !args[0].empty(), "RunProgram: no program given");
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                   0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  pid_t pid = 0;
  const int err = posix_spawnp(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  HDDNET_CHECK(err == 0, "cannot start '", args[0], "': ", std::strerror(err));
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    HDDNET_CHECK(errno == EINTR, "waiting for '", args[0], "' failed: ", std::strerror(errno));
  }
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return -1;
}

std::string LogTail(const std::string& path, size_t max_chars) {
  std::string text;
  try {
    text = ReadFileToString(path);
  } catch (const Error&) {
    return "(no log at '" + path + "')";
  }
  return text.size() > max_chars ? "..." + text.substr(text.size() - max_chars) : text;
}

}  // namespace hddnet
