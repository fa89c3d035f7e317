#include "geometry/nerf_transforms.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>

#include "testing/test_dir.h"
#include "util/error.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

fs::path TestDir(const std::string& name) { return testing::FreshTestDir("geometry/" + name); }

void WriteMatrix(std::ostream& f, const Eigen::Matrix4d& m) {
  f << "[";
  for (int r = 0; r < 4; ++r) {
    f << (r ? ", [" : "[");
    for (int c = 0; c < 4; ++c) f << (c ? ", " : "") << m(r, c);
    f << "]";
  }
  f << "]";
}

// The OpenGL-to-COLMAP axis flip, written out by hand rather than by the reader's own
// inverse: a camera at (0, 0, 5) in OpenGL's convention with the identity rotation looks
// down -z at the origin with +y up. In COLMAP's convention the origin must then be in front
// of it (positive depth) at the principal point, and a point above the origin (world +y)
// must project above the principal point (smaller v).
TEST(NerfTransforms, FlipsOpenGlAxesToColmap) {
  const fs::path dir = TestDir("nerf_axes");
  {
    std::ofstream f(dir / "transforms.json");
    f << R"({"fl_x": 1000, "fl_y": 1010, "cx": 320.5, "cy": 240.25, "w": 640, "h": 480,
  "frames": [{"file_path": "./images/0001.jpg",
              "transform_matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 5], [0, 0, 0, 1]]}]})";
  }
  const std::vector<NerfCamera> cams = ReadNerfTransforms((dir / "transforms.json").string());
  ASSERT_EQ(cams.size(), 1u);
  const NerfCamera& c = cams[0];
  EXPECT_EQ(c.name, "0001.jpg");
  EXPECT_EQ(c.width, 640);
  EXPECT_EQ(c.height, 480);
  EXPECT_LT((c.pose.Center() - Eigen::Vector3d(0, 0, 5)).norm(), 1e-12);
  const auto project = [&](const Eigen::Vector3d& X) {
    const Eigen::Vector3d x = c.K * (c.pose.R * X + c.pose.t);
    return Eigen::Vector3d(x(0) / x(2), x(1) / x(2), (c.pose.R * X + c.pose.t)(2));
  };
  const Eigen::Vector3d origin = project(Eigen::Vector3d::Zero());
  EXPECT_NEAR(origin(2), 5, 1e-12) << "the origin is in front of the camera";
  EXPECT_NEAR(origin(0), 320.5, 1e-9);
  EXPECT_NEAR(origin(1), 240.25, 1e-9);
  const Eigen::Vector3d up = project(Eigen::Vector3d(0, 1, 0));
  EXPECT_NEAR(up(1), 240.25 - 1010 * 1.0 / 5, 1e-9) << "world up is image up";
  const Eigen::Vector3d right = project(Eigen::Vector3d(1, 0, 0));
  EXPECT_NEAR(right(0), 320.5 + 1000 * 1.0 / 5, 1e-9) << "world right is image right";
}

// Round trip through NerfTransformMatrix; per-frame intrinsics override the file's;
// camera_angle_x gives the focal length; the format is found by ReadGroundTruthPoses.
TEST(NerfTransforms, ReadsPosesAndIntrinsics) {
  const fs::path dir = TestDir("nerf_round_trip");
  CameraPose a, b;
  a.R = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  a.t = Eigen::Vector3d(0.5, -1, 2);
  b.R = Eigen::AngleAxisd(-1.2, Eigen::Vector3d(0, 1, 0.2).normalized()).toRotationMatrix();
  b.t = Eigen::Vector3d(-3, 0.25, 1);
  {
    std::ofstream f(dir / "transforms.json");
    f.precision(17);
    f << R"({"camera_angle_x": 0.8, "w": 800, "h": 600, "k1": 0.01, "frames": [)";
    f << R"({"file_path": "images/a.png", "transform_matrix": )";
    WriteMatrix(f, NerfTransformMatrix(a));
    f << R"(}, {"file_path": "images/b", "fl_x": 700, "cx": 390, "transform_matrix": )";
    WriteMatrix(f, NerfTransformMatrix(b));
    f << "}]}";
  }
  const std::string path = (dir / "transforms.json").string();
  const std::vector<NerfCamera> cams = ReadNerfTransforms(path);
  ASSERT_EQ(cams.size(), 2u);
  EXPECT_EQ(cams[0].name, "a.png");
  EXPECT_EQ(cams[1].name, "b");  // no extension in the file: none added
  EXPECT_LT((cams[0].pose.R - a.R).norm(), 1e-12);
  EXPECT_LT((cams[0].pose.t - a.t).norm(), 1e-12);
  EXPECT_LT((cams[1].pose.R - b.R).norm(), 1e-12);
  EXPECT_LT((cams[1].pose.t - b.t).norm(), 1e-12);
  EXPECT_NEAR(cams[0].K(0, 0), 400 / std::tan(0.4), 1e-9);  // 0.5 w / tan(angle / 2)
  EXPECT_NEAR(cams[0].K(1, 1), cams[0].K(0, 0), 1e-12);
  EXPECT_NEAR(cams[0].K(0, 2), 400, 1e-12);  // the image centre by default
  EXPECT_NEAR(cams[0].K(1, 2), 300, 1e-12);
  EXPECT_EQ(cams[1].K(0, 0), 700);  // the frame's own
  EXPECT_EQ(cams[1].K(0, 2), 390);
  EXPECT_EQ(cams[1].k1, 0.01);  // the file's
  EXPECT_EQ(DetectGroundTruthFormat(path), GroundTruthFormat::kNerfTransforms);
  const NamedPoses poses = ReadGroundTruthPoses(path);
  ASSERT_EQ(poses.size(), 2u);
  EXPECT_LT((poses.at("a.png").Center() - a.Center()).norm(), 1e-12);
}

TEST(NerfTransforms, BadFilesNameTheFileAndFrame) {
  const fs::path dir = TestDir("nerf_bad");
  const std::string ok_matrix = "[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"not_json.json", "{\"frames\": ["},
      {"no_frames.json", "{\"fl_x\": 100}"},
      {"no_path.json", "{\"fl_x\": 100, \"frames\": [{\"transform_matrix\": " + ok_matrix + "}]}"},
      {"short.json", "{\"fl_x\": 100, \"frames\": [{\"file_path\": \"a.png\", \"transform_matrix\": "
                     "[[1,0,0,0],[0,1,0,0],[0,0,1,0]]}]}"},
      {"scaled.json", "{\"fl_x\": 100, \"frames\": [{\"file_path\": \"a.png\", \"transform_matrix\": "
                      "[[2,0,0,0],[0,2,0,0],[0,0,2,0],[0,0,0,1]]}]}"},
      {"no_focal.json", "{\"frames\": [{\"file_path\": \"a.png\", \"transform_matrix\": " +
                            ok_matrix + "}]}"},
      {"repeated.json", "{\"fl_x\": 100, \"frames\": [{\"file_path\": \"x/a.png\", \"transform_matrix\": " +
                            ok_matrix + "}, {\"file_path\": \"y/a.png\", \"transform_matrix\": " +
                            ok_matrix + "}]}"},
  };
  for (const auto& [name, text] : cases) {
    SCOPED_TRACE(name);
    std::ofstream(dir / name) << text;
    const std::string path = (dir / name).string();
    try {
      ReadNerfTransforms(path);
      ADD_FAILURE() << name << " was accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace hddnet
