#include "localization/benchmark_split.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <filesystem>
#include <iomanip>
#include <random>
#include <sstream>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "image/camera_models.h"
#include "test_scene.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;
using test::ErrorText;

Eigen::Matrix3d RandomRotation(std::mt19937* rng) {
  std::normal_distribution<double> n;
  const double w = n(*rng), x = n(*rng), y = n(*rng), z = n(*rng);
  return Eigen::Quaterniond(w, x, y, z).normalized().toRotationMatrix();
}

void ExpectPoseNear(const CameraPose& a, const CameraPose& b, double tol) {
  EXPECT_LT((a.R - b.R).norm(), tol) << "R\n" << a.R << "\nvs\n" << b.R;
  EXPECT_LT((a.t - b.t).norm(), tol) << "t " << a.t.transpose() << " vs " << b.t.transpose();
}

void ExpectParamsNear(const std::vector<double>& a, const std::vector<double>& b, double tol) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) EXPECT_NEAR(a[i], b[i], tol) << "param " << i;
}

// Six Middlebury-style cameras (par file listed out of name order) and their 64x48 images.
struct MiddleburyData {
  std::string par_path, image_dir;
  std::vector<ReferenceImage> truth;  // sorted by name
};

MiddleburyData WriteMiddlebury(const std::string& dir) {
  MiddleburyData d;
  d.image_dir = (fs::path(dir) / "images").string();
  fs::create_directories(d.image_dir);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 6; ++i) {
    ReferenceImage r;
    std::ostringstream name;
    name << "templeR" << std::setw(4) << std::setfill('0') << i + 1 << ".png";
    const double fx = 1520.4 + i, fy = 1525.9 - i, cx = 302.3 + 0.5 * i, cy = 246.9 - 0.25 * i;
    r.intrinsics = {name.str(), kPinhole, 64, 48, {fx, fy, cx, cy}};
    r.pose.R = RandomRotation(&rng);
    const double t0 = u(rng), t1 = u(rng), t2 = u(rng);
    r.pose.t = Eigen::Vector3d(t0, t1, t2 + 0.6);
    d.truth.push_back(r);
    cv::Mat image(48, 64, CV_8UC3, cv::Scalar(10 * i, 20, 30));
    if (!cv::imwrite((fs::path(d.image_dir) / name.str()).string(), image)) ADD_FAILURE() << "imwrite";
  }
  std::ostringstream par;
  par << std::setprecision(17) << "6\n";
  for (int i : {3, 0, 5, 1, 4, 2}) {  // not in name order
    const ReferenceImage& r = d.truth[i];
    const auto& p = r.intrinsics.params;
    Eigen::Matrix3d K;
    K << p[0], 0, p[2], 0, p[1], p[3], 0, 0, 1;
    par << r.intrinsics.name;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) par << ' ' << K(a, b);
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) par << ' ' << r.pose.R(a, b);
    for (int a = 0; a < 3; ++a) par << ' ' << r.pose.t(a);
    par << '\n';
  }
  d.par_path = test::WriteText((fs::path(dir) / "templeR_par.txt").string(), par.str());
  return d;
}

TEST(ReadGroundTruthCamerasTest, MiddleburyParFile) {
  const std::string dir = test::TestDir("localization_split");
  const MiddleburyData d = WriteMiddlebury(dir);
  const std::vector<ReferenceImage> cameras =
      ReadGroundTruthCameras(d.par_path, d.image_dir);
  ASSERT_EQ(cameras.size(), 6u);
  for (size_t i = 0; i < 6; ++i) {
    SCOPED_TRACE(d.truth[i].intrinsics.name);
    EXPECT_EQ(cameras[i].intrinsics.name, d.truth[i].intrinsics.name);  // sorted by name
    EXPECT_EQ(cameras[i].intrinsics.model_id, kPinhole);
    EXPECT_EQ(cameras[i].intrinsics.width, 64u);
    EXPECT_EQ(cameras[i].intrinsics.height, 48u);
    ExpectParamsNear(cameras[i].intrinsics.params, d.truth[i].intrinsics.params, 1e-12);
    ExpectPoseNear(cameras[i].pose, d.truth[i].pose, 1e-12);
  }
}

TEST(ReadGroundTruthCamerasTest, MiddleburyErrors) {
  const std::string dir = test::TestDir("localization_split");
  const MiddleburyData d = WriteMiddlebury(dir);
  std::string text = test::ReadText(d.par_path);
  // A count that disagrees with the lines.
  const std::string wrong_count = test::WriteText(dir + "/count_par.txt", "7" + text.substr(1));
  std::string e = ErrorText([&] { ReadGroundTruthCameras(wrong_count, d.image_dir); });
  EXPECT_NE(e.find(wrong_count), std::string::npos) << e;
  // An image that is not there: its size is unknown.
  fs::remove(fs::path(d.image_dir) / "templeR0004.png");  // the first camera line (line 2)
  e = ErrorText([&] { ReadGroundTruthCameras(d.par_path, d.image_dir); });
  EXPECT_NE(e.find(d.par_path + ":2"), std::string::npos) << e;
  EXPECT_NE(e.find("templeR0004.png"), std::string::npos) << e;
  // A short line.
  const std::string short_line = test::WriteText(dir + "/short_par.txt", "1\nx.png 1 2 3\n");
  e = ErrorText([&] { ReadGroundTruthCameras(short_line, d.image_dir); });
  EXPECT_NE(e.find(short_line + ":2"), std::string::npos) << e;
  // A path that does not exist.
  e = ErrorText([&] { ReadGroundTruthCameras(dir + "/nothing", d.image_dir); });
  EXPECT_NE(e.find(dir + "/nothing"), std::string::npos) << e;
  // An images.txt alone: poses, no intrinsics.
  const std::string images_txt = test::WriteText(dir + "/images.txt", "# x\n1 1 0 0 0 0 0 0 1 a.png\n\n");
  e = ErrorText([&] { ReadGroundTruthCameras(images_txt, d.image_dir); });
  EXPECT_NE(e.find("no intrinsics"), std::string::npos) << e;
}

TEST(SplitCamerasTest, EveryThirdViewFromOffsetTwo) {
  const std::string dir = test::TestDir("localization_split");
  const MiddleburyData d = WriteMiddlebury(dir);
  LocalizationSplitOptions options;
  options.query_every = 3;
  options.query_offset = 2;
  const LocalizationSplit split = SplitCameras(d.truth, options);
  ASSERT_EQ(split.queries.size(), 2u);
  EXPECT_EQ(split.queries[0].intrinsics.name, d.truth[2].intrinsics.name);
  EXPECT_EQ(split.queries[1].intrinsics.name, d.truth[5].intrinsics.name);
  ASSERT_EQ(split.references.size(), 4u);
  const std::vector<int> ref_index = {0, 1, 3, 4};
  for (size_t i = 0; i < 4; ++i)
    EXPECT_EQ(split.references[i].intrinsics.name, d.truth[ref_index[i]].intrinsics.name);

  options.query_offset = 0;  // views 0 and 3
  const LocalizationSplit s0 = SplitCameras(d.truth, options);
  ASSERT_EQ(s0.queries.size(), 2u);
  EXPECT_EQ(s0.queries[0].intrinsics.name, d.truth[0].intrinsics.name);
  EXPECT_EQ(s0.queries[1].intrinsics.name, d.truth[3].intrinsics.name);
}

TEST(SplitCamerasTest, BadOptionsAndTooFewCameras) {
  const std::string dir = test::TestDir("localization_split");
  const MiddleburyData d = WriteMiddlebury(dir);
  LocalizationSplitOptions o;
  o.query_every = 1;
  o.query_offset = 0;
  EXPECT_NE(ErrorText([&] { SplitCameras(d.truth, o); }).find("query_every"), std::string::npos);
  o.query_every = 3;
  o.query_offset = 3;
  EXPECT_NE(ErrorText([&] { SplitCameras(d.truth, o); }).find("query_offset"), std::string::npos);
  o.query_offset = -1;
  EXPECT_NE(ErrorText([&] { SplitCameras(d.truth, o); }).find("query_offset"), std::string::npos);
  // Two cameras, every third from offset 2: no query.
  o.query_offset = 2;
  const std::vector<ReferenceImage> two(d.truth.begin(), d.truth.begin() + 2);
  EXPECT_NE(ErrorText([&] { SplitCameras(two, o); }), "");
  // Three cameras: one query but only 2 references is fine; 2 cameras from offset 1 is not.
  const std::vector<ReferenceImage> three(d.truth.begin(), d.truth.begin() + 3);
  EXPECT_EQ(SplitCameras(three, o).references.size(), 2u);
  o.query_every = 2;
  o.query_offset = 1;
  EXPECT_NE(ErrorText([&] { SplitCameras(two, o); }), "");
}

TEST(WriteLocalizationSplitTest, FilesReadBackToTheSameCameras) {
  const std::string dir = test::TestDir("localization_split");
  const MiddleburyData d = WriteMiddlebury(dir);
  const LocalizationSplit split = SplitCameras(d.truth, LocalizationSplitOptions());
  const std::string out = dir + "/benchmark";
  WriteLocalizationSplit(split, out);
  for (const char* f : {"reference.nvm", "database_intrinsics.txt", "queries_with_intrinsics.txt",
                        "queries_ground_truth.txt"})
    EXPECT_TRUE(fs::is_regular_file(fs::path(out) / f)) << f;

  const std::vector<NvmCamera> nvm = ReadNvmCameras(out + "/reference.nvm");
  ASSERT_EQ(nvm.size(), split.references.size());
  for (size_t i = 0; i < nvm.size(); ++i) {
    const ReferenceImage& r = split.references[i];
    SCOPED_TRACE(r.intrinsics.name);
    EXPECT_EQ(nvm[i].name, r.intrinsics.name);
    ExpectPoseNear(nvm[i].pose, r.pose, 1e-9);
    EXPECT_LT((nvm[i].center - r.pose.Center()).norm(), 1e-9);
    const auto& p = r.intrinsics.params;
    EXPECT_NEAR(nvm[i].focal_length, 0.5 * (p[0] + p[1]), 1e-9);
  }
  const std::vector<ImageIntrinsics> refs = ReadIntrinsicsList(out + "/database_intrinsics.txt");
  ASSERT_EQ(refs.size(), split.references.size());
  for (size_t i = 0; i < refs.size(); ++i) {
    EXPECT_EQ(refs[i].name, split.references[i].intrinsics.name);
    EXPECT_EQ(refs[i].model_id, kPinhole);
    EXPECT_EQ(refs[i].width, 64u);
    EXPECT_EQ(refs[i].height, 48u);
    ExpectParamsNear(refs[i].params, split.references[i].intrinsics.params, 1e-9);
  }
  const std::vector<ImageIntrinsics> queries = ReadIntrinsicsList(out + "/queries_with_intrinsics.txt");
  ASSERT_EQ(queries.size(), 2u);
  const PoseList truth = ReadPoseFile(out + "/queries_ground_truth.txt");
  ASSERT_EQ(truth.size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    const ReferenceImage& q = split.queries[i];
    EXPECT_EQ(queries[i].name, q.intrinsics.name);
    ExpectParamsNear(queries[i].params, q.intrinsics.params, 1e-9);
    EXPECT_EQ(queries[i].width, 64u);
    EXPECT_EQ(truth[i].first, q.intrinsics.name);
    ExpectPoseNear(truth[i].second, q.pose, 1e-12);
  }
  // The reference model as the triangulation reads it: the same cameras.
  const std::vector<ReferenceImage> back =
      ReadReferenceImages(out + "/reference.nvm", out + "/database_intrinsics.txt");
  ASSERT_EQ(back.size(), split.references.size());
  for (size_t i = 0; i < back.size(); ++i) {
    EXPECT_EQ(back[i].intrinsics.name, split.references[i].intrinsics.name);
    ExpectParamsNear(back[i].intrinsics.params, split.references[i].intrinsics.params, 1e-9);
    ExpectPoseNear(back[i].pose, split.references[i].pose, 1e-9);
  }
}

// A Strecha camera file: K, "0 0 0", R (camera-to-world), C, "W H".
std::string StrechaFile(const Eigen::Matrix3d& K, const Eigen::Matrix3d& R_cw,
                        const Eigen::Vector3d& C, int w, int h) {
  std::ostringstream os;
  os << std::setprecision(17);
  for (int r = 0; r < 3; ++r) os << K(r, 0) << ' ' << K(r, 1) << ' ' << K(r, 2) << '\n';
  os << "0 0 0\n";
  for (int r = 0; r < 3; ++r) os << R_cw(r, 0) << ' ' << R_cw(r, 1) << ' ' << R_cw(r, 2) << '\n';
  os << C(0) << ' ' << C(1) << ' ' << C(2) << '\n' << w << ' ' << h << '\n';
  return os.str();
}

TEST(ReadGroundTruthCamerasTest, StrechaCameraFolder) {
  const std::string dir = test::TestDir("localization_split");
  const std::string cams = dir + "/gt";
  std::mt19937 rng(9);
  Eigen::Matrix3d K0, K1;
  K0 << 2759.48, 0, 1520.69, 0, 2764.16, 1006.81, 0, 0, 1;
  K1 << 2760.5, 0, 1510.25, 0, 2761.75, 1000.5, 0, 0, 1;
  const Eigen::Matrix3d R0 = RandomRotation(&rng), R1 = RandomRotation(&rng);
  const Eigen::Vector3d C0(-7.3, 1.2, 4.5), C1(-6.1, -0.4, 3.9);
  // Written in reverse name order; a file of another kind is ignored.
  test::WriteText(cams + "/0001.jpg.camera", StrechaFile(K1, R1, C1, 3072, 2048));
  test::WriteText(cams + "/0000.jpg.camera", StrechaFile(K0, R0, C0, 3072, 2048));
  test::WriteText(cams + "/README.txt", "not a camera\n");
  const std::vector<ReferenceImage> cameras = ReadGroundTruthCameras(cams, dir);
  ASSERT_EQ(cameras.size(), 2u);
  const std::vector<Eigen::Matrix3d> Ks = {K0, K1}, Rs = {R0, R1};
  const std::vector<Eigen::Vector3d> Cs = {C0, C1};
  for (int i = 0; i < 2; ++i) {
    const ReferenceImage& c = cameras[i];
    EXPECT_EQ(c.intrinsics.name, i == 0 ? "0000.jpg" : "0001.jpg");
    EXPECT_EQ(c.intrinsics.model_id, kPinhole);
    EXPECT_EQ(c.intrinsics.width, 3072u);
    EXPECT_EQ(c.intrinsics.height, 2048u);
    ExpectParamsNear(c.intrinsics.params, {Ks[i](0, 0), Ks[i](1, 1), Ks[i](0, 2), Ks[i](1, 2)}, 1e-12);
    CameraPose expected;
    expected.R = Rs[i].transpose();
    expected.t = -expected.R * Cs[i];
    ExpectPoseNear(c.pose, expected, 1e-12);
    EXPECT_LT((c.pose.Center() - Cs[i]).norm(), 1e-12);
  }
}

TEST(ReadGroundTruthCamerasTest, StrechaErrors) {
  const std::string dir = test::TestDir("localization_split");
  // No size line.
  const std::string no_size = dir + "/no_size";
  std::string text = StrechaFile(Eigen::Matrix3d::Identity(), Eigen::Matrix3d::Identity(),
                                 Eigen::Vector3d::Zero(), 10, 10);
  text = text.substr(0, text.rfind("10 10"));
  test::WriteText(no_size + "/a.jpg.camera", text);
  std::string e = ErrorText([&] { ReadGroundTruthCameras(no_size, dir); });
  EXPECT_NE(e.find("a.jpg.camera"), std::string::npos) << e;
  // A folder without camera files.
  fs::create_directories(dir + "/empty");
  test::WriteText(dir + "/empty/x.txt", "1\n");
  e = ErrorText([&] { ReadGroundTruthCameras(dir + "/empty", dir); });
  EXPECT_NE(e.find(dir + "/empty"), std::string::npos) << e;
}

TEST(ReadGroundTruthCamerasTest, ColmapTextModelFolder) {
  const std::string dir = test::TestDir("localization_split");
  Reconstruction model;
  model.cameras[2] = ModelCamera{2, kSimpleRadial, 800, 600, {700, 400, 300, 0.01}};
  std::mt19937 rng(4);
  for (uint32_t id : {5u, 1u}) {
    ModelImage im;
    im.image_id = id;
    im.name = id == 5 ? "a.png" : "b.png";
    im.camera_id = 2;
    im.pose.R = RandomRotation(&rng);
    im.pose.t = Eigen::Vector3d(id, -1, 2);
    model.images[id] = im;
  }
  WriteColmapTextModel(model, dir + "/model");
  const std::vector<ReferenceImage> cameras =
      ReadGroundTruthCameras(dir + "/model", dir);
  ASSERT_EQ(cameras.size(), 2u);
  EXPECT_EQ(cameras[0].intrinsics.name, "a.png");
  EXPECT_EQ(cameras[1].intrinsics.name, "b.png");
  EXPECT_EQ(cameras[0].intrinsics.model_id, kSimpleRadial);
  EXPECT_EQ(cameras[0].intrinsics.width, 800u);
  ExpectParamsNear(cameras[0].intrinsics.params, {700, 400, 300, 0.01}, 1e-12);
  ExpectPoseNear(cameras[0].pose, model.images[5].pose, 1e-12);
  ExpectPoseNear(cameras[1].pose, model.images[1].pose, 1e-12);
}

}  // namespace
}  // namespace hddnet
