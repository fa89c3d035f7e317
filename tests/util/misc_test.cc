#include "util/misc.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <utility>
#include <vector>

#include "util/error.h"

namespace hddnet {
namespace {

TEST(Misc, SplitAndTrim) {
  EXPECT_EQ(Split("a,b,,c", ','), (std::vector<std::string>{"a", "b", "", "c"}));
  EXPECT_EQ(Trim("  x y \n"), "x y");
}

TEST(Misc, ParseDoubleListRejectsGarbage) {
  EXPECT_EQ(ParseDoubleList("1, 2.5,3", "p"), (std::vector<double>{1, 2.5, 3}));
  EXPECT_THROW(ParseDoubleList("1,abc", "camera_params"), Error);
  try {
    ParseDoubleList("1,abc", "camera_params");
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("camera_params"), std::string::npos);
  }
}

// Found by fuzz_model_file: "1e300" reached static_cast<int>, which is undefined.
TEST(Misc, ParseIntListRejectsFractionsAndValuesOutsideInt) {
  EXPECT_EQ(ParseIntList("3, -2,2147483647", "k"), (std::vector<int>{3, -2, 2147483647}));
  for (const char* bad : {"1.5", "1e300", "-1e300", "2147483648", "nan", "inf", "-inf"})
    EXPECT_THROW(ParseIntList(bad, "k"), Error) << bad;
}

TEST(Misc, FindOptionValueReadsBothFormsLastWins) {
  const char* args[] = {"cmd", "--a", "1", "--preset=fast", "--b", "--preset", "release", "--c"};
  char** argv = const_cast<char**>(args);
  EXPECT_EQ(FindOptionValue(8, argv, "preset", "default"), "release");
  EXPECT_EQ(FindOptionValue(4, argv, "preset", "default"), "fast");
  EXPECT_EQ(FindOptionValue(8, argv, "pre", "default"), "default");  // no prefix match
  EXPECT_EQ(FindOptionValue(8, argv, "c", "x"), "x");                // no value after it
  EXPECT_EQ(FindOptionValue(8, argv, "a", "x"), "1");
}

TEST(Misc, WriteFileAtomicReplacesContent) {
  const std::string dir = HDDNET_TEST_TMP_DIR "/misc";
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/f.txt";
  WriteFileAtomic(path, "one");
  WriteFileAtomic(path, "two");
  EXPECT_EQ(ReadFileToString(path), "two");
  for (const auto& e : std::filesystem::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
  EXPECT_THROW(ReadFileToString(dir + "/missing.txt"), Error);
}

TEST(Misc, FormatDoubleIsTheShortestTextThatReadsBackExactly) {
  EXPECT_EQ(FormatDouble(280), "280");
  EXPECT_EQ(FormatDouble(1520.4), "1520.4");
  EXPECT_EQ(FormatDouble(-0.25), "-0.25");
  EXPECT_EQ(FormatDouble(1e-20), "1e-20");
  for (const double v : {M_PI, 1.0 / 3, -7.28137e5, 0.1 + 0.2, 4.9e-324})
    EXPECT_EQ(std::strtod(FormatDouble(v).c_str(), nullptr), v) << FormatDouble(v);
}

TEST(Misc, ForEachDataLineSkipsBlankAndCommentLinesAndNumbersFromOne) {
  const std::string dir = HDDNET_TEST_TMP_DIR "/misc";
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/lines.txt";
  WriteFileAtomic(path, "# header\n  a b  \n\n\t\n#c\nlast\r\n");
  std::vector<std::pair<std::string, int>> seen;
  ForEachDataLine(path, [&](const std::string& line, int n) { seen.emplace_back(line, n); });
  const std::vector<std::pair<std::string, int>> want = {{"a b", 2}, {"last", 6}};
  EXPECT_EQ(seen, want);
  EXPECT_THROW(ForEachDataLine(dir + "/missing.txt", [](const std::string&, int) {}), Error);
}

TEST(Misc, ScratchFolderIsRemovedWithItsContentAlsoOnAnError) {
  std::string path;
  try {
    const ScratchFolder scratch("misc_test");
    path = scratch.path();
    ASSERT_TRUE(std::filesystem::is_directory(path));
    std::filesystem::create_directories(path + "/sub");
    WriteFileAtomic(path + "/sub/f.txt", "x");
    EXPECT_EQ(ReadFileToString(path + "/sub/f.txt"), "x");
    throw Error("unwind");
  } catch (const Error&) {
  }
  EXPECT_FALSE(std::filesystem::exists(path)) << path;
}

}  // namespace
}  // namespace hddnet
