#pragma once
// Runs the hddnet_colmap executable for command-level tests and captures its output.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <string>

#include "util/misc.h"

namespace hddnet::testing {

struct CommandResult {
  int code;
  std::string out;  // stdout and stderr
};

// Runs a shell command line, its output captured. One log per test (CTest runs the tests
// of a file in parallel processes).
inline CommandResult RunCommand(const std::string& command_line) {
  const std::string log = std::string(HDDNET_TEST_TMP_DIR "/cmd_") +
                          ::testing::UnitTest::GetInstance()->current_test_info()->test_suite_name() +
                          "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name() +
                          ".log";
  const int status = std::system((command_line + " > " + log + " 2>&1").c_str());
  return {WEXITSTATUS(status), ReadFileToString(log)};
}

inline CommandResult RunHddnetColmap(const std::string& args) {
  return RunCommand(std::string(HDDNET_COLMAP_EXE) + " " + args);
}

}  // namespace hddnet::testing
