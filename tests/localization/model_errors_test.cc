#include "localization/model_errors.h"

#include <gtest/gtest.h>

#include <string>

#include "database/database.h"
#include "image/camera_models.h"
#include "util/error.h"
#include "test_scene.h"

namespace hddnet {
namespace {

// Two cameras see three points; each 2D point sits a known distance off its projection,
// so every bin's mean and median are known.
Reconstruction ModelWithKnownErrors() {
  Reconstruction r;
  ModelCamera c;
  c.camera_id = 1;
  c.model_id = kSimplePinhole;
  c.width = 640;
  c.height = 480;
  c.params = {500, 320.5, 240.5};
  r.cameras[1] = c;
  const Eigen::Vector3d X[3] = {{0, 0, 5}, {1, -0.5, 6}, {-1, 0.5, 4}};
  for (point3D_t p = 0; p < 3; ++p) {
    ModelPoint3D q;
    q.point3D_id = p + 1;
    q.xyz = X[p];
    r.points3D[p + 1] = q;
  }
  for (uint32_t i = 1; i <= 2; ++i) {
    ModelImage im;
    im.image_id = i;
    im.name = "img" + std::to_string(i) + ".png";
    im.camera_id = 1;
    im.pose.t = Eigen::Vector3d(0.3 * i, 0, 0);
    for (point3D_t p = 0; p < 3; ++p) {
      const Eigen::Vector3d xc = im.pose.R * X[p] + im.pose.t;
      double x = 0, y = 0;
      CameraModelWorldToImage(kSimplePinhole, c.params, xc.x() / xc.z(), xc.y() / xc.z(), &x, &y);
      // Offsets 0.3, 0.4 (3-4-5: 0.5 px) and 2 px.
      const Eigen::Vector2d off = p == 0 ? Eigen::Vector2d(0.3, 0.4) : Eigen::Vector2d(0, 2.0 * i);
      im.points2D.emplace_back(x + off.x(), y + off.y());
      im.point3D_ids.push_back(p + 1);
    }
    im.points2D.emplace_back(10, 10);  // an unmatched keypoint: no observation
    im.point3D_ids.push_back(kInvalidPoint3DId);
    r.images[i] = im;
  }
  return r;
}

TEST(ModelErrors, ReprojectionErrorsFallInHalfOctaveBinsOfTheKeypointScale) {
  const Reconstruction r = ModelWithKnownErrors();
  // Point 1 at scale 1.9 (bin [1.41, 2)), points 2 and 3 at scale 4 and 5 (bin [4, 5.66)).
  const std::map<std::string, std::vector<float>> scales = {{"img1.png", {1.9f, 4.f, 5.f, 1.f}},
                                                            {"img2.png", {1.9f, 4.f, 5.f, 1.f}}};
  const std::vector<ScaleBinErrors> bins = ReprojectionErrorsByScale(r, scales);
  ASSERT_EQ(bins.size(), 2u);
  EXPECT_NEAR(bins[0].scale_min, std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(bins[0].scale_max, 2.0, 1e-12);
  EXPECT_EQ(bins[0].observations, 2);
  EXPECT_NEAR(bins[0].mean_px, 0.5, 1e-9);
  EXPECT_NEAR(bins[0].median_px, 0.5, 1e-9);
  EXPECT_NEAR(bins[1].scale_min, 4.0, 1e-12);
  EXPECT_EQ(bins[1].observations, 4);      // 2, 2, 4, 4 px
  EXPECT_NEAR(bins[1].mean_px, 3.0, 1e-9);
  EXPECT_NEAR(bins[1].median_px, 3.0, 1e-9);
  const std::string json = ScaleBinErrorsToJson(bins);
  EXPECT_NE(json.find("\"observations\": 4, \"mean_px\": 3,"), std::string::npos) << json;

  // A database other than the model's: the error names the image and both counts.
  auto wrong = scales;
  wrong["img2.png"].pop_back();
  EXPECT_THROW(
      {
        try {
          ReprojectionErrorsByScale(r, wrong);
        } catch (const Error& e) {
          EXPECT_NE(std::string(e.what()).find("'img2.png' has 4 2D points in the model but 3"),
                    std::string::npos)
              << e.what();
          throw;
        }
      },
      Error);
  wrong.erase("img1.png");
  EXPECT_THROW(ReprojectionErrorsByScale(r, wrong), Error);
}

TEST(ModelErrors, PerImageCamerasCarryParamsObservationsAndPoseErrors) {
  Reconstruction r = ModelWithKnownErrors();
  // Image 2 on a camera of its own, as the ETH protocol's one camera per image.
  ModelCamera c2 = r.cameras.at(1);
  c2.camera_id = 2;
  c2.model_id = kSimpleRadial;
  c2.params = {2759.5, 320, 240, -0.01};
  r.cameras[2] = c2;
  r.images.at(2).camera_id = 2;
  PoseErrors e;
  e.position_errors = {{"img2.png", 0.25}};
  e.rotation_errors_deg = {{"img2.png", 0.5}};
  const std::vector<ImageCameraErrors> cams = PerImageCameras(r, &e);
  ASSERT_EQ(cams.size(), 2u);
  EXPECT_EQ(cams[0].name, "img1.png");
  EXPECT_EQ(cams[0].camera_model, "SIMPLE_PINHOLE");
  EXPECT_EQ(cams[0].observations, 3);  // the unmatched keypoint is not one
  EXPECT_FALSE(cams[0].has_errors);    // no ground truth for it
  EXPECT_EQ(cams[1].camera_model, "SIMPLE_RADIAL");
  EXPECT_EQ(cams[1].params, c2.params);
  ASSERT_TRUE(cams[1].has_errors);
  EXPECT_DOUBLE_EQ(cams[1].position_error, 0.25);
  EXPECT_DOUBLE_EQ(cams[1].rotation_error_deg, 0.5);
  const std::string json = ImageCameraErrorsToJson(cams);
  EXPECT_NE(json.find("\"name\": \"img2.png\", \"camera_model\": \"SIMPLE_RADIAL\", "
                      "\"params\": [2759.5, 320, 240, -0.01], \"observations\": 3, "
                      "\"position_error\": 0.25, \"rotation_error_deg\": 0.5}"),
            std::string::npos)
      << json;
  EXPECT_EQ(PerImageCameras(r, nullptr)[1].has_errors, false);
}

TEST(ModelErrors, ReadsKeypointScalesByImageName) {
  const std::string path = test::TestDir("localization_model_errors") + "/scales.db";
  std::filesystem::remove(path);
  {
    auto db = Database::Open(path);
    Camera c;
    c.model_id = kSimplePinhole;
    c.width = 640;
    c.height = 480;
    c.params = {500, 320, 240};
    const camera_t cid = db->WriteCamera(c);
    ImageRecord a, b;
    a.name = "a.png";
    a.camera_id = cid;
    b.name = "b.png";
    b.camera_id = cid;
    const image_t ia = db->WriteImage(a);
    db->WriteImage(b);  // no keypoints: absent from the map
    FeatureKeypoints k(2);
    k[0].scale = 1.5f;
    k[1].scale = 6.f;
    db->WriteKeypoints(ia, k);
  }
  const auto scales = ReadKeypointScales(path);
  ASSERT_EQ(scales.size(), 1u);
  EXPECT_EQ(scales.at("a.png"), (std::vector<float>{1.5f, 6.f}));
}

}  // namespace
}  // namespace hddnet
