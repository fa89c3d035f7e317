#include "sfm/colmap_runner.h"

#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <thread>

#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

std::string TmpDir(const std::string& name) {
  const fs::path d = fs::path(HDDNET_TEST_TMP_DIR) / "sfm" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d.string();
}

TEST(ColmapRunner, OutputGoesToTheLogAndArgumentsAreVerbatim) {
  const std::string dir = TmpDir("runner_log");
  const std::string log = dir + "/sub/run.log";  // the folder is created
  EXPECT_EQ(RunProcess("/bin/sh", {"-c", "echo out; echo err >&2; echo \"$1\"", "sh", "a b;$x"}, log), 0);
  const std::string text = ReadFileToString(log);
  EXPECT_NE(text.find("out\n"), std::string::npos) << text;
  EXPECT_NE(text.find("err\n"), std::string::npos) << text;
  EXPECT_NE(text.find("a b;$x\n"), std::string::npos) << text;  // no shell expansion
  EXPECT_EQ(text.rfind("$ /bin/sh -c", 0), 0u) << text;         // the command heads the log
}

TEST(ColmapRunner, ExitStatusAndFailureMessage) {
  const std::string dir = TmpDir("runner_fail");
  EXPECT_EQ(RunProcess("/bin/sh", {"-c", "exit 3"}, dir + "/a.log"), 3);
  try {
    RunColmap("/bin/sh", {"-c", "echo the reason; exit 5"}, dir + "/b.log");
    FAIL() << "no exception";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("exit status 5"), std::string::npos) << m;
    EXPECT_NE(m.find("/bin/sh -c 'echo the reason; exit 5'"), std::string::npos) << m;
    EXPECT_NE(m.find("the reason"), std::string::npos) << m;
    EXPECT_NE(m.find(dir + "/b.log"), std::string::npos) << m;
  }
  EXPECT_THROW(RunColmap("/nonexistent/colmap", {"help"}, dir + "/c.log"), Error);
}

// A verifier or mapper must not outlive a parent killed with -9: it would go on writing
// the database that the rerun resumes.
TEST(ColmapRunner, TheChildDiesWithItsParent) {
  const std::string dir = TmpDir("runner_orphan");
  const std::string pid_file = dir + "/child.pid";
  const pid_t parent = ::fork();
  ASSERT_GE(parent, 0);
  if (parent == 0) {
    RunProcess("/bin/sh", {"-c", "echo $$ > " + pid_file + ".tmp; mv " + pid_file + ".tmp " +
                                     pid_file + "; exec sleep 60"},
               dir + "/orphan.log");
    ::_exit(0);
  }
  pid_t child = 0;
  for (int i = 0; i < 200 && child == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
    if (fs::exists(pid_file)) child = std::stoi(ReadFileToString(pid_file));
  }
  ASSERT_GT(child, 0) << "the child never started";
  ASSERT_EQ(::kill(child, 0), 0);
  ::kill(parent, SIGKILL);
  ::waitpid(parent, nullptr, 0);
  bool gone = false;
  for (int i = 0; i < 200 && !gone; ++i) {
    // The child is reparented to init (or a subreaper), which reaps it once it is killed.
    std::string stat;
    try {
      stat = ReadFileToString("/proc/" + std::to_string(child) + "/stat");
    } catch (const Error&) {
    }
    gone = stat.empty() || stat.find(") Z") != std::string::npos;
    if (!gone) std::this_thread::sleep_for(std::chrono::milliseconds(25));
  }
  EXPECT_TRUE(gone) << "child " << child << " outlived its parent";
  if (!gone) ::kill(child, SIGKILL);
}

TEST(ColmapRunner, ExecutableChoice) {
  EXPECT_EQ(ColmapExecutable("/x/colmap"), "/x/colmap");
  ::setenv("HDDNET_COLMAP_EXECUTABLE", "/y/colmap", 1);
  EXPECT_EQ(ColmapExecutable(), "/y/colmap");
  ::unsetenv("HDDNET_COLMAP_EXECUTABLE");
  EXPECT_EQ(ColmapExecutable(), "colmap");
}

}  // namespace
}  // namespace hddnet
