#include "evaluation/process.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace {

TEST(Process, ReturnsTheExitStatusAndLogsBothStreams) {
  const std::string dir = HDDNET_TEST_TMP_DIR "/process";
  std::filesystem::create_directories(dir);
  const std::string log = dir + "/log.txt";
  EXPECT_EQ(RunProgram({"sh", "-c", "echo to-stdout; echo to-stderr >&2; exit 3"}, log), 3);
  const std::string text = ReadFileToString(log);
  EXPECT_NE(text.find("to-stdout"), std::string::npos);
  EXPECT_NE(text.find("to-stderr"), std::string::npos);
  EXPECT_EQ(RunProgram({"true"}, log), 0);
  EXPECT_EQ(LogTail(dir + "/absent.txt").find("no log"), 1u);
}

TEST(Process, MissingProgramIsAnErrorNamingIt) {
  const std::string log = HDDNET_TEST_TMP_DIR "/process/log2.txt";
  std::filesystem::create_directories(HDDNET_TEST_TMP_DIR "/process");
  try {
    RunProgram({"hddnet-no-such-program-xyz"}, log);
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("hddnet-no-such-program-xyz"), std::string::npos);
  }
}

}  // namespace
}  // namespace hddnet
