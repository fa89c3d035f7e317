#include "image/image_list.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <opencv2/imgcodecs.hpp>

#include "util/error.h"
#include "util/misc.h"
#include "testing/error_text.h"

namespace hddnet {
namespace {
namespace fs = std::filesystem;

std::string TestDir(const std::string& name) {
  const std::string dir = std::string(HDDNET_TEST_TMP_DIR) + "/image_list/" + name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

using testing::ErrorText;

// Listing looks only at names, so the files need not be real images.
std::string MakeTree(const std::string& name) {
  const std::string root = TestDir(name);
  for (const char* rel : {"b.jpg", "a.png", "Z.PNG", "notes.txt", "sub/c.JPG", "sub/x.jpeg.bak",
                          "sub/deeper/d.tiff", "sub/deeper/e.Webp", "aa/f.bmp", "noext"}) {
    const fs::path p = fs::path(root) / rel;
    fs::create_directories(p.parent_path());
    WriteFileAtomic(p.string(), "x");
  }
  fs::create_directories(root + "/empty_dir.jpg");  // a directory, not an image
  return root;
}

TEST(ImageList, RecursiveSortedRelativeNames) {
  const std::string root = MakeTree("tree");
  const std::vector<std::string> expected = {"Z.PNG",        "a.png",
                                             "aa/f.bmp",     "b.jpg",
                                             "sub/c.JPG",    "sub/deeper/d.tiff",
                                             "sub/deeper/e.Webp"};
  EXPECT_EQ(ListImages(root), expected);
  EXPECT_EQ(ListImages(root + "/"), expected);  // trailing slash does not leak into names
  EXPECT_EQ(ListImages(root + "/sub"),
            (std::vector<std::string>{"c.JPG", "deeper/d.tiff", "deeper/e.Webp"}));
}

TEST(ImageList, MissingImagePath) {
  const std::string root = TestDir("missing");
  std::string msg = ErrorText([&] { ListImages(root + "/nope"); });
  EXPECT_NE(msg.find(root + "/nope"), std::string::npos) << msg;
  EXPECT_NE(msg.find("does not exist"), std::string::npos) << msg;
  WriteFileAtomic(root + "/file", "x");
  msg = ErrorText([&] { ListImages(root + "/file"); });
  EXPECT_NE(msg.find("not a directory"), std::string::npos) << msg;
}

TEST(ImageList, ListFileKeepsOrderSkipsComments) {
  const std::string root = MakeTree("listed");
  const std::string list = root + "/../listed_list.txt";
  WriteFileAtomic(list, "# my images\n\n  sub/c.JPG  \nb.jpg\r\n   # indented comment\nnotes.txt\n");
  // Order as written (COLMAP keeps it); an explicitly listed name need not have an
  // image extension.
  EXPECT_EQ(ListImages(root, list), (std::vector<std::string>{"sub/c.JPG", "b.jpg", "notes.txt"}));
}

TEST(ImageList, ListFileErrors) {
  const std::string root = MakeTree("listerr");
  const std::string list = root + "/../listerr_list.txt";
  WriteFileAtomic(list, "b.jpg\n# comment\nsub/missing.jpg\n");
  std::string msg = ErrorText([&] { ListImages(root, list); });
  EXPECT_NE(msg.find(list), std::string::npos) << msg;
  EXPECT_NE(msg.find("line 3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("sub/missing.jpg"), std::string::npos) << msg;

  WriteFileAtomic(list, "b.jpg\na.png\nb.jpg\n");
  msg = ErrorText([&] { ListImages(root, list); });
  EXPECT_NE(msg.find("line 3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("twice"), std::string::npos) << msg;

  WriteFileAtomic(list, "empty_dir.jpg\n");  // a directory is not an image
  EXPECT_THROW(ListImages(root, list), Error);
  WriteFileAtomic(list, root + "/b.jpg\n");
  msg = ErrorText([&] { ListImages(root, list); });
  EXPECT_NE(msg.find("absolute"), std::string::npos) << msg;

  // Names that leave image_path, or that are another spelling of a listed image.
  const std::string outside = fs::path(root).filename().string() + "_outside.jpg";
  WriteFileAtomic(root + "/../" + outside, "x");
  for (const std::string& name : {"../" + outside, "sub/../../" + outside}) {
    WriteFileAtomic(list, name + "\n");
    msg = ErrorText([&] { ListImages(root, list); });
    EXPECT_NE(msg.find("outside image_path"), std::string::npos) << name << ": " << msg;
  }
  for (const std::string name : {"sub/../b.jpg", "./b.jpg", "sub//c.JPG"}) {
    WriteFileAtomic(list, name + "\n");
    msg = ErrorText([&] { ListImages(root, list); });
    EXPECT_NE(msg.find("normal form"), std::string::npos) << name << ": " << msg;
  }

  msg = ErrorText([&] { ListImages(root, root + "/no_such_list.txt"); });
  EXPECT_NE(msg.find("no_such_list.txt"), std::string::npos) << msg;
}

TEST(ImageList, MaskPath) {
  EXPECT_EQ(MaskPathForImage("masks", "sub/c.jpg"), "masks/sub/c.jpg.png");
  EXPECT_EQ(MaskPathForImage("/data/masks/", "a.png"), "/data/masks/a.png.png");
}

TEST(ImageList, ReadMask) {
  const std::string dir = TestDir("mask");
  cv::Mat mask(4, 6, CV_8UC1, cv::Scalar(255));
  mask(cv::Rect(0, 0, 3, 4)).setTo(0);
  mask.at<uchar>(3, 5) = 7;
  ASSERT_TRUE(cv::imwrite(dir + "/m.png", mask));
  const cv::Mat read = ReadMask(dir + "/m.png", 6, 4);
  ASSERT_EQ(read.type(), CV_8UC1);
  EXPECT_EQ(cv::norm(read, mask, cv::NORM_INF), 0);

  std::string msg = ErrorText([&] { ReadMask(dir + "/m.png", 4, 6); });
  EXPECT_NE(msg.find(dir + "/m.png"), std::string::npos) << msg;
  EXPECT_NE(msg.find("6x4"), std::string::npos) << msg;
  EXPECT_NE(msg.find("4x6"), std::string::npos) << msg;
  msg = ErrorText([&] { ReadMask(dir + "/none.png", 6, 4); });
  EXPECT_NE(msg.find(dir + "/none.png"), std::string::npos) << msg;

  // Colour masks become one channel; 16-bit small values stay non-zero.
  cv::Mat colour(4, 6, CV_8UC3, cv::Scalar(255, 255, 255));
  colour.at<cv::Vec3b>(1, 1) = cv::Vec3b(0, 0, 0);
  ASSERT_TRUE(cv::imwrite(dir + "/c.png", colour));
  const cv::Mat c = ReadMask(dir + "/c.png", 6, 4);
  ASSERT_EQ(c.type(), CV_8UC1);
  EXPECT_EQ(c.at<uchar>(1, 1), 0);
  EXPECT_EQ(c.at<uchar>(0, 0), 255);
  cv::Mat m16(4, 6, CV_16UC1, cv::Scalar(0));
  m16.at<uint16_t>(2, 2) = 1;
  m16.at<uint16_t>(2, 3) = 65535;
  ASSERT_TRUE(cv::imwrite(dir + "/m16.png", m16));
  const cv::Mat r16 = ReadMask(dir + "/m16.png", 6, 4);
  ASSERT_EQ(r16.type(), CV_8UC1);
  EXPECT_EQ(r16.at<uchar>(0, 0), 0);
  EXPECT_GT(r16.at<uchar>(2, 2), 0);
  EXPECT_EQ(r16.at<uchar>(2, 3), 255);
}

}  // namespace
}  // namespace hddnet
