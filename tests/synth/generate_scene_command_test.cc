#include "generate_scene_command.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

namespace hddnet {
namespace {

int RunCommand(std::vector<std::string> args) {
  args.insert(args.begin(), "generate_scene");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  return RunGenerateScene(static_cast<int>(argv.size()), argv.data());
}

TEST(SynthGenerateScene, WritesASceneAndAHomographySequence) {
  namespace fs = std::filesystem;
  const std::string dir = HDDNET_TEST_TMP_DIR "/synth_generate_scene";
  fs::remove_all(dir);
  ASSERT_EQ(RunCommand({"--output_path", dir + "/scene", "--num_images", "3", "--width", "160",
                 "--height", "120", "--seed", "4"}),
            0);
  for (const char* name : {"image_000.jpg", "image_001.jpg", "image_002.jpg"}) {
    const cv::Mat image = cv::imread(dir + "/scene/images/" + name);
    ASSERT_FALSE(image.empty()) << name;
    EXPECT_EQ(image.size(), cv::Size(160, 120));
  }
  EXPECT_FALSE(fs::exists(dir + "/scene/images/image_003.jpg"));
  EXPECT_TRUE(fs::exists(dir + "/scene/cameras.txt"));
  EXPECT_TRUE(fs::exists(dir + "/scene/sparse_gt/images.txt"));

  ASSERT_EQ(RunCommand({"--type", "homography", "--output_path", dir + "/hseq", "--num_images", "3",
                 "--width", "160", "--height", "120"}),
            0);
  EXPECT_TRUE(fs::exists(dir + "/hseq/3.ppm"));
  EXPECT_TRUE(fs::exists(dir + "/hseq/H_1_3"));
  EXPECT_FALSE(fs::exists(dir + "/hseq/4.ppm"));
}

TEST(SynthGenerateScene, ErrorsReturnNonZero) {
  const std::string dir = HDDNET_TEST_TMP_DIR "/synth_generate_scene_bad";
  EXPECT_NE(RunCommand({}), 0);                                            // no --output_path
  EXPECT_NE(RunCommand({"--output_path", dir, "--type", "sphere"}), 0);  // bad type
  EXPECT_NE(RunCommand({"--output_path", dir, "--width", "abc"}), 0);    // not a number
  EXPECT_NE(RunCommand({"--output_path", dir, "--num_images", "0"}), 0);
  EXPECT_NE(RunCommand({"--output_path", dir, "--bogus", "1"}), 0);
  EXPECT_EQ(RunCommand({"--help"}), 0);
  EXPECT_FALSE(std::filesystem::exists(dir + "/images"));
}

}  // namespace
}  // namespace hddnet
