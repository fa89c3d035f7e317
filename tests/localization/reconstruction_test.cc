#include "localization/reconstruction.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include "image/camera_models.h"
#include "localization/pairs.h"
#include "test_scene.h"
#include "sfm/colmap_runner.h"
#include "testing/colmap.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

std::string TestDir() { return test::TestDir("localization_reconstruction"); }
using test::ErrorText;
using test::WriteText;
using testing::HaveColmap;

Eigen::Matrix3d RandomRotation(std::mt19937* rng) {
  std::normal_distribution<double> n;
  return Eigen::Quaterniond(n(*rng), n(*rng), n(*rng), n(*rng)).normalized().toRotationMatrix();
}

// Two cameras, three images (the third without 2D points), three points; every track
// entry and every 2D point's id agree, as in a model COLMAP writes.
Reconstruction SmallModel() {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-3, 3);
  Reconstruction r;
  r.cameras[1] = ModelCamera{1, kPinhole, 640, 480, {500.25, 501.5, 320.125, 240.0625}};
  r.cameras[7] = ModelCamera{7, kSimpleRadial, 1600, 1067, {1388.36, 800, 533.5, -0.0089}};
  const std::vector<std::string> names = {"db/1045.jpg", "query/day/a.jpg", "empty.png"};
  const std::vector<uint32_t> ids = {3, 5, 9};
  for (int i = 0; i < 3; ++i) {
    ModelImage im;
    im.image_id = ids[i];
    im.name = names[i];
    im.camera_id = i == 1 ? 7 : 1;
    im.pose.R = RandomRotation(&rng);
    im.pose.t = Eigen::Vector3d(u(rng), u(rng), u(rng));
    r.images[im.image_id] = im;
  }
  // Image 3: points 0..3, image 5: points 0..2.
  auto add2d = [&](uint32_t image, double x, double y, point3D_t p) {
    r.images[image].points2D.emplace_back(x, y);
    r.images[image].point3D_ids.push_back(p);
  };
  add2d(3, 10.5, 20.25, 100);
  add2d(3, 30.125, 40.0, kInvalidPoint3DId);
  add2d(3, 1.0 / 3.0, 2.0 / 7.0, 101);
  add2d(3, 600.5, 470.5, 102);
  add2d(5, 12.0, 13.0, 101);
  add2d(5, 14.0, 15.0, kInvalidPoint3DId);
  add2d(5, 16.0, 17.0, 100);
  ModelPoint3D p;
  p.point3D_id = 100;
  p.xyz = Eigen::Vector3d(0.1, -2.0 / 3.0, 5.5);
  p.color = {255, 0, 17};
  p.error = 0.75;
  p.track = {{3, 0}, {5, 2}};
  r.points3D[100] = p;
  p.point3D_id = 101;
  p.xyz = Eigen::Vector3d(M_PI, M_E, -1e-7);
  p.color = {1, 2, 3};
  p.error = 1.0 / 9.0;
  p.track = {{3, 2}, {5, 0}};
  r.points3D[101] = p;
  p.point3D_id = 102;
  p.xyz = Eigen::Vector3d(4, 5, 6);
  p.color = {9, 8, 7};
  p.error = 0;
  p.track = {{3, 3}};
  r.points3D[102] = p;
  return r;
}

// Poses through quaternions agree to rounding; `tol` 0 asks everything else to be exact.
void ExpectSameModel(const Reconstruction& a, const Reconstruction& b, double tol) {
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (const auto& [id, c] : a.cameras) {
    ASSERT_TRUE(b.cameras.count(id)) << "camera " << id;
    const ModelCamera& d = b.cameras.at(id);
    EXPECT_EQ(c.camera_id, d.camera_id);
    EXPECT_EQ(c.model_id, d.model_id);
    EXPECT_EQ(c.width, d.width);
    EXPECT_EQ(c.height, d.height);
    EXPECT_EQ(c.params, d.params) << "camera " << id;
  }
  ASSERT_EQ(a.images.size(), b.images.size());
  for (const auto& [id, im] : a.images) {
    ASSERT_TRUE(b.images.count(id)) << "image " << id;
    const ModelImage& jm = b.images.at(id);
    EXPECT_EQ(im.name, jm.name);
    EXPECT_EQ(im.camera_id, jm.camera_id);
    EXPECT_LT((im.pose.R - jm.pose.R).cwiseAbs().maxCoeff(), 2e-15 + tol) << im.name;
    EXPECT_LT((im.pose.t - jm.pose.t).cwiseAbs().maxCoeff(), 1e-300 + tol) << im.name;
    ASSERT_EQ(im.points2D.size(), jm.points2D.size()) << im.name;
    for (size_t i = 0; i < im.points2D.size(); ++i) {
      EXPECT_LE((im.points2D[i] - jm.points2D[i]).cwiseAbs().maxCoeff(), tol) << im.name << " " << i;
    }
    EXPECT_EQ(im.point3D_ids, jm.point3D_ids) << im.name;
  }
  ASSERT_EQ(a.points3D.size(), b.points3D.size());
  for (const auto& [id, p] : a.points3D) {
    ASSERT_TRUE(b.points3D.count(id)) << "point " << id;
    const ModelPoint3D& q = b.points3D.at(id);
    EXPECT_LE((p.xyz - q.xyz).cwiseAbs().maxCoeff(), tol) << "point " << id;
    EXPECT_EQ(p.color, q.color);
    EXPECT_LE(std::abs(p.error - q.error), tol);
    EXPECT_EQ(p.track, q.track) << "point " << id;
  }
}

// ---------------------------------------------------------------------------------------
// Quaternions

TEST(Quaternion, RoundTripWithNonNegativeW) {
  std::mt19937 rng(1);
  for (int i = 0; i < 200; ++i) {
    const Eigen::Matrix3d R = RandomRotation(&rng);
    const Eigen::Vector4d q = RotationToQuaternion(R);
    EXPECT_GE(q(0), 0);
    EXPECT_NEAR(q.norm(), 1, 1e-15);
    EXPECT_LT((QuaternionToRotation(q) - R).cwiseAbs().maxCoeff(), 1e-14);
    // -q is the same rotation; an unnormalised q is normalised first.
    EXPECT_LT((QuaternionToRotation(-3.5 * q) - R).cwiseAbs().maxCoeff(), 1e-14);
  }
  // (w, x, y, z): 90 degrees about x maps y to z.
  const double h = std::sqrt(0.5);
  const Eigen::Matrix3d Rx = QuaternionToRotation(Eigen::Vector4d(h, h, 0, 0));
  Eigen::Matrix3d expected;
  expected << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  EXPECT_LT((Rx - expected).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_LT((RotationToQuaternion(expected) - Eigen::Vector4d(h, h, 0, 0)).norm(), 1e-15);
  // 180 degrees about z: w = 0; the result is still a valid quaternion of it.
  const Eigen::Matrix3d Rz = Eigen::Vector3d(-1, -1, 1).asDiagonal();
  const Eigen::Vector4d qz = RotationToQuaternion(Rz);
  EXPECT_GE(qz(0), 0);
  EXPECT_LT((QuaternionToRotation(qz) - Rz).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_THROW(QuaternionToRotation(Eigen::Vector4d::Zero()), Error);
}

// ---------------------------------------------------------------------------------------
// NVM

TEST(Nvm, ReadsCamerasWithCentresAndWorldToCameraQuaternions) {
  const std::string dir = TestDir();
  const double h = std::sqrt(0.5);
  std::ostringstream nvm;
  nvm.precision(17);
  nvm << "NVM_V3 FixedK 1000 320 1000 240 0\n"
      << "\n"
      << "3\n"
      // 90 degrees about x, tab-separated.
      << "db/1045.jpg\t1234.5\t" << h << '\t' << h << "\t0\t0\t1\t2\t3\t-0.0125\t0\n"
      // 90 degrees about y, mixed separators, trailing blanks.
      << "query/night/nexus5x/IMG_1.jpg 999  " << h << " 0 " << h << " 0 -4 5.5 6 0.5 0  \r\n"
      // Unnormalised identity.
      << "c.jpg 800 2 0 0 0 0 0 0 0 0\n"
      << "2\n"
      << "1 2 3 255 0 0 2 0 5 1.5 2.5 1 7 3.5 4.5\n"
      << "4 5 6 0 255 0 1 2 9 0 0\n"
      << "\n0\n";
  const std::string path = WriteText(dir + "/model.nvm", nvm.str());
  const std::vector<NvmCamera> cams = ReadNvmCameras(path);
  ASSERT_EQ(cams.size(), 3u);

  EXPECT_EQ(cams[0].name, "db/1045.jpg");
  EXPECT_EQ(cams[0].focal_length, 1234.5);
  EXPECT_EQ(cams[0].radial_distortion, -0.0125);
  EXPECT_EQ(cams[0].center, Eigen::Vector3d(1, 2, 3));
  Eigen::Matrix3d Rx;
  Rx << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  EXPECT_LT((cams[0].pose.R - Rx).cwiseAbs().maxCoeff(), 1e-15);
  // t = -R c = -(1, -3, 2).
  EXPECT_LT((cams[0].pose.t - Eigen::Vector3d(-1, 3, -2)).norm(), 1e-14);
  EXPECT_LT((cams[0].pose.Center() - Eigen::Vector3d(1, 2, 3)).norm(), 1e-14);

  EXPECT_EQ(cams[1].name, "query/night/nexus5x/IMG_1.jpg");
  EXPECT_EQ(cams[1].focal_length, 999);
  EXPECT_EQ(cams[1].radial_distortion, 0.5);
  Eigen::Matrix3d Ry;
  Ry << 0, 0, 1, 0, 1, 0, -1, 0, 0;
  EXPECT_LT((cams[1].pose.R - Ry).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_LT((cams[1].pose.t + Ry * Eigen::Vector3d(-4, 5.5, 6)).norm(), 1e-14);
  EXPECT_LT((cams[1].pose.Center() - Eigen::Vector3d(-4, 5.5, 6)).norm(), 1e-14);

  EXPECT_EQ(cams[2].pose.R, Eigen::Matrix3d::Identity());
  EXPECT_EQ(cams[2].pose.t, Eigen::Vector3d::Zero());
}

TEST(Nvm, MoreCamerasAnnouncedThanListedIsAnError) {
  const std::string dir = TestDir();
  // The file ends after 2 of 3 cameras.
  const std::string a = WriteText(dir + "/a.nvm",
                                  "NVM_V3\n\n3\n"
                                  "a.jpg 1 1 0 0 0 0 0 0 0 0\n"
                                  "b.jpg 1 1 0 0 0 0 0 0 0 0\n");
  std::string e = ErrorText([&] { ReadNvmCameras(a); });
  EXPECT_NE(e.find(a + ":6:"), std::string::npos) << e;
  EXPECT_NE(e.find("2 of the 3"), std::string::npos) << e;
  // The point count (line 6) is taken for the third camera.
  const std::string b = WriteText(dir + "/b.nvm",
                                  "NVM_V3\n\n3\n"
                                  "a.jpg 1 1 0 0 0 0 0 0 0 0\n"
                                  "b.jpg 1 1 0 0 0 0 0 0 0 0\n"
                                  "1\n1 2 3 255 0 0 1 0 5 1.5 2.5\n");
  e = ErrorText([&] { ReadNvmCameras(b); });
  EXPECT_NE(e.find(b + ":6:"), std::string::npos) << e;
  // Zero cameras is a valid (empty) model.
  EXPECT_TRUE(ReadNvmCameras(WriteText(dir + "/c.nvm", "NVM_V3\n0\n0\n")).empty());
}

TEST(Nvm, MalformedFilesAreErrors) {
  const std::string dir = TestDir();
  const std::string bad_number = WriteText(dir + "/n.nvm",
                                           "NVM_V3\n2\n"
                                           "a.jpg 1 1 0 0 0 0 0 0 0 0\n"
                                           "b.jpg 1 1 0 0x 0 0 0 0 0 0\n");
  std::string e = ErrorText([&] { ReadNvmCameras(bad_number); });
  EXPECT_NE(e.find(bad_number + ":4:"), std::string::npos) << e;
  EXPECT_NE(e.find("'0x'"), std::string::npos) << e;

  const std::string few_fields = WriteText(dir + "/f.nvm", "NVM_V3\n1\na.jpg 1 1 0 0 0 0 0 0 0\n");
  e = ErrorText([&] { ReadNvmCameras(few_fields); });
  EXPECT_NE(e.find(few_fields + ":3:"), std::string::npos) << e;

  const std::string bad_count = WriteText(dir + "/c.nvm", "NVM_V3\n\nthree\n");
  e = ErrorText([&] { ReadNvmCameras(bad_count); });
  EXPECT_NE(e.find(bad_count + ":3:"), std::string::npos) << e;

  const std::string zero_q = WriteText(dir + "/z.nvm", "NVM_V3\n1\na.jpg 1 0 0 0 0 0 0 0 0 0\n");
  e = ErrorText([&] { ReadNvmCameras(zero_q); });
  EXPECT_NE(e.find(zero_q + ":3:"), std::string::npos) << e;

  const std::string header = WriteText(dir + "/h.nvm", "NVM_V2\n0\n");
  e = ErrorText([&] { ReadNvmCameras(header); });
  EXPECT_NE(e.find(header + ":1:"), std::string::npos) << e;

  EXPECT_THROW(ReadNvmCameras(dir + "/missing.nvm"), Error);
}

// The points of an NVM model: tracks by image (numbered from 1 in file order) and feature;
// what covisibility pairs are computed from.
TEST(Nvm, ModelWithPointsGivesTracksAndCovisibility) {
  const std::string dir = TestDir();
  const std::string path = WriteText(dir + "/points.nvm",
                                     "NVM_V3\n\n3\n"
                                     "a.jpg 1 1 0 0 0 0 0 0 0 0\n"
                                     "b.jpg 1 1 0 0 0 1 0 0 0 0\n"
                                     "c.jpg 1 1 0 0 0 2 0 0 0 0\n"
                                     "3\n"
                                     "1 2 3 255 0 7 2 0 5 1.5 2.5 1 7 3.5 4.5\n"
                                     "4 5 6 0 255 0 2 0 9 0 0 1 3 1 1\n"
                                     "7 8 9 1 2 3 2 1 4 0 0 2 8 0 0\n"
                                     "\n0\n");
  const Reconstruction m = ReadNvmModel(path);
  ASSERT_EQ(m.images.size(), 3u);
  EXPECT_EQ(m.images.at(2).name, "b.jpg");
  EXPECT_LT((m.images.at(2).pose.Center() - Eigen::Vector3d(1, 0, 0)).norm(), 1e-14);
  ASSERT_EQ(m.points3D.size(), 3u);
  const ModelPoint3D& p = m.points3D.at(1);
  EXPECT_EQ(p.xyz, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(p.color, (std::array<uint8_t, 3>{255, 0, 7}));
  EXPECT_EQ(p.track, (std::vector<std::pair<uint32_t, uint32_t>>{{1, 5}, {2, 7}}));
  EXPECT_EQ(m.points3D.at(3).track, (std::vector<std::pair<uint32_t, uint32_t>>{{2, 4}, {3, 8}}));
  // a-b share 2 points, b-c 1, a-c none: b is the best of both a and c.
  EXPECT_EQ(CovisibilityNamePairs(m, 1), NamePairs({{"a.jpg", "b.jpg"}, {"c.jpg", "b.jpg"}}));
  EXPECT_EQ(CovisibilityNamePairs(m, 5), NamePairs({{"a.jpg", "b.jpg"}, {"b.jpg", "c.jpg"}}));
  // The cameras alone read the same from it.
  EXPECT_EQ(ReadNvmCameras(path).size(), 3u);
  // A file that ends after its cameras has no points.
  EXPECT_TRUE(ReadNvmModel(WriteText(dir + "/nopoints.nvm", "NVM_V3\n1\na.jpg 1 1 0 0 0 0 0 0 0 0\n"))
                  .points3D.empty());
}

TEST(Nvm, MalformedPointsAreErrorsNamingTheLine) {
  const std::string dir = TestDir();
  const std::string cams = "NVM_V3\n2\na.jpg 1 1 0 0 0 0 0 0 0 0\nb.jpg 1 1 0 0 0 0 0 0 0 0\n";
  struct Case {
    const char* points;
    const char* message;
  };
  for (const Case& c : std::vector<Case>{
           {"2\n1 2 3 0 0 0 1 0 5 1 1\n", "1 of the 2 points"},        // count too high
           {"1\n1 2 3 0 0 0 2 0 5 1 1\n", "announces 2 measurements"},  // fields vs count
           {"1\n1 2 3 0 0 0 1 2 5 1 1\n", "names camera 2"},            // camera index
           {"1\n1 2 3 0 300 0 1 0 5 1 1\n", "above 255"},                // colour
           {"1\n1 2 x 0 0 0 1 0 5 1 1\n", "'x'"},                        // number
           {"1 2\n", "point count alone"}}) {
    const std::string path = WriteText(dir + "/bad.nvm", cams + c.points);
    const std::string e = ErrorText([&] { ReadNvmModel(path); });
    EXPECT_NE(e.find(path + ":"), std::string::npos) << e;
    EXPECT_NE(e.find(c.message), std::string::npos) << c.points << " -> " << e;
    // The cameras alone do not read the points.
    EXPECT_EQ(ReadNvmCameras(path).size(), 2u);
  }
}

// ---------------------------------------------------------------------------------------
// Intrinsics lists

TEST(IntrinsicsList, RoundTrip) {
  const std::string dir = TestDir();
  const std::vector<ImageIntrinsics> list = {
      {"query/day/milestone/2010-10-30_17-47-25_73.jpg", kSimpleRadial, 1600, 1067,
       {1388.36, 800, 533.5, -0.0089}},
      {"db/1.jpg", kPinhole, 640, 480, {1.0 / 3.0, 500.1, 320, 240}},
      {"c.jpg", kOpenCV, 100, 200, {1, 2, 3, 4, 1e-7, -2e-8, 3e-300, M_PI}},
  };
  const std::string path = dir + "/intrinsics.txt";
  WriteIntrinsicsList(path, list);
  const std::vector<ImageIntrinsics> back = ReadIntrinsicsList(path);
  ASSERT_EQ(back.size(), list.size());
  for (size_t i = 0; i < list.size(); ++i) {
    EXPECT_EQ(back[i].name, list[i].name);
    EXPECT_EQ(back[i].model_id, list[i].model_id);
    EXPECT_EQ(back[i].width, list[i].width);
    EXPECT_EQ(back[i].height, list[i].height);
    EXPECT_EQ(back[i].params, list[i].params);  // 17 digits: exact
  }
  // Aachen's layout, with comments, blank lines and tabs.
  const std::string aachen = WriteText(
      dir + "/aachen.txt",
      "# name model w h params\n\n"
      "query/day/milestone/2010-10-30_17-47-25_73.jpg SIMPLE_RADIAL 1600 1067 1388.36 800 "
      "533.5 -0.0089\n"
      "query/night/nexus5x/IMG_20161227_173326.jpg\tSIMPLE_RADIAL\t1600\t1200\t1469.2\t800\t600\t"
      "-0.0353\r\n");
  const std::vector<ImageIntrinsics> a = ReadIntrinsicsList(aachen);
  ASSERT_EQ(a.size(), 2u);
  EXPECT_EQ(a[1].name, "query/night/nexus5x/IMG_20161227_173326.jpg");
  EXPECT_EQ(a[1].model_id, kSimpleRadial);
  EXPECT_EQ(a[1].height, 1200u);
  EXPECT_EQ(a[1].params, (std::vector<double>{1469.2, 800, 600, -0.0353}));
  // Names with whitespace cannot be written.
  EXPECT_THROW(WriteIntrinsicsList(dir + "/x.txt", {{"a b.jpg", kPinhole, 1, 1, {1, 1, 0, 0}}}),
               Error);
}

TEST(IntrinsicsList, BadLinesAreErrors) {
  const std::string dir = TestDir();
  const std::string count = WriteText(dir + "/count.txt",
                                      "# header\n"
                                      "a.jpg SIMPLE_RADIAL 10 10 1 5 5 0\n"
                                      "b.jpg SIMPLE_RADIAL 10 10 1 5 5\n");
  std::string e = ErrorText([&] { ReadIntrinsicsList(count); });
  EXPECT_NE(e.find(count + ":3:"), std::string::npos) << e;
  EXPECT_NE(e.find("expects 4"), std::string::npos) << e;

  const std::string model = WriteText(dir + "/model.txt", "a.jpg FISHEYE_THING 10 10 1 5 5\n");
  e = ErrorText([&] { ReadIntrinsicsList(model); });
  EXPECT_NE(e.find(model + ":1:"), std::string::npos) << e;
  EXPECT_NE(e.find("FISHEYE_THING"), std::string::npos) << e;

  const std::string repeated = WriteText(dir + "/repeated.txt",
                                         "a.jpg SIMPLE_PINHOLE 10 10 1 5 5\n\n"
                                         "a.jpg SIMPLE_PINHOLE 10 10 2 5 5\n");
  e = ErrorText([&] { ReadIntrinsicsList(repeated); });
  EXPECT_NE(e.find(repeated + ":3:"), std::string::npos) << e;
  EXPECT_NE(e.find("line 1"), std::string::npos) << e;

  for (const char* bad : {"a.jpg SIMPLE_PINHOLE 0 10 1 5 5\n", "a.jpg SIMPLE_PINHOLE -4 10 1 5 5\n",
                          "a.jpg SIMPLE_PINHOLE 10.5 10 1 5 5\n", "a.jpg SIMPLE_PINHOLE 10 10 1 5 x\n",
                          "a.jpg SIMPLE_PINHOLE\n"}) {
    const std::string p = WriteText(dir + "/bad.txt", std::string("#\n") + bad);
    e = ErrorText([&] { ReadIntrinsicsList(p); });
    EXPECT_NE(e.find(p + ":2:"), std::string::npos) << bad << " -> " << e;
  }
}

// ---------------------------------------------------------------------------------------
// Pose files

TEST(PoseFile, RoundTripIsExact) {
  const std::string dir = TestDir();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-100, 100);
  PoseList poses;
  for (int i = 0; i < 50; ++i) {
    CameraPose p;
    p.R = RandomRotation(&rng);
    p.t = Eigen::Vector3d(u(rng), u(rng), u(rng)) / 3.0;
    // Reverse-sorted names: the order must be kept, not sorted.
    poses.emplace_back("query/day/" + std::to_string(100 - i) + ".jpg", p);
  }
  const std::string path = dir + "/poses.txt";
  WritePoseFile(path, poses);
  const PoseList back = ReadPoseFile(path);
  ASSERT_EQ(back.size(), poses.size());
  for (size_t i = 0; i < poses.size(); ++i) {
    EXPECT_EQ(back[i].first, poses[i].first);
    EXPECT_LT((back[i].second.R - poses[i].second.R).cwiseAbs().maxCoeff(), 2e-15);
    EXPECT_EQ(back[i].second.t, poses[i].second.t);
  }
  // Written again from what was read (R -> q -> R moves the last bits, so the text may
  // differ in its 17th digit), the poses do not drift.
  WritePoseFile(dir + "/again.txt", back);
  const PoseList again = ReadPoseFile(dir + "/again.txt");
  for (size_t i = 0; i < poses.size(); ++i) {
    EXPECT_LT((again[i].second.R - poses[i].second.R).cwiseAbs().maxCoeff(), 2e-15);
    EXPECT_EQ(again[i].second.t, poses[i].second.t);
  }
  // One line per pose, `name qw qx qy qz tx ty tz`, qw >= 0.
  std::istringstream first(ReadFileToString(path));
  std::string name;
  double qw;
  first >> name >> qw;
  EXPECT_EQ(name, poses[0].first);
  EXPECT_GE(qw, 0);
}

TEST(PoseFile, BadLinesAreErrors) {
  const std::string dir = TestDir();
  // Normalised on read, tabs accepted, comments and blank lines skipped.
  const std::string ok = WriteText(dir + "/ok.txt", "# poses\n\na.jpg\t1.000001 0 0 0\t1 2 3\n");
  const PoseList p = ReadPoseFile(ok);
  ASSERT_EQ(p.size(), 1u);
  EXPECT_LT((p[0].second.R - Eigen::Matrix3d::Identity()).norm(), 1e-15);
  EXPECT_EQ(p[0].second.t, Eigen::Vector3d(1, 2, 3));

  for (const char* bad : {"b.jpg 1 0 0 0 1 2\n", "b.jpg 1 0 0 0 1 2 3 4\n", "b.jpg 0 0 0 0 1 2 3\n",
                          "b.jpg 2 0 0 0 1 2 3\n", "b.jpg 1 0 0 0 1 2 three\n",
                          "b.jpg 1 0 nan 0 1 2 3\n", "a.jpg 1 0 0 0 1 2 3\n"}) {
    const std::string path =
        WriteText(dir + "/bad.txt", std::string("a.jpg 1 0 0 0 0 0 0\n\n") + bad);
    const std::string e = ErrorText([&] { ReadPoseFile(path); });
    EXPECT_NE(e.find(path + ":3:"), std::string::npos) << bad << " -> " << e;
  }
  CameraPose id;
  EXPECT_THROW(WritePoseFile(dir + "/w.txt", {{"a b.jpg", id}}), Error);
  EXPECT_THROW(WritePoseFile(dir + "/w.txt", {{"a.jpg", id}, {"a.jpg", id}}), Error);
  EXPECT_FALSE(fs::exists(dir + "/w.txt"));
}

// ---------------------------------------------------------------------------------------
// COLMAP text models

TEST(ColmapTextModel, RoundTrip) {
  const std::string dir = TestDir();
  const Reconstruction model = SmallModel();
  ASSERT_NO_THROW(model.CheckConsistency("SmallModel"));
  WriteColmapTextModel(model, dir + "/model");
  const Reconstruction back = ReadColmapTextModel(dir + "/model");
  ExpectSameModel(model, back, 0);

  // COLMAP's header comments, and the empty points line of the image without points.
  const std::string images = ReadFileToString(dir + "/model/images.txt");
  EXPECT_EQ(images.rfind("# Image list with two lines of data per image:\n", 0), 0u);
  EXPECT_NE(images.find("# Number of images: 3"), std::string::npos);
  EXPECT_NE(images.find(" 1 empty.png\n\n"), std::string::npos) << images;
  EXPECT_NE(images.find(" -1 "), std::string::npos);
  EXPECT_NE(ReadFileToString(dir + "/model/cameras.txt").find("# Number of cameras: 2\n"),
            std::string::npos);
  EXPECT_NE(ReadFileToString(dir + "/model/cameras.txt").find("\n7 SIMPLE_RADIAL 1600 1067 "),
            std::string::npos);
  EXPECT_NE(ReadFileToString(dir + "/model/points3D.txt").find("# Number of points: 3"),
            std::string::npos);

  ASSERT_NE(back.FindImageWithName("query/day/a.jpg"), nullptr);
  EXPECT_EQ(back.FindImageWithName("query/day/a.jpg")->image_id, 5u);
  EXPECT_EQ(back.FindImageWithName("nope.jpg"), nullptr);

  // An empty model round-trips too.
  WriteColmapTextModel(Reconstruction(), dir + "/empty");
  const Reconstruction none = ReadColmapTextModel(dir + "/empty");
  EXPECT_TRUE(none.cameras.empty() && none.images.empty() && none.points3D.empty());
}

TEST(ColmapTextModel, ReadsColmapsOwnLayout) {
  const std::string dir = TestDir();
  // As `colmap model_converter --output_type TXT` writes it (COLMAP 3.8), CRLF in one line,
  // image 2 has no points; no points3D.txt would mean no points, here it lists two.
  WriteText(dir + "/cameras.txt",
            "# Camera list with one line of data per camera:\n"
            "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
            "# Number of cameras: 2\n"
            "2 SIMPLE_RADIAL 1600 1200 1469.2 800 600 -0.0353\r\n"
            "1 PINHOLE 640 480 500 500 320 240\n");
  WriteText(dir + "/images.txt",
            "# Image list with two lines of data per image:\n"
            "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
            "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
            "# Number of images: 3, mean observations per image: 1\n"
            "1 0.70710678118654757 0.70710678118654757 0 0 1 2 3 1 db/1.jpg\n"
            "100.5 200.5 7 10 20 -1 30.25 40.75 8\n"
            "2 1 0 0 0 0 0 0 2 db/2.jpg\n"
            "\n"
            "3 1 0 0 0 -1 -2 -3 1 db/3.jpg\n"
            "5 6 8\n");
  WriteText(dir + "/points3D.txt",
            "# 3D point list with one line of data per point:\n"
            "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
            "# Number of points: 2, mean track length: 1.5\n"
            "7 1.5 -2.5 10 255 128 0 0.53 1 0\n"
            "8 0 0 1 1 2 3 1.25 1 2 3 0\n");
  const Reconstruction r = ReadColmapTextModel(dir);
  ASSERT_EQ(r.cameras.size(), 2u);
  EXPECT_EQ(r.cameras.at(2).model_id, kSimpleRadial);
  EXPECT_EQ(r.cameras.at(2).params, (std::vector<double>{1469.2, 800, 600, -0.0353}));
  EXPECT_EQ(r.cameras.at(1).width, 640u);
  ASSERT_EQ(r.images.size(), 3u);
  const ModelImage& a = r.images.at(1);
  EXPECT_EQ(a.name, "db/1.jpg");
  EXPECT_EQ(a.camera_id, 1u);
  Eigen::Matrix3d Rx;
  Rx << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  EXPECT_LT((a.pose.R - Rx).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_EQ(a.pose.t, Eigen::Vector3d(1, 2, 3));
  ASSERT_EQ(a.points2D.size(), 3u);
  EXPECT_EQ(a.points2D[2], Eigen::Vector2d(30.25, 40.75));
  EXPECT_EQ(a.point3D_ids, (std::vector<point3D_t>{7, kInvalidPoint3DId, 8}));
  EXPECT_TRUE(r.images.at(2).points2D.empty());
  EXPECT_TRUE(r.images.at(2).point3D_ids.empty());
  EXPECT_EQ(r.images.at(3).point3D_ids, (std::vector<point3D_t>{8}));
  ASSERT_EQ(r.points3D.size(), 2u);
  EXPECT_EQ(r.points3D.at(7).color, (std::array<uint8_t, 3>{255, 128, 0}));
  EXPECT_EQ(r.points3D.at(7).error, 0.53);
  EXPECT_EQ(r.points3D.at(8).track,
            (std::vector<std::pair<uint32_t, uint32_t>>{{1, 2}, {3, 0}}));

  // Without points3D.txt and 2D points, a cameras-only model.
  const std::string cams_only = dir + "/cams_only";
  WriteText(cams_only + "/cameras.txt", "1 PINHOLE 640 480 500 500 320 240\n");
  WriteText(cams_only + "/images.txt", "1 1 0 0 0 0 0 0 1 a.jpg\n\n2 1 0 0 0 0 0 1 1 b.jpg\n");
  const Reconstruction c = ReadColmapTextModel(cams_only);
  EXPECT_EQ(c.images.size(), 2u);
  EXPECT_TRUE(c.points3D.empty());
}

TEST(ColmapTextModel, InconsistenciesAreErrors) {
  const std::string dir = TestDir();
  const std::string cams = "1 PINHOLE 640 480 500 500 320 240\n";
  const std::string pts = "7 1 2 3 0 0 0 0.5 1 0\n";
  // `images`, `points` written into a fresh folder; the Error's message.
  int n = 0;
  auto read = [&](const std::string& cameras, const std::string& images,
                  const std::string& points) {
    const std::string d = dir + "/m" + std::to_string(n++);
    WriteText(d + "/cameras.txt", cameras);
    WriteText(d + "/images.txt", images);
    WriteText(d + "/points3D.txt", points);
    return std::make_pair(d, ErrorText([&] { ReadColmapTextModel(d); }));
  };
  // Consistent: no error.
  EXPECT_EQ(read(cams, "# c\n1 1 0 0 0 0 0 0 1 a.jpg\n1 2 7\n", pts).second, "");

  auto [d1, e1] = read(cams, "1 1 0 0 0 0 0 0 2 a.jpg\n1 2 7\n", pts);  // camera 2 missing
  EXPECT_NE(e1.find(d1), std::string::npos) << e1;
  EXPECT_NE(e1.find("camera 2"), std::string::npos) << e1;

  // 2D point 1 names 3D point 9 (line 4 of images.txt).
  auto [d2, e2] = read(cams, "# c\n# d\n1 1 0 0 0 0 0 0 1 a.jpg\n1 2 7 3 4 9\n", pts);
  EXPECT_NE(e2.find(d2 + "/images.txt:4:"), std::string::npos) << e2;
  EXPECT_NE(e2.find("9"), std::string::npos) << e2;

  // A track names image 3, or a 2D point past the image's.
  auto [d3, e3] = read(cams, "1 1 0 0 0 0 0 0 1 a.jpg\n1 2 7\n", "7 1 2 3 0 0 0 0.5 3 0\n");
  EXPECT_NE(e3.find(d3), std::string::npos) << e3;
  EXPECT_NE(e3.find("image 3"), std::string::npos) << e3;
  auto [d4, e4] = read(cams, "1 1 0 0 0 0 0 0 1 a.jpg\n1 2 7\n", "7 1 2 3 0 0 0 0.5 1 1\n");
  EXPECT_NE(e4.find(d4), std::string::npos) << e4;

  // Duplicate image ids and names name both lines.
  auto [d5, e5] = read(cams, "1 1 0 0 0 0 0 0 1 a.jpg\n\n1 1 0 0 0 0 0 0 1 b.jpg\n\n", "");
  EXPECT_NE(e5.find(d5 + "/images.txt:3:"), std::string::npos) << e5;
  EXPECT_NE(e5.find("line 1"), std::string::npos) << e5;
  auto [d6, e6] = read(cams, "1 1 0 0 0 0 0 0 1 a.jpg\n\n2 1 0 0 0 0 0 0 1 a.jpg\n\n", "");
  EXPECT_NE(e6.find(d6 + "/images.txt:3:"), std::string::npos) << e6;
  EXPECT_NE(e6.find("a.jpg"), std::string::npos) << e6;

  // Malformed lines name file and line.
  auto [d7, e7] = read("# c\n1 PINHOLE 640 480 500 500 320\n", "", "");
  EXPECT_NE(e7.find(d7 + "/cameras.txt:2:"), std::string::npos) << e7;
  EXPECT_NE(e7.find("expects 4"), std::string::npos) << e7;
  auto [d8, e8] = read(cams, "1 1 0 0 0 0 0 0 1 a.jpg\n1 2\n", "");
  EXPECT_NE(e8.find(d8 + "/images.txt:2:"), std::string::npos) << e8;
  auto [d9, e9] = read(cams, "1 0 0 0 0 0 0 0 1 a.jpg\n\n", "");  // zero quaternion
  EXPECT_NE(e9.find(d9 + "/images.txt:1:"), std::string::npos) << e9;
  auto [d10, e10] = read(cams, "1 1 0 0 0 0 0 0 1 a b.jpg\n\n", "");  // a name with a space
  EXPECT_NE(e10.find(d10 + "/images.txt:1:"), std::string::npos) << e10;
  auto [d11, e11] = read(cams, "", "7 1 2 3 256 0 0 0.5\n");  // colour out of range
  EXPECT_NE(e11.find(d11 + "/points3D.txt:1:"), std::string::npos) << e11;
  auto [d12, e12] = read(cams + cams, "", "");  // duplicate camera id
  EXPECT_NE(e12.find(d12 + "/cameras.txt:2:"), std::string::npos) << e12;

  // CheckConsistency directly, and WriteColmapTextModel's checks.
  Reconstruction r = SmallModel();
  r.images.at(3).point3D_ids[0] = 555;
  std::string e = ErrorText([&] { r.CheckConsistency("my model"); });
  EXPECT_NE(e.find("my model"), std::string::npos) << e;
  EXPECT_NE(e.find("555"), std::string::npos) << e;
  EXPECT_THROW(WriteColmapTextModel(r, dir + "/w"), Error);
  r = SmallModel();
  r.images.at(5).camera_id = 2;
  EXPECT_THROW(r.CheckConsistency("x"), Error);
  r = SmallModel();
  r.points3D.at(102).track.emplace_back(9, 0);  // image 9 has no 2D points
  EXPECT_THROW(r.CheckConsistency("x"), Error);
  r = SmallModel();
  r.images.at(9).name = "with space.jpg";
  e = ErrorText([&] { WriteColmapTextModel(r, dir + "/w"); });
  EXPECT_NE(e.find("with space.jpg"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(dir + "/w/images.txt"));
}

// ---------------------------------------------------------------------------------------
// ReadColmapModel

TEST(ColmapModel, ReadsATextFolderAndRefusesAnEmptyOne) {
  const std::string dir = TestDir();
  WriteColmapTextModel(SmallModel(), dir + "/text");
  ExpectSameModel(SmallModel(), ReadColmapModel(dir + "/text"), 0);
  fs::create_directories(dir + "/empty");
  const std::string e = ErrorText([&] { ReadColmapModel(dir + "/empty"); });
  EXPECT_NE(e.find(dir + "/empty"), std::string::npos) << e;
  EXPECT_NE(e.find("cameras.bin"), std::string::npos) << e;
  EXPECT_NE(e.find("cameras.txt"), std::string::npos) << e;
  EXPECT_THROW(ReadColmapModel(dir + "/missing"), Error);
}

TEST(ColmapModel, PosesAreTheImagesPosesByName) {
  const Reconstruction model = SmallModel();
  const std::string dir = TestDir();
  WriteColmapTextModel(model, dir + "/text");
  for (const NamedPoses& poses : {PosesOf(model), ReadModelPoses(dir + "/text")}) {
    ASSERT_EQ(poses.size(), model.images.size());
    for (const auto& [id, image] : model.images) {
      ASSERT_EQ(poses.count(image.name), 1u) << image.name;
      EXPECT_TRUE(poses.at(image.name).R.isApprox(image.pose.R, 1e-12)) << image.name;
      EXPECT_TRUE(poses.at(image.name).t.isApprox(image.pose.t, 1e-12)) << image.name;
    }
  }
}

// A binary model as COLMAP itself writes it (model_converter --output_type BIN), read
// natively; then the same files truncated or with trailing bytes.
TEST(ColmapModel, ReadsABinaryModelWrittenByColmap) {
  if (!HaveColmap()) GTEST_SKIP() << "colmap not found (COLMAP_EXECUTABLE is empty or missing)";
  const std::string dir = TestDir();
  const Reconstruction model = SmallModel();
  WriteColmapTextModel(model, dir + "/text");
  fs::create_directories(dir + "/bin");
  RunColmap(COLMAP_EXECUTABLE,
            {"model_converter", "--input_path", dir + "/text", "--output_path", dir + "/bin",
             "--output_type", "BIN"},
            dir + "/to_bin.log");
  ASSERT_TRUE(fs::exists(dir + "/bin/images.bin"));
  ASSERT_FALSE(fs::exists(dir + "/bin/images.txt"));
  // COLMAP normalises the quaternions it reads: poses agree to rounding, the rest exactly.
  ExpectSameModel(model, ReadColmapModel(dir + "/bin"), 1e-14);

  for (const std::string file : {"cameras.bin", "images.bin", "points3D.bin"}) {
    const std::string bytes = ReadFileToString(dir + "/bin/" + file);
    fs::remove_all(dir + "/bad");
    fs::copy(dir + "/bin", dir + "/bad");
    WriteFileAtomic(dir + "/bad/" + file, bytes.substr(0, bytes.size() - 5));
    std::string e = ErrorText([&] { ReadColmapModel(dir + "/bad"); });
    EXPECT_NE(e.find(dir + "/bad/" + file), std::string::npos) << e;
    EXPECT_NE(e.find("truncated"), std::string::npos) << e;
    WriteFileAtomic(dir + "/bad/" + file, bytes + "x");
    e = ErrorText([&] { ReadColmapModel(dir + "/bad"); });
    EXPECT_NE(e.find("bytes after the last record"), std::string::npos) << file << ": " << e;
    // A count far beyond the file: refused before any allocation.
    std::string huge = bytes;
    huge.replace(0, 8, std::string("\xff\xff\xff\xff\xff\xff\x00\x00", 8));
    WriteFileAtomic(dir + "/bad/" + file, huge);
    e = ErrorText([&] { ReadColmapModel(dir + "/bad"); });
    EXPECT_NE(e.find("announced"), std::string::npos) << file << ": " << e;
  }
}

}  // namespace
}  // namespace hddnet
