#include "evaluation/hpatches.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "synthetic_sequence.h"
#include "util/error.h"
#include "util/misc.h"
#include "testing/error_text.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;
const std::string kTmp = HDDNET_TEST_TMP_DIR "/hpatches";

using testing::ErrorText;

std::string Fresh(const std::string& name) {
  const std::string dir = kTmp + "/" + name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

TEST(HPatches, GroupsComeFromTheFolderPrefix) {
  EXPECT_EQ(SequenceGroup("v_graf"), "viewpoint");
  EXPECT_EQ(SequenceGroup("i_leuven"), "illumination");
  EXPECT_EQ(SequenceGroup("b_bikes"), "blur");
  EXPECT_EQ(SequenceGroup("j_ubc_extra"), "JPEG");
  EXPECT_EQ(SequenceGroup("x_other"), "x");
  EXPECT_EQ(SequenceGroup("plain"), "plain");
}

TEST(HPatches, NamedGroupsRankInThePapersOrder) {
  EXPECT_EQ(SequenceGroupRank("viewpoint"), 0);
  EXPECT_EQ(SequenceGroupRank("illumination"), 1);
  EXPECT_EQ(SequenceGroupRank("blur"), 2);
  EXPECT_EQ(SequenceGroupRank("JPEG"), 3);
  EXPECT_EQ(SequenceGroupRank("x"), 4);
  // Every named group's prefix maps to it, and its rank is its place in the list.
  const auto& groups = NamedSequenceGroups();
  for (size_t i = 0; i < groups.size(); ++i) {
    EXPECT_EQ(SequenceGroup(std::string(groups[i].prefix) + "_seq"), groups[i].name);
    EXPECT_EQ(SequenceGroupRank(groups[i].name), static_cast<int>(i));
  }
}

TEST(HPatches, ReadsHomographyFiles) {
  const std::string dir = Fresh("hfiles");
  WriteFileAtomic(dir + "/ok", "  1.5 0 -3.25e1 \n\n0 2 4\n1e-4 0 1   \n");
  const Eigen::Matrix3d H = ReadHomographyFile(dir + "/ok");
  EXPECT_EQ(H(0, 0), 1.5);
  EXPECT_EQ(H(0, 2), -32.5);
  EXPECT_EQ(H(1, 2), 4.0);
  EXPECT_EQ(H(2, 0), 1e-4);
}

TEST(HPatches, MalformedHomographiesAreErrorsNamingTheFile) {
  const std::string dir = Fresh("hbad");
  const std::pair<const char*, const char*> cases[] = {
      {"two_rows", "1 0 0\n0 1 0\n"},      {"four_cols", "1 0 0 0\n0 1 0 0\n0 0 1 0\n"},
      {"garbage", "1 0 0\n0 x 0\n0 0 1\n"}, {"singular", "1 2 3\n2 4 6\n0 0 1\n"},
      {"nan", "1 0 0\n0 nan 0\n0 0 1\n"},   {"four_rows", "1 0 0\n0 1 0\n0 0 1\n1 1 1\n"}};
  for (const auto& [name, text] : cases) {
    const std::string path = dir + "/" + name;
    WriteFileAtomic(path, text);
    const std::string msg = ErrorText([&] { ReadHomographyFile(path); });
    EXPECT_NE(msg.find(path), std::string::npos) << name << ": '" << msg << "'";
  }
  const std::string missing = ErrorText([&] { ReadHomographyFile(dir + "/absent"); });
  EXPECT_NE(missing.find(dir + "/absent"), std::string::npos) << missing;
  EXPECT_NE(missing.find("missing"), std::string::npos) << missing;
  EXPECT_NE(ErrorText([&] { ReadHomographyFile(dir + "/two_rows"); }).find("3x3"), std::string::npos);
}

TEST(HPatches, FindsImagesWithAnyExtension) {
  const std::string dir = Fresh("images");
  const cv::Mat img(8, 8, CV_8UC1, cv::Scalar(100));
  cv::imwrite(dir + "/1.pgm", img);
  cv::imwrite(dir + "/2.PNG", img);
  cv::imwrite(dir + "/3.png", img);
  cv::imwrite(dir + "/3.jpg", img);
  WriteFileAtomic(dir + "/4.txt", "not an image");
  EXPECT_EQ(FindSequenceImage(dir, 1), dir + "/1.pgm");
  EXPECT_EQ(FindSequenceImage(dir, 2), dir + "/2.PNG");
  EXPECT_NE(ErrorText([&] { FindSequenceImage(dir, 3); }).find("ambiguous"), std::string::npos);
  const std::string msg = ErrorText([&] { FindSequenceImage(dir, 4); });
  EXPECT_NE(msg.find("image 4 is missing"), std::string::npos) << msg;
  EXPECT_NE(msg.find(dir), std::string::npos) << msg;
}

TEST(HPatches, ReadsADatasetAndSkipsLargeSequences) {
  const std::string root = Fresh("dataset");
  const Eigen::Matrix3d H = testing::MildHomography(64, 48, 5, 1.0, 0);
  testing::WriteSequence(root + "/v_small", testing::RandomTexture(64, 48, 1), {H, H});
  testing::WriteSequence(root + "/i_small", testing::RandomTexture(64, 48, 2), {H, H}, ".ppm");
  // 1601 px long side: over the D2-Net limit of 1600x1200 (in either orientation).
  testing::WriteSequence(root + "/x_large", testing::RandomTexture(40, 1601, 3), {H, H});
  fs::create_directories(root + "/.hidden");
  WriteFileAtomic(root + "/README", "not a sequence");

  HomographyDatasetOptions options;
  options.num_images = 3;
  HomographyDataset d = ReadHomographyDataset(root, options);
  ASSERT_EQ(d.sequences.size(), 2u);
  EXPECT_EQ(d.sequences[0].name, "i_small");
  EXPECT_EQ(d.sequences[0].group, "illumination");
  EXPECT_EQ(d.sequences[1].name, "v_small");
  EXPECT_EQ(d.sequences[1].num_images(), 3);
  EXPECT_EQ(d.sequences[1].widths[2], 64);
  EXPECT_EQ(d.sequences[1].heights[2], 48);
  EXPECT_TRUE(d.sequences[1].homographies[0].isIdentity());
  EXPECT_TRUE(d.sequences[1].homographies[2].isApprox(H, 1e-12));
  ASSERT_EQ(d.skipped.size(), 1u);
  EXPECT_EQ(d.skipped[0].name, "x_large");
  EXPECT_NE(d.skipped[0].reason.find("40x1601"), std::string::npos) << d.skipped[0].reason;

  options.skip_large_images = false;
  d = ReadHomographyDataset(root, options);
  EXPECT_EQ(d.sequences.size(), 3u);
  EXPECT_TRUE(d.skipped.empty());

  // The limit is inclusive: a 1601 px limit admits the 1601 px image.
  options.skip_large_images = true;
  options.max_long_side = 1601;
  EXPECT_EQ(ReadHomographyDataset(root, options).sequences.size(), 3u);
}

TEST(HPatches, BrokenSequencesAreErrorsNamingTheFile) {
  const std::string root = Fresh("broken");
  const Eigen::Matrix3d H = testing::MildHomography(32, 32, 5, 1.0, 0);
  testing::WriteSequence(root + "/v_a", testing::RandomTexture(32, 32, 4), {H, H});
  HomographyDatasetOptions options;
  options.num_images = 3;
  EXPECT_NO_THROW(ReadHomographyDataset(root, options));

  WriteFileAtomic(root + "/v_a/H_1_3", "1 0 0\n0 1 0\n");
  std::string msg = ErrorText([&] { ReadHomographyDataset(root, options); });
  EXPECT_NE(msg.find(root + "/v_a/H_1_3"), std::string::npos) << msg;

  testing::WriteSequence(root + "/v_a", testing::RandomTexture(32, 32, 4), {H, H});
  fs::remove(root + "/v_a/H_1_2");
  msg = ErrorText([&] { ReadHomographyDataset(root, options); });
  EXPECT_NE(msg.find(root + "/v_a/H_1_2"), std::string::npos) << msg;

  testing::WriteSequence(root + "/v_a", testing::RandomTexture(32, 32, 4), {H, H});
  fs::remove(root + "/v_a/3.png");
  msg = ErrorText([&] { ReadHomographyDataset(root, options); });
  EXPECT_NE(msg.find("image 3 is missing"), std::string::npos) << msg;
  EXPECT_NE(msg.find(root + "/v_a"), std::string::npos) << msg;

  testing::WriteSequence(root + "/v_a", testing::RandomTexture(32, 32, 4), {H, H});
  WriteFileAtomic(root + "/v_a/2.png", "corrupt");
  msg = ErrorText([&] { ReadHomographyDataset(root, options); });
  EXPECT_NE(msg.find(root + "/v_a/2.png"), std::string::npos) << msg;

  EXPECT_NE(ErrorText([&] { ReadHomographyDataset(root + "/nope", options); }).find(root + "/nope"),
            std::string::npos);
  options.num_images = 1;
  EXPECT_NE(ErrorText([&] { options.Check(); }).find("num_images"), std::string::npos);
}

}  // namespace
}  // namespace hddnet
