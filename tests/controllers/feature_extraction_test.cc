#include "controllers/feature_extraction.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "database/database.h"
#include "synth/texture.h"
#include "testing/blob_model.h"
#include "util/error.h"
#include "util/hash.h"
#include "util/misc.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

class FeatureExtractionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::path(HDDNET_TEST_TMP_DIR) / "controllers" /
            ::testing::UnitTest::GetInstance()->current_test_info()->name();
    fs::remove_all(root_);
    fs::create_directories(root_ / "images" / "a");
    fs::create_directories(root_ / "images" / "b");
    model_ = (root_ / "blob.hddnet").string();
    testing::WriteBlobDetectorModel(model_);
    // 4 small textured images in two folders.
    for (int i = 0; i < 4; ++i) {
      cv::Mat t = synth::MakeTexture(128 + 16 * (i % 2), 96, 100 + i);
      cv::imwrite((root_ / "images" / (i < 2 ? "a" : "b") / ("img" + std::to_string(i) + ".png")).string(), t);
    }
    o_.database_path = (root_ / "db.db").string();
    o_.image_path = (root_ / "images").string();
    o_.extraction.model_path = model_;
    o_.extraction.allow_untrained_model = true;
    o_.extraction.num_threads = 2;
    o_.extraction.max_num_features = 200;
    o_.extraction.num_levels_down = 2;
    o_.batch_size = 2;
  }

  FeatureExtractionSummary Run(const FeatureExtractionOptions& o) {
    log_.str("");
    return RunFeatureExtraction(o, log_);
  }
  std::string DbHash() const { return HashFile(o_.database_path); }

  fs::path root_;
  std::string model_;
  FeatureExtractionOptions o_;
  std::ostringstream log_;
};

TEST_F(FeatureExtractionTest, WritesCamerasImagesAndFeatures) {
  const auto s = Run(o_);
  EXPECT_TRUE(s.Complete()) << log_.str();
  EXPECT_EQ(s.num_extracted, 4);
  auto db = Database::Open(o_.database_path);
  EXPECT_EQ(db->NumImages(), 4u);
  EXPECT_EQ(db->NumCameras(), 4u);  // one per image by default
  for (const auto& img : db->ReadAllImages()) {
    const auto cam = db->ReadCamera(img.camera_id);
    ASSERT_TRUE(cam);
    EXPECT_EQ(cam->model_id, kSimpleRadial);
    EXPECT_FALSE(cam->prior_focal_length);  // no EXIF in PNGs
    EXPECT_DOUBLE_EQ(cam->params[0], 1.2 * std::max(cam->width, cam->height));
    const auto kps = db->ReadKeypoints(img.image_id);
    const auto desc = db->ReadDescriptorsFloat(img.image_id);
    EXPECT_GT(kps.size(), 10u);
    EXPECT_LE(kps.size(), 200u);
    EXPECT_EQ(desc.rows(), static_cast<Eigen::Index>(kps.size()));
    EXPECT_EQ(desc.cols(), 128);
    for (const auto& k : kps) {
      EXPECT_GT(k.x, 0.f);
      EXPECT_LT(k.x, static_cast<float>(cam->width));
    }
    const auto rec = db->ReadFeatureRecord(img.image_id);
    ASSERT_TRUE(rec);
    EXPECT_EQ(rec->descriptor_dim, 128);
    EXPECT_EQ(rec->model_hash, HashFile(model_));
    EXPECT_NE(rec->options_text.find("hddnet-release-128"), std::string::npos);
  }
  EXPECT_TRUE(db->ReadImageWithName("a/img0.png").has_value());  // names relative, '/'
  EXPECT_NE(log_.str().find("[4/4]"), std::string::npos);       // progress
}

TEST_F(FeatureExtractionTest, CameraOptions) {
  auto o = o_;
  o.reader.single_camera_per_folder = true;
  o.reader.camera_model = "PINHOLE";
  // Each folder holds a 128- and a 144-wide image: as in COLMAP, an image that does not
  // fit its folder's shared camera is refused (and named).
  const auto s0 = Run(o);
  EXPECT_EQ(s0.num_extracted, 2);
  ASSERT_EQ(s0.failures.size(), 2u);
  EXPECT_NE(s0.failures[0].find("shared camera"), std::string::npos) << s0.failures[0];
  {
    auto db = Database::Open(o.database_path);
    EXPECT_EQ(db->NumCameras(), 2u);
    EXPECT_EQ(db->ReadAllCameras()[0].model_id, kPinhole);
  }
  fs::remove(o.database_path);
  o = o_;
  o.reader.single_camera = true;
  o.reader.camera_params = "100,64,48,0";
  o.image_list_path = (root_ / "list.txt").string();
  std::ofstream((root_ / "list.txt").string()) << "# comment\na/img0.png\nb/img2.png\n";
  auto s = Run(o);
  EXPECT_TRUE(s.Complete()) << log_.str();
  auto db = Database::Open(o.database_path);
  EXPECT_EQ(db->NumImages(), 2u);
  ASSERT_EQ(db->NumCameras(), 1u);
  const auto cam = db->ReadAllCameras().at(0);
  EXPECT_TRUE(cam.prior_focal_length);
  EXPECT_EQ(cam.params, (std::vector<double>{100, 64, 48, 0}));  // SIMPLE_RADIAL f,cx,cy,k
  db.reset();
  // existing_camera_id: new images use that camera; a missing id is refused up front.
  auto e = o;
  std::ofstream((root_ / "list2.txt").string()) << "a/img0.png\nb/img2.png\n";
  e.image_list_path = (root_ / "list2.txt").string();
  e.database_path = (root_ / "db2.db").string();
  e.reader.camera_params.clear();
  e.reader.single_camera = false;
  e.reader.existing_camera_id = 7;
  EXPECT_THROW(Run(e), Error);
  {
    auto db2 = Database::Open(e.database_path);
    Camera c = cam;
    c.camera_id = 7;
    db2->WriteCamera(c, /*use_camera_id=*/true);
  }
  EXPECT_TRUE(Run(e).Complete()) << log_.str();
  auto db2 = Database::Open(e.database_path);
  EXPECT_EQ(db2->NumCameras(), 1u);
  for (const auto& img : db2->ReadAllImages()) EXPECT_EQ(img.camera_id, 7u);
}

TEST_F(FeatureExtractionTest, ResumesAndDetectsOtherSettings) {
  auto o = o_;
  o.image_list_path = (root_ / "list.txt").string();
  std::ofstream((root_ / "list.txt").string()) << "a/img0.png\nb/img3.png\n";
  EXPECT_EQ(Run(o).num_extracted, 2);
  // The full run resumes: the two done images are skipped, unchanged.
  auto db0 = Database::Open(o_.database_path);
  const auto kp_before = db0->ReadKeypoints(db0->ReadImageWithName("a/img0.png")->image_id);
  db0.reset();
  auto s = Run(o_);
  EXPECT_TRUE(s.Complete());
  EXPECT_EQ(s.num_already_done, 2);
  EXPECT_EQ(s.num_extracted, 2);
  auto db1 = Database::Open(o_.database_path);
  const auto id0 = db1->ReadImageWithName("a/img0.png")->image_id;
  EXPECT_EQ(db1->ReadKeypoints(id0).size(), kp_before.size());
  db1.reset();
  // Other options: refused before anything is written.
  const std::string before = DbHash();
  auto other = o_;
  other.extraction.max_num_features = 100;
  EXPECT_THROW(Run(other), Error);
  // Another model: refused too.
  auto other_model = o_;
  other_model.extraction.model_path = (root_ / "paper.hddnet").string();
  testing::WriteBlobDetectorModel(other_model.extraction.model_path, nets::ModelConfig::Paper());
  try {
    Run(other_model);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("another model or other extraction options"),
              std::string::npos);
  }
  EXPECT_EQ(DbHash(), before);
  // --overwrite re-extracts with the new model.
  other_model.overwrite = true;
  auto s2 = Run(other_model);
  EXPECT_TRUE(s2.Complete());
  EXPECT_EQ(s2.num_extracted, 4);
  auto db2 = Database::Open(o_.database_path);
  EXPECT_EQ(db2->ReadDescriptorsFloat(id0).cols(), 256);
  EXPECT_EQ(db2->NumImages(), 4u);
}

// An interrupted run commits the finished images and a rerun resumes from there.
TEST_F(FeatureExtractionTest, InterruptedRunResumes) {
  std::atomic<bool> stop{false};
  // Stop once the second image has been reported.
  struct StopAfter : std::stringbuf {
    std::atomic<bool>* stop;
    int sync() override {
      if (str().find("[2/4]") != std::string::npos) *stop = true;
      return 0;
    }
  } buf;
  buf.stop = &stop;
  std::ostream log(&buf);
  log << std::unitbuf;
  auto o = o_;
  o.batch_size = 3;  // the stop falls inside a batch: those images are still committed
  const auto s = RunFeatureExtraction(o, log, &stop);
  EXPECT_TRUE(s.interrupted);
  EXPECT_FALSE(s.Complete());
  EXPECT_EQ(s.num_extracted, 2);
  {
    auto db = Database::Open(o.database_path);
    EXPECT_EQ(db->NumImages(), 2u);
    EXPECT_EQ(db->NumKeypointsRows(), 2u);
    EXPECT_EQ(db->NumFeatureRecords(), 2u);
  }
  const auto s2 = Run(o);
  EXPECT_TRUE(s2.Complete());
  EXPECT_EQ(s2.num_already_done, 2);
  EXPECT_EQ(s2.num_extracted, 2);
}

TEST_F(FeatureExtractionTest, BadImagesAreReportedByNameAndLeaveNoRows) {
  std::ofstream((root_ / "images" / "a" / "text.jpg").string()) << "not an image";
  std::ofstream((root_ / "images" / "a" / "empty.png").string());
  const std::string good = ReadFileToString((root_ / "images" / "a" / "img0.png").string());
  WriteFileAtomic((root_ / "images" / "b" / "truncated.png").string(), good.substr(0, good.size() / 2));
  const auto s = Run(o_);
  EXPECT_FALSE(s.Complete());
  EXPECT_EQ(s.num_extracted, 4);
  ASSERT_EQ(s.failures.size(), 3u);
  const std::string log = log_.str();
  for (const char* name : {"text.jpg", "empty.png", "truncated.png"})
    EXPECT_NE(log.find(name), std::string::npos) << name;
  auto db = Database::Open(o_.database_path);
  EXPECT_EQ(db->NumImages(), 4u);
  EXPECT_FALSE(db->ExistsImageWithName("a/text.jpg"));
}

TEST_F(FeatureExtractionTest, RunLevelErrorsLeaveTheDatabaseAsItWas) {
  auto o = o_;
  o.image_path = (root_ / "missing").string();
  try {
    Run(o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("missing"), std::string::npos);
  }
  EXPECT_FALSE(fs::exists(o_.database_path));
  // A broken model file: named, and the database is not even created.
  o = o_;
  o.extraction.model_path = (root_ / "broken.hddnet").string();
  WriteFileAtomic(o.extraction.model_path, ReadFileToString(model_).substr(0, 1000));
  try {
    Run(o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("broken.hddnet"), std::string::npos);
  }
  EXPECT_FALSE(fs::exists(o_.database_path));
  // A file that is not a database is refused and kept byte-identical.
  WriteFileAtomic(o_.database_path, "precious user data");
  EXPECT_THROW(Run(o_), Error);
  EXPECT_EQ(ReadFileToString(o_.database_path), "precious user data");
}

TEST_F(FeatureExtractionTest, MaskedPixelsGetNoKeypoints) {
  fs::create_directories(root_ / "masks" / "a");
  fs::create_directories(root_ / "masks" / "b");
  for (int i = 0; i < 4; ++i) {
    const int w = 128 + 16 * (i % 2);
    cv::Mat m(96, w, CV_8UC1, cv::Scalar(255));
    m(cv::Rect(0, 0, w / 2, 96)).setTo(0);  // left half masked
    cv::imwrite((root_ / "masks" / (i < 2 ? "a" : "b") / ("img" + std::to_string(i) + ".png.png")).string(), m);
  }
  auto o = o_;
  o.reader.mask_path = (root_ / "masks").string();
  EXPECT_TRUE(Run(o).Complete()) << log_.str();
  auto db = Database::Open(o.database_path);
  for (const auto& img : db->ReadAllImages()) {
    const auto cam = db->ReadCamera(img.camera_id);
    const auto kps = db->ReadKeypoints(img.image_id);
    EXPECT_FALSE(kps.empty());
    for (const auto& k : kps) EXPECT_GE(k.x, cam->width / 2.0) << img.name;
  }
}

// An all-black and an all-white image (a lens cap, an overexposed frame) have nothing to
// detect: zero keypoints, a line naming each, and a complete run, not an error.
TEST_F(FeatureExtractionTest, BlankImagesGetZeroKeypointsAndALogLine) {
  cv::imwrite((root_ / "images" / "a" / "black.png").string(),
              cv::Mat(96, 128, CV_8UC1, cv::Scalar(0)));
  cv::imwrite((root_ / "images" / "b" / "white.png").string(),
              cv::Mat(96, 128, CV_8UC1, cv::Scalar(255)));
  const auto s = Run(o_);
  EXPECT_TRUE(s.Complete()) << log_.str();
  EXPECT_EQ(s.num_extracted, 6);
  auto db = Database::Open(o_.database_path);
  for (const char* name : {"a/black.png", "b/white.png"}) {
    const auto img = db->ReadImageWithName(name);
    ASSERT_TRUE(img.has_value()) << name;
    EXPECT_TRUE(db->ReadKeypoints(img->image_id).empty()) << name;
    EXPECT_TRUE(db->ExistsKeypoints(img->image_id)) << name;  // written: resume skips it
    EXPECT_NE(log_.str().find(std::string(name) + ": no keypoints"), std::string::npos)
        << log_.str();
  }
  EXPECT_GT(db->ReadKeypoints(db->ReadImageWithName("a/img0.png")->image_id).size(), 10u);
}

}  // namespace
}  // namespace hddnet
