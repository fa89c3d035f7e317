#include "geometry/alignment.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>
#include <random>

#include "util/error.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

Eigen::Matrix3d RandomRotation(std::mt19937* rng) {
  std::normal_distribution<double> n;
  return Eigen::Quaterniond(n(*rng), n(*rng), n(*rng), n(*rng)).normalized().toRotationMatrix();
}

TEST(Alignment, RecoversASimilarity) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-5, 5);
  Eigen::Matrix3Xd src(3, 10);
  for (int i = 0; i < 10; ++i) src.col(i) = Eigen::Vector3d(u(rng), u(rng), u(rng));
  const Eigen::Matrix3d R = RandomRotation(&rng);
  const Eigen::Vector3d t(1, -2, 3);
  const Eigen::Matrix3Xd dst = ((2.5 * R * src).colwise() + t);
  const Similarity3 s = EstimateSimilarity(src, dst);
  EXPECT_NEAR(s.scale, 2.5, 1e-9);
  EXPECT_LT((s.R - R).norm(), 1e-9);
  EXPECT_LT((s.t - t).norm(), 1e-9);
  // Collinear or too few points are refused.
  Eigen::Matrix3Xd line(3, 4);
  for (int i = 0; i < 4; ++i) line.col(i) = Eigen::Vector3d(i, 2 * i, 0);
  EXPECT_THROW(EstimateSimilarity(line, line), Error);
  EXPECT_THROW(EstimateSimilarity(src.leftCols(2), dst.leftCols(2)), Error);
}

// A reconstruction is the truth in another frame (scale, rotation, translation): zero
// error. Perturbing one camera by a known rotation shows up in its rotation error.
TEST(Alignment, PoseErrorsAreFrameInvariant) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-3, 3);
  NamedPoses gt, est;
  const Eigen::Matrix3d Ra = RandomRotation(&rng);
  const Eigen::Vector3d ta(4, 5, -6);
  const double sa = 0.3;
  for (int i = 0; i < 7; ++i) {
    CameraPose p;
    p.R = RandomRotation(&rng);
    p.t = Eigen::Vector3d(u(rng), u(rng), u(rng));
    gt["img" + std::to_string(i)] = p;
    // X_est = sa Ra X_gt + ta: the same camera in that frame.
    CameraPose q;
    q.R = p.R * Ra.transpose();
    q.t = sa * p.t - q.R * ta;
    est["img" + std::to_string(i)] = q;
  }
  est["not_in_gt"] = CameraPose();
  PoseErrors e = ComputePoseErrors(est, gt);
  EXPECT_EQ(e.num_compared, 7);
  EXPECT_EQ(e.num_ground_truth, 7);
  EXPECT_LT(e.median_position_error, 1e-9);
  EXPECT_LT(e.median_rotation_error_deg, 1e-6);
  EXPECT_GT(e.scene_size, 1);
  // Rotate camera 3 about its own centre by 2 degrees.
  CameraPose& q = est["img3"];
  const Eigen::Vector3d c = q.Center();
  q.R = Eigen::AngleAxisd(2 * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix() * q.R;
  q.t = -q.R * c;
  e = ComputePoseErrors(est, gt);
  // The alignment's rotation is the mean over the 7 cameras: it moves by 2/7 degree, so
  // camera 3 is off by 2 * 6/7 and the others by 2/7.
  EXPECT_NEAR(e.rotation_errors_deg.at("img3"), 2.0 * 6 / 7, 1e-3);
  EXPECT_NEAR(e.rotation_errors_deg.at("img0"), 2.0 / 7, 1e-3);
  EXPECT_NEAR(e.median_rotation_error_deg, 2.0 / 7, 1e-3);
  EXPECT_NEAR(e.max_rotation_error_deg, 2.0 * 6 / 7, 1e-3);
  // The JSON names each image with its errors (camera 3 carries the large rotation).
  const std::string json = PoseErrorsToJson(e);
  const size_t img3 = json.find("\"img3\": {\"position_error\": ");
  ASSERT_NE(img3, std::string::npos) << json;
  EXPECT_NEAR(std::stod(json.substr(json.find("\"rotation_error_deg\": ", img3) + 22)),
              2.0 * 6 / 7, 1e-3)
      << json;
  EXPECT_EQ(json.find("not_in_gt"), std::string::npos) << json;
  // Fewer than 3 common images.
  NamedPoses two{{"img0", est["img0"]}, {"img1", est["img1"]}};
  EXPECT_THROW(ComputePoseErrors(two, gt), Error);
}

// Ground truth of an image turned by 180 degrees in its plane (Middlebury's gantry views,
// templeRing's 32-47 in ../shared) is matched turned and named; any other rotation of a
// camera about its axis, even 150 degrees, stays an error.
TEST(Alignment, GroundTruthTurnedInImagePlaneIsMatchedAndNamed) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-3, 3);
  NamedPoses gt, est;
  const Eigen::Matrix3d Ra = RandomRotation(&rng);
  const Eigen::Vector3d ta(1, -2, 0.5);
  const double sa = 2.0;
  for (int i = 0; i < 9; ++i) {
    CameraPose p;
    p.R = RandomRotation(&rng);
    p.t = Eigen::Vector3d(u(rng), u(rng), u(rng));
    const std::string name = "img" + std::to_string(i);
    CameraPose q;
    q.R = p.R * Ra.transpose();
    q.t = sa * p.t - q.R * ta;
    est[name] = q;
    // Three of nine are turned in the file.
    gt[name] = (i % 3 == 1) ? TurnedInImagePlane(p) : p;
    EXPECT_LT((gt[name].Center() - p.Center()).norm(), 1e-12);
  }
  PoseErrors e = ComputePoseErrors(est, gt);
  EXPECT_EQ(e.turned_in_image_plane, (std::vector<std::string>{"img1", "img4", "img7"}));
  EXPECT_LT(e.median_position_error, 1e-9);
  EXPECT_LT(e.max_rotation_error_deg, 1e-6);
  EXPECT_NE(PoseErrorsToJson(e).find(
                "\"ground_truth_turned_in_image_plane\": [\"img1\", \"img4\", \"img7\"]"),
            std::string::npos)
      << PoseErrorsToJson(e);
  // An estimate turned by 150 degrees about its optical axis is an error, not a slip.
  CameraPose& q = est["img0"];
  const Eigen::Vector3d c = q.Center();
  q.R = Eigen::AngleAxisd(150 * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix() * q.R;
  q.t = -q.R * c;
  e = ComputePoseErrors(est, gt);
  EXPECT_EQ(e.turned_in_image_plane.size(), 3u);
  EXPECT_GT(e.rotation_errors_deg.at("img0"), 130);
  // Untouched ground truth: nothing turned.
  for (int i = 1; i < 9; i += 3) gt["img" + std::to_string(i)] =
      TurnedInImagePlane(gt["img" + std::to_string(i)]);
  e = ComputePoseErrors(est, gt);
  EXPECT_TRUE(e.turned_in_image_plane.empty());
  EXPECT_GT(e.rotation_errors_deg.at("img0"), 130);
}

TEST(Alignment, ReadsStrechaAndColmapGroundTruth) {
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "geometry" / "gt_readers";
  fs::remove_all(dir);
  fs::create_directories(dir / "strecha");
  std::mt19937 rng(9);
  const Eigen::Matrix3d Rcw = RandomRotation(&rng);
  const Eigen::Vector3d C(1.5, -2, 7);
  {
    std::ofstream f(dir / "strecha" / "0001.jpg.camera");
    f.precision(17);
    f << "2759 0 1520\n0 2764 1006\n0 0 1\n0 0 0\n";
    for (int r = 0; r < 3; ++r) f << Rcw(r, 0) << " " << Rcw(r, 1) << " " << Rcw(r, 2) << "\n";
    f << C.transpose() << "\n3072 2048\n";
  }
  std::ofstream(dir / "strecha" / "notes.txt") << "ignored";
  const NamedPoses s = ReadGroundTruthPoses((dir / "strecha").string());
  ASSERT_EQ(s.size(), 1u);
  const CameraPose& p = s.at("0001.jpg");
  EXPECT_LT((p.Center() - C).norm(), 1e-9);
  EXPECT_LT((p.R - Rcw.transpose()).norm(), 1e-12);

  fs::create_directories(dir / "colmap");
  const Eigen::Quaterniond q(Rcw.transpose());
  {
    std::ofstream f(dir / "colmap" / "images.txt");
    f.precision(17);
    f << "# Image list\n1 " << q.w() << " " << q.x() << " " << q.y() << " " << q.z()
      << " 1 2 3 1 a.png\n10.5 20.5 -1\n2 1 0 0 0 0 0 0 1 b.png\n\n";
  }
  const NamedPoses c = ReadGroundTruthPoses((dir / "colmap").string());
  ASSERT_EQ(c.size(), 2u);
  EXPECT_LT((c.at("a.png").R - Rcw.transpose()).norm(), 1e-9);
  EXPECT_LT((c.at("a.png").t - Eigen::Vector3d(1, 2, 3)).norm(), 1e-12);
  std::ofstream(dir / "bad.txt") << "1 2 3\n";
  EXPECT_THROW(ReadColmapImagesText((dir / "bad.txt").string()), Error);
  EXPECT_THROW(ReadGroundTruthPoses((dir / "missing").string()), Error);
}

// One set of rules for every ground-truth reader: a file is Middlebury's when its first
// line is a count alone (whatever its name), else an images.txt; a folder is a COLMAP model
// when it has images.txt or images.bin, else Strecha's.
TEST(Alignment, DetectsTheGroundTruthFormatByOneSetOfRules) {
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "geometry" / "gt_detect";
  fs::remove_all(dir);
  fs::create_directories(dir / "text_model");
  fs::create_directories(dir / "binary_model");
  fs::create_directories(dir / "strecha");
  std::ofstream(dir / "par.txt") << "\n1\nb.png 1 0 0 0 1 0 0 0 1 1 0 0 0 1 0 0 0 1 0 0 1\n";
  std::ofstream(dir / "images.txt") << "# Image list\n1 1 0 0 0 1 2 3 1 a.png\n\n";
  std::ofstream(dir / "text_model" / "images.txt") << "";
  std::ofstream(dir / "binary_model" / "images.bin") << "";
  std::ofstream(dir / "strecha" / "0001.jpg.camera") << "";
  EXPECT_EQ(DetectGroundTruthFormat((dir / "par.txt").string()), GroundTruthFormat::kMiddleburyPar);
  EXPECT_EQ(DetectGroundTruthFormat((dir / "images.txt").string()), GroundTruthFormat::kColmapImagesText);
  EXPECT_EQ(DetectGroundTruthFormat((dir / "text_model").string()), GroundTruthFormat::kColmapModel);
  EXPECT_EQ(DetectGroundTruthFormat((dir / "binary_model").string()), GroundTruthFormat::kColmapModel);
  EXPECT_EQ(DetectGroundTruthFormat((dir / "strecha").string()), GroundTruthFormat::kStrechaFolder);
  // A parameter file not named *_par.txt is read as one (it was parsed as an images.txt).
  EXPECT_EQ(ReadGroundTruthPoses((dir / "par.txt").string()).size(), 1u);
  try {
    ReadGroundTruthPoses((dir / "binary_model").string());
    ADD_FAILURE() << "a binary model was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("model_converter"), std::string::npos) << e.what();
  }
  try {
    DetectGroundTruthFormat((dir / "missing").string());
    ADD_FAILURE() << "a missing path was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find((dir / "missing").string()), std::string::npos) << e.what();
  }
}

// Middlebury's *_par.txt (count, then name K R t with P = K [R | t]): poses as given,
// world-to-camera; errors name the file and line.
TEST(Alignment, ReadsMiddleburyGroundTruth) {
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "geometry" / "gt_middlebury";
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::mt19937 rng(4);
  const Eigen::Matrix3d R = RandomRotation(&rng);
  {
    std::ofstream f(dir / "temple_par.txt");
    f.precision(17);
    f << "2\nb.png 1520 0 302 0 1525 246 0 0 1";
    for (int r = 0; r < 3; ++r) f << " " << R(r, 0) << " " << R(r, 1) << " " << R(r, 2);
    f << " 0.5 -0.25 0.75\na.png 1520 0 302 0 1525 246 0 0 1 1 0 0 0 1 0 0 0 1 0 0 1\n";
  }
  const NamedPoses m = ReadGroundTruthPoses((dir / "temple_par.txt").string());
  ASSERT_EQ(m.size(), 2u);
  EXPECT_LT((m.at("b.png").R - R).norm(), 1e-12);
  EXPECT_LT((m.at("b.png").t - Eigen::Vector3d(0.5, -0.25, 0.75)).norm(), 1e-15);
  EXPECT_LT((m.at("a.png").Center() - Eigen::Vector3d(0, 0, -1)).norm(), 1e-15);
  const std::vector<MiddleburyCamera> cams = ReadMiddleburyParFile((dir / "temple_par.txt").string());
  ASSERT_EQ(cams.size(), 2u);
  EXPECT_EQ(cams[0].name, "b.png");  // file order
  EXPECT_EQ(cams[0].line_number, 2);
  EXPECT_EQ(cams[1].K(1, 1), 1525);
  // A count the lines do not match, and a rotation that is not one.
  std::ofstream(dir / "count_par.txt") << "3\na.png 1 0 0 0 1 0 0 0 1 1 0 0 0 1 0 0 0 1 0 0 1\n";
  std::ofstream(dir / "scaled_par.txt") << "1\na.png 1 0 0 0 1 0 0 0 1 2 0 0 0 2 0 0 0 2 0 0 1\n";
  for (const char* bad : {"count_par.txt", "scaled_par.txt"}) {
    const std::string path = (dir / bad).string();
    try {
      ReadGroundTruthPoses(path);
      ADD_FAILURE() << bad << " was accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace hddnet
