#include "synth/scene.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "synth/random.h"
#include "util/error.h"

namespace hddnet {
namespace synth {
namespace {

SceneOptions SmallOptions() {
  SceneOptions o;
  o.num_images = 4;
  o.width = 320;
  o.height = 240;
  o.focal = 280;
  o.texels_per_unit = 80;
  return o;
}

// Runs `colmap ARGS > log 2>&1`; returns the exit status and the log's text.
int RunColmap(const std::string& args, const std::string& log, std::string* output) {
  const int rc = std::system((std::string(COLMAP_EXECUTABLE) + " " + args + " > " + log +
                              " 2>&1").c_str());
  std::ifstream in(log);
  std::stringstream ss;
  ss << in.rdbuf();
  *output = ss.str();
  return rc;
}

bool HaveColmap() {
  return std::string(COLMAP_EXECUTABLE).size() > 0 && std::filesystem::exists(COLMAP_EXECUTABLE);
}

// The mean alignment error printed by `colmap model_aligner`, or -1.
double AlignmentError(const std::string& output) {
  const std::string key = "Alignment error: ";
  const size_t at = output.find(key);
  return at == std::string::npos ? -1 : std::atof(output.c_str() + at + key.size());
}

int QuadIndex(const Scene& scene, const std::string& name) {
  for (size_t i = 0; i < scene.quads.size(); ++i) {
    if (scene.quads[i].name == name) return static_cast<int>(i);
  }
  ADD_FAILURE() << "no quad " << name;
  return 0;
}

TEST(SynthScene, OptionsCheckNamesTheBadOption) {
  EXPECT_NO_THROW(SceneOptions().Check());
  const auto expect_error = [](SceneOptions o, const std::string& name) {
    try {
      o.Check();
      ADD_FAILURE() << "no error for " << name;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  };
  SceneOptions o;
  o.num_images = 0;
  expect_error(o, "num_images");
  o = SceneOptions();
  o.focal = -1;
  expect_error(o, "focal");
  o = SceneOptions();
  o.width = 4;
  expect_error(o, "width");
  o = SceneOptions();
  o.supersampling = 0;
  expect_error(o, "supersampling");
  o = SceneOptions();
  o.unrelated_views = {8};
  expect_error(o, "unrelated_views");
  o = SceneOptions();
  o.constant_views = {2};
  o.unrelated_views = {2};
  expect_error(o, "listed twice");
  o = SceneOptions();
  o.arc_degrees = 200;
  expect_error(o, "arc_degrees");
  EXPECT_THROW(BuildScene(o), Error);
}

// The pipelines' partial-data tests rely on these views: one without texture, and ones
// from other scenes (other textures: nothing to match) under the same cameras.
TEST(SynthScene, ConstantAndUnrelatedViewsKeepTheCameras) {
  const std::vector<SceneView> plain = RenderScene(SmallOptions());
  SceneOptions o = SmallOptions();
  o.constant_views = {0};
  o.unrelated_views = {1, 3};
  const std::vector<SceneView> partial = RenderScene(o);
  ASSERT_EQ(partial.size(), plain.size());
  const auto mean_diff = [](const cv::Mat& a, const cv::Mat& b) {
    cv::Mat diff;
    cv::absdiff(a, b, diff);
    return cv::mean(diff)[0];
  };
  for (size_t i = 0; i < plain.size(); ++i) {
    EXPECT_EQ(partial[i].R, plain[i].R);
    EXPECT_EQ(partial[i].t, plain[i].t);
  }
  double lo = 0, hi = 0;
  cv::minMaxLoc(partial[0].image.reshape(1), &lo, &hi);
  EXPECT_EQ(lo, 128);
  EXPECT_EQ(hi, 128);
  EXPECT_GT(mean_diff(partial[1].image, plain[1].image), 10.0);
  EXPECT_GT(mean_diff(partial[3].image, plain[3].image), 10.0);
  EXPECT_EQ(cv::norm(partial[2].image, plain[2].image, cv::NORM_INF), 0.0);
}

TEST(SynthScene, DeterministicPerSeed) {
  const std::vector<SceneView> a = RenderScene(SmallOptions());
  const std::vector<SceneView> b = RenderScene(SmallOptions());
  SceneOptions other = SmallOptions();
  other.seed = 8;
  const std::vector<SceneView> c = RenderScene(other);
  ASSERT_EQ(a.size(), 4u);
  ASSERT_EQ(b.size(), 4u);
  ASSERT_EQ(c.size(), 4u);
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].name, b[i].name);
    EXPECT_EQ(cv::norm(a[i].image, b[i].image, cv::NORM_INF), 0.0);
    EXPECT_EQ(a[i].R, b[i].R);
    EXPECT_EQ(a[i].t, b[i].t);
    cv::Mat diff;
    cv::absdiff(a[i].image, c[i].image, diff);
    EXPECT_GT(cv::mean(diff)[0], 10.0) << "seed 8 should change the textures of view " << i;
  }
}

TEST(SynthScene, CamerasSeeTheSceneFromAnArc) {
  SceneOptions o = SmallOptions();
  o.num_images = 5;
  o.arc_degrees = 40;
  const Scene scene = BuildScene(o);
  const std::vector<SceneView> views = RenderScene(scene);
  ASSERT_EQ(views.size(), 5u);
  for (const SceneView& v : views) {
    EXPECT_EQ(v.image.size(), cv::Size(320, 240));
    EXPECT_NEAR((v.R * v.R.transpose() - Eigen::Matrix3d::Identity()).norm(), 0, 1e-12);
    EXPECT_NEAR(v.R.determinant(), 1, 1e-12);
    EXPECT_EQ(v.K(0, 0), 280);
    EXPECT_EQ(v.K(0, 2), 160);  // principal point at the centre, COLMAP convention
    EXPECT_EQ(v.K(1, 2), 120);
    // The scene fills the view: few background pixels.
    int background = 0;
    for (int y = 0; y < v.image.rows; y += 2) {
      for (int x = 0; x < v.image.cols; x += 2) {
        const SceneCamera& cam = scene.cameras[&v - views.data()];
        background += CastRay(scene, cam, Eigen::Vector2d(x + 0.5, y + 0.5)).quad < 0;
      }
    }
    EXPECT_LT(background, v.image.total() / 4 / 20) << v.name;
    // Upright: the camera's y axis points down the world's y axis (world y is up).
    EXPECT_LT(v.R.row(1).y(), -0.9);
  }
  // The optical axes of the first and last views span about the arc.
  const Eigen::Vector3d z0 = views.front().R.row(2), z1 = views.back().R.row(2);
  const double angle = std::acos(z0.dot(z1)) * 180 / M_PI;
  EXPECT_NEAR(angle, 40, 6);
}

TEST(SynthScene, CastRayAndProjectAgree) {
  const Scene scene = BuildScene(SmallOptions());
  Random rng(3);
  for (const SceneCamera& cam : scene.cameras) {
    for (int i = 0; i < 50; ++i) {
      const Eigen::Vector2d xy(rng.Uniform(0, 320), rng.Uniform(0, 240));
      const RayHit hit = CastRay(scene, cam, xy);
      if (hit.quad < 0) continue;
      EXPECT_NEAR((Project(cam.K, cam.R, cam.t, hit.point) - xy).norm(), 0, 1e-8);
      EXPECT_NEAR(Depth(cam.R, cam.t, hit.point), hit.depth, 1e-8);
      // The hit lies on its quad's plane.
      const TexturedQuad& q = scene.quads[hit.quad];
      EXPECT_NEAR(q.Normal().dot(hit.point - q.origin), 0, 1e-8);
    }
  }
}

// Plants a bright dot in one quad's texture and finds it in every rendered view where
// the ray casting says it is visible, at the projection of its 3D point: this checks the
// renderer, the pixel convention and the cameras together.
TEST(SynthScene, PlantedDotsAppearAtTheirProjections) {
  SceneOptions o = SmallOptions();
  o.num_images = 5;
  const Scene base = BuildScene(o);
  struct Plant {
    std::string quad;
    double a, b;
  };
  const std::vector<Plant> plants = {{"back_wall", 0.5, 0.25}, {"back_wall", 0.3, 0.7},
                                     {"ground", 0.45, 0.6},   {"box_b_front", 0.5, 0.5},
                                     {"left_wall", 0.6, 0.4},  {"box_a_top", 0.4, 0.5},
                                     {"box_c_front", 0.5, 0.4},
                                     // Behind box_b from some of the views:
                                     {"back_wall", 0.65, 0.92}, {"back_wall", 0.62, 0.88}};
  int visible = 0, occluded = 0;
  double error_sum = 0;
  for (const Plant& plant : plants) {
    const int q = QuadIndex(base, plant.quad);
    const TexturedQuad& quad = base.quads[q];
    const int i = static_cast<int>(plant.a * quad.texture.cols);
    const int j = static_cast<int>(plant.b * quad.texture.rows);
    const Eigen::Vector3d X = quad.TexturePoint(i + 0.5, j + 0.5);
    // Dot radius: about 1.5 px in the view where texels look smallest.
    double texel_px = 1e9;
    for (const SceneCamera& cam : base.cameras) {
      const Eigen::Vector3d X1 = quad.TexturePoint(i + 1.5, j + 0.5);
      texel_px = std::min(texel_px, (Project(cam.K, cam.R, cam.t, X1) -
                                     Project(cam.K, cam.R, cam.t, X)).norm());
    }
    const int radius = std::max(2, static_cast<int>(std::ceil(1.5 / texel_px)));
    // Both renders get a uniform grey disc, so that the difference is the dot alone and its
    // centroid is not biased by the texture under it.
    Scene without = base, with = base;
    without.quads[q].texture = quad.texture.clone();
    cv::circle(without.quads[q].texture, cv::Point(i, j), 3 * radius, cv::Scalar::all(40),
               cv::FILLED, cv::LINE_8);
    with.quads[q].texture = without.quads[q].texture.clone();
    cv::circle(with.quads[q].texture, cv::Point(i, j), radius, cv::Scalar::all(200), cv::FILLED,
               cv::LINE_8);
    for (size_t k = 0; k < base.cameras.size(); ++k) {
      const SceneCamera& cam = base.cameras[k];
      cv::Mat diff;
      cv::absdiff(RenderView(with, k), RenderView(without, k), diff);
      cv::transform(diff, diff, cv::Matx13f(1, 1, 1));  // sum of channels
      const cv::Moments m = cv::moments(diff, false);
      const Eigen::Vector2d x = Project(cam.K, cam.R, cam.t, X);
      // Visible: the rays through the projection and around it hit this quad there.
      const RayHit hit = CastRay(base, cam, x);
      const bool centre_visible = hit.quad == q && (hit.point - X).norm() < 1e-6;
      bool surround_visible = true, surround_hidden = true;
      for (const auto& [dx, dy] : {std::pair{-4, -4}, {4, -4}, {-4, 4}, {4, 4}}) {
        const int hq = CastRay(base, cam, x + Eigen::Vector2d(dx, dy)).quad;
        surround_visible &= hq == q;
        surround_hidden &= hq != q;
      }
      const bool in_image = x.x() > 8 && x.y() > 8 && x.x() < o.width - 8 && x.y() < o.height - 8;
      if (!in_image) {
        EXPECT_EQ(m.m00, 0) << plant.quad << " dot should be out of view " << k;
      } else if (centre_visible && surround_visible && Depth(cam.R, cam.t, X) > 0) {
        ASSERT_GT(m.m00, 0) << plant.quad << " dot not rendered in view " << k;
        // COLMAP convention: the centre of pixel (u, v) is the image point (u+0.5, v+0.5).
        const Eigen::Vector2d found(m.m10 / m.m00 + 0.5, m.m01 / m.m00 + 0.5);
        const double error = (found - x).norm();
        EXPECT_LT(error, 1.0) << plant.quad << " view " << k << ": found (" << found.transpose()
                              << "), projected (" << x.transpose() << ")";
        // Nothing else changed: the dot's pixels are all near the projection.
        cv::Mat nonzero;
        cv::findNonZero(diff > 0, nonzero);
        const cv::Rect box = cv::boundingRect(nonzero);
        EXPECT_LT(std::max(box.width, box.height), 6 * radius * texel_px + 8) << plant.quad;
        error_sum += error;
        ++visible;
      } else if (!centre_visible && surround_hidden) {
        EXPECT_EQ(m.m00, 0) << plant.quad << " dot should be hidden in view " << k;
        ++occluded;
      }
    }
  }
  // Most planted points are seen, and on average far more precisely than half a pixel (a
  // half-pixel convention error would show here).
  EXPECT_GE(visible, static_cast<int>(plants.size() * base.cameras.size() * 6 / 10));
  EXPECT_GT(occluded, 0);  // occlusion is exercised too
  ASSERT_GT(visible, 0);
  EXPECT_LT(error_sum / visible, 0.2);
  std::cout << "planted dots: " << visible << " visible, " << occluded
            << " occluded, mean error " << error_sum / visible << " px\n";
}

TEST(SynthScene, FundamentalMatrixAndSampsonDistance) {
  const Scene scene = BuildScene(SmallOptions());
  const SceneCamera& a = scene.cameras[0];
  const SceneCamera& b = scene.cameras[2];
  const Eigen::Matrix3d F = FundamentalMatrix(a.K, a.R, a.t, b.K, b.R, b.t);
  Random rng(1);
  for (int i = 0; i < 20; ++i) {
    const Eigen::Vector3d X(rng.Uniform(-3, 3), rng.Uniform(0, 3), rng.Uniform(-3, 1));
    const Eigen::Vector2d x1 = Project(a.K, a.R, a.t, X), x2 = Project(b.K, b.R, b.t, X);
    EXPECT_LT(SampsonDistance(F, x1, x2), 1e-8);
    // Moving x2 off its epipolar line by 2 px gives a distance of the order of a pixel.
    const Eigen::Vector3d l = F * x1.homogeneous();
    const Eigen::Vector2d normal = l.head<2>().normalized();
    const double d = SampsonDistance(F, x1, x2 + 2 * normal);
    EXPECT_GT(d, 0.5);
    EXPECT_LT(d, 2.0 + 1e-9);
  }
}

// OpenCV SIFT + ratio test between two views: the matches must agree with the ground-truth
// epipolar geometry (guards the whole camera convention) and must not all lie on one
// plane (SfM needs a 3D scene).
TEST(SynthScene, SiftMatchesObeyGroundTruthEpipolarGeometry) {
  const Scene scene = BuildScene(SceneOptions());
  const cv::Mat im1 = RenderView(scene, 0), im2 = RenderView(scene, 2);
  cv::Mat g1, g2;
  cv::cvtColor(im1, g1, cv::COLOR_BGR2GRAY);
  cv::cvtColor(im2, g2, cv::COLOR_BGR2GRAY);
  const cv::Ptr<cv::SIFT> sift = cv::SIFT::create(3000);
  std::vector<cv::KeyPoint> k1, k2;
  cv::Mat d1, d2;
  sift->detectAndCompute(g1, cv::noArray(), k1, d1);
  sift->detectAndCompute(g2, cv::noArray(), k2, d2);
  std::vector<std::vector<cv::DMatch>> knn;
  cv::BFMatcher(cv::NORM_L2).knnMatch(d1, d2, knn, 2);
  const SceneCamera& a = scene.cameras[0];
  const SceneCamera& b = scene.cameras[2];
  const Eigen::Matrix3d F = FundamentalMatrix(a.K, a.R, a.t, b.K, b.R, b.t);
  std::vector<double> errors;
  std::vector<int> matches_per_quad(scene.quads.size(), 0);
  for (const auto& m : knn) {
    if (m.size() < 2 || m[0].distance > 0.8f * m[1].distance) continue;
    const cv::Point2f q1 = k1[m[0].queryIdx].pt, q2 = k2[m[0].trainIdx].pt;
    // OpenCV keypoints have their origin at the first pixel centre: +0.5 for COLMAP's.
    const Eigen::Vector2d x1(q1.x + 0.5, q1.y + 0.5), x2(q2.x + 0.5, q2.y + 0.5);
    const double e = SampsonDistance(F, x1, x2);
    errors.push_back(e);
    const int quad = CastRay(scene, a, x1).quad;
    if (e < 1.0 && quad >= 0) ++matches_per_quad[quad];
  }
  ASSERT_GT(errors.size(), 200u);
  std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
  const double median = errors[errors.size() / 2];
  EXPECT_LT(median, 1.0);
  // Not a single plane: good matches on several differently oriented surfaces.
  int planes = 0;
  for (const int n : matches_per_quad) planes += n >= 20;
  EXPECT_GE(planes, 4);
  std::cout << errors.size() << " ratio-test matches, median Sampson error " << median
            << " px, on " << planes << " quads with >= 20 good matches\n";
}

TEST(SynthScene, WriteSceneAndReadCamerasBack) {
  namespace fs = std::filesystem;
  const std::string dir = HDDNET_TEST_TMP_DIR "/synth_scene";
  fs::remove_all(dir);
  SceneOptions o = SmallOptions();
  o.num_images = 3;
  const std::vector<SceneView> views = RenderScene(o);
  WriteScene(views, dir);
  const std::vector<SceneView> read = ReadSceneCameras(dir + "/cameras.txt");
  ASSERT_EQ(read.size(), views.size());
  for (size_t i = 0; i < views.size(); ++i) {
    EXPECT_EQ(read[i].name, views[i].name);
    EXPECT_LT((read[i].K - views[i].K).norm(), 1e-12);
    EXPECT_LT((read[i].R - views[i].R).norm(), 1e-12);
    EXPECT_LT((read[i].t - views[i].t).norm(), 1e-12);
    const cv::Mat image = cv::imread(dir + "/images/" + views[i].name, cv::IMREAD_COLOR);
    ASSERT_FALSE(image.empty()) << views[i].name;
    ASSERT_EQ(image.size(), views[i].image.size());
    cv::Mat diff;
    cv::absdiff(image, views[i].image, diff);
    EXPECT_LT(cv::mean(diff)[0], 8.0);  // JPEG quality 95 of fine texture
  }
  // The COLMAP model and the aligner's reference file have one entry per image.
  std::ifstream images(dir + "/sparse_gt/images.txt");
  int image_lines = 0;
  for (std::string line; std::getline(images, line);) {
    image_lines += !line.empty() && line[0] != '#';
  }
  EXPECT_EQ(image_lines, 3);
  std::ifstream cameras(dir + "/sparse_gt/cameras.txt");
  int camera_lines = 0;
  for (std::string line; std::getline(cameras, line);) {
    if (line.empty() || line[0] == '#') continue;
    ++camera_lines;
    EXPECT_EQ(line, "1 PINHOLE 320 240 280 280 160 120");
  }
  EXPECT_EQ(camera_lines, 1);
  std::ifstream centers(dir + "/camera_centers.txt");
  for (const SceneView& v : views) {
    std::string name;
    Eigen::Vector3d c;
    ASSERT_TRUE(centers >> name >> c.x() >> c.y() >> c.z());
    EXPECT_EQ(name, v.name);
    EXPECT_LT((c - ProjectionCenter(v.R, v.t)).norm(), 1e-12);
  }
  EXPECT_TRUE(fs::exists(dir + "/sparse_gt/points3D.txt"));
}

// COLMAP itself reads the ground-truth model and the camera-centre file, and they agree:
// the model's cameras (from the quaternions) sit exactly at the listed centres.
TEST(SynthScene, ColmapReadsTheGroundTruthFiles) {
  if (!HaveColmap()) GTEST_SKIP() << "colmap not found";
  namespace fs = std::filesystem;
  const std::string dir = HDDNET_TEST_TMP_DIR "/synth_scene_colmap_gt";
  fs::remove_all(dir);
  SceneOptions o = SmallOptions();
  o.num_images = 4;
  WriteScene(RenderScene(o), dir);
  std::string out;
  ASSERT_EQ(RunColmap("model_analyzer --path " + dir + "/sparse_gt", dir + "/analyzer.log", &out),
            0)
      << out;
  EXPECT_NE(out.find("Registered images: 4"), std::string::npos) << out;
  fs::create_directories(dir + "/aligned");
  ASSERT_EQ(RunColmap("model_aligner --input_path " + dir + "/sparse_gt --output_path " + dir +
                          "/aligned --ref_images_path " + dir +
                          "/camera_centers.txt --ref_is_gps 0 --alignment_type custom "
                          "--robust_alignment 1 --robust_alignment_max_error 0.001",
                      dir + "/aligner.log", &out),
            0)
      << out;
  const double error = AlignmentError(out);
  EXPECT_GE(error, 0) << out;
  EXPECT_LT(error, 1e-6) << out;
}

// The demo's promise: COLMAP's own SIFT SfM reconstructs the synthetic scene, every image
// registered, the cameras where the ground truth says (after a similarity alignment).
TEST(SynthScene, ColmapReconstructsTheScene) {
  if (!HaveColmap()) GTEST_SKIP() << "colmap not found";
  namespace fs = std::filesystem;
  const std::string dir = HDDNET_TEST_TMP_DIR "/synth_scene_colmap_sfm";
  fs::remove_all(dir);
  SceneOptions o;
  o.num_images = 5;
  WriteScene(RenderScene(o), dir);
  fs::create_directories(dir + "/sparse");
  fs::create_directories(dir + "/aligned");
  const std::string db = " --database_path " + dir + "/db.db";
  std::string out;
  ASSERT_EQ(RunColmap("feature_extractor" + db + " --image_path " + dir +
                          "/images --ImageReader.single_camera 1 --ImageReader.camera_model "
                          "PINHOLE --ImageReader.camera_params 560,560,320,240 "
                          "--SiftExtraction.use_gpu 0 --SiftExtraction.num_threads 2",
                      dir + "/extractor.log", &out),
            0)
      << out;
  ASSERT_EQ(RunColmap("exhaustive_matcher" + db +
                          " --SiftMatching.use_gpu 0 --SiftMatching.num_threads 2",
                      dir + "/matcher.log", &out),
            0)
      << out;
  ASSERT_EQ(RunColmap("mapper" + db + " --image_path " + dir + "/images --output_path " + dir +
                          "/sparse --Mapper.num_threads 2 --Mapper.ba_refine_focal_length 0 "
                          "--Mapper.ba_refine_principal_point 0 --Mapper.ba_refine_extra_params 0",
                      dir + "/mapper.log", &out),
            0)
      << out;
  ASSERT_EQ(RunColmap("model_analyzer --path " + dir + "/sparse/0", dir + "/analyzer.log", &out),
            0)
      << out;
  EXPECT_NE(out.find("Registered images: 5"), std::string::npos) << out;
  ASSERT_EQ(RunColmap("model_aligner --input_path " + dir + "/sparse/0 --output_path " + dir +
                          "/aligned --ref_images_path " + dir +
                          "/camera_centers.txt --ref_is_gps 0 --alignment_type custom "
                          "--robust_alignment 1 --robust_alignment_max_error 0.05",
                      dir + "/aligner.log", &out),
            0)
      << out;
  const double error = AlignmentError(out);
  EXPECT_GE(error, 0) << out;
  EXPECT_LT(error, 0.02) << out;  // world units (~metres), cameras ~7 away
  std::cout << "COLMAP camera centres within " << error << " of the truth (mean)\n";
}

TEST(SynthScene, ReadSceneCamerasRejectsBadLines) {
  namespace fs = std::filesystem;
  const std::string dir = HDDNET_TEST_TMP_DIR "/synth_scene_bad";
  fs::create_directories(dir);
  const std::string path = dir + "/cameras.txt";
  std::ofstream(path) << "# header\nimage_000.jpg 1 2 3\n";
  try {
    ReadSceneCameras(path);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("line 2"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadSceneCameras(dir + "/missing.txt"), Error);
}

}  // namespace
}  // namespace synth
}  // namespace hddnet
