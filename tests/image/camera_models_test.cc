#include "image/camera_models.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>

#include "util/error.h"
#include "testing/error_text.h"

namespace hddnet {
namespace {

// COLMAP 3.8 src/base/camera_models.h: CAMERA_MODEL_DEFINITIONS(id, name, num_params).
struct Row {
  int id;
  const char* name;
  int num_params;
};
const Row kColmapTable[] = {
    {0, "SIMPLE_PINHOLE", 3},         {1, "PINHOLE", 4},         {2, "SIMPLE_RADIAL", 4},
    {3, "RADIAL", 5},                 {4, "OPENCV", 8},          {5, "OPENCV_FISHEYE", 8},
    {6, "FULL_OPENCV", 12},           {7, "FOV", 5},             {8, "SIMPLE_RADIAL_FISHEYE", 4},
    {9, "RADIAL_FISHEYE", 5},         {10, "THIN_PRISM_FISHEYE", 12},
};

using testing::ErrorText;

TEST(CameraModels, IdsNamesAndParamCountsMatchColmap) {
  EXPECT_EQ(kNumCameraModels, 11);
  for (const Row& row : kColmapTable) {
    EXPECT_EQ(CameraModelNameToId(row.name), row.id) << row.name;
    EXPECT_EQ(CameraModelIdToName(row.id), row.name);
    EXPECT_EQ(CameraModelNumParams(row.id), row.num_params) << row.name;
    // The info string lists exactly num_params names.
    const std::string info = CameraModelParamsInfo(row.id);
    EXPECT_EQ(std::count(info.begin(), info.end(), ',') + 1, row.num_params) << info;
  }
}

TEST(CameraModels, UnknownNameOrIdThrows) {
  const std::string msg = ErrorText([] { CameraModelNameToId("pinhole"); });
  EXPECT_NE(msg.find("'pinhole'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("SIMPLE_RADIAL"), std::string::npos) << msg;   // lists valid names
  EXPECT_NE(msg.find("THIN_PRISM_FISHEYE"), std::string::npos) << msg;
  EXPECT_THROW(CameraModelIdToName(11), Error);
  EXPECT_THROW(CameraModelIdToName(-1), Error);
  EXPECT_THROW(CameraModelNumParams(42), Error);
  EXPECT_FALSE(ExistsCameraModelWithId(11));
  EXPECT_TRUE(ExistsCameraModelWithId(0));
}

TEST(CameraModels, InitialParamsLikeColmap) {
  EXPECT_EQ(CameraModelInitialParams(kSimplePinhole, 500, 640, 480),
            (std::vector<double>{500, 320, 240}));
  EXPECT_EQ(CameraModelInitialParams(kPinhole, 500, 641, 481),
            (std::vector<double>{500, 500, 320.5, 240.5}));
  EXPECT_EQ(CameraModelInitialParams(kSimpleRadial, 768, 640, 480),
            (std::vector<double>{768, 320, 240, 0}));
  EXPECT_EQ(CameraModelInitialParams(kRadial, 768, 640, 480),
            (std::vector<double>{768, 320, 240, 0, 0}));
  EXPECT_EQ(CameraModelInitialParams(kOpenCV, 700, 100, 50),
            (std::vector<double>{700, 700, 50, 25, 0, 0, 0, 0}));
  EXPECT_EQ(CameraModelInitialParams(kSimpleRadialFisheye, 300, 100, 60),
            (std::vector<double>{300, 50, 30, 0}));
  // COLMAP's FOV model starts omega at 1e-2, not 0.
  EXPECT_EQ(CameraModelInitialParams(kFOV, 100, 100, 100),
            (std::vector<double>{100, 100, 50, 50, 1e-2}));
  const std::vector<double> thin = CameraModelInitialParams(kThinPrismFisheye, 10, 20, 30);
  ASSERT_EQ(thin.size(), 12u);
  EXPECT_EQ(thin[0], 10);
  EXPECT_EQ(thin[1], 10);
  EXPECT_EQ(thin[2], 10);
  EXPECT_EQ(thin[3], 15);
  for (size_t i = 4; i < 12; ++i) EXPECT_EQ(thin[i], 0) << i;
  for (const Row& row : kColmapTable) {
    EXPECT_EQ(CameraModelInitialParams(row.id, 1, 2, 2).size(),
              static_cast<size_t>(row.num_params));
  }
}

TEST(CameraModels, ParseCameraParams) {
  EXPECT_EQ(ParseCameraParams(kPinhole, "500, 501.5,320 ,240"),
            (std::vector<double>{500, 501.5, 320, 240}));
  const std::string msg = ErrorText([] { ParseCameraParams(kPinhole, "500,500,320"); });
  EXPECT_NE(msg.find("PINHOLE"), std::string::npos) << msg;
  EXPECT_NE(msg.find("expects 4"), std::string::npos) << msg;
  EXPECT_NE(msg.find("3 were given"), std::string::npos) << msg;
  const std::string msg2 = ErrorText([] { ParseCameraParams(kOpenCV, ""); });
  EXPECT_NE(msg2.find("OPENCV expects 8"), std::string::npos) << msg2;
  EXPECT_THROW(ParseCameraParams(kSimpleRadial, "500,320,240,x"), Error);
  EXPECT_THROW(ParseCameraParams(kSimplePinhole, "500,nan,240"), Error);
  EXPECT_THROW(ParseCameraParams(kSimplePinhole, "500,320,240,0"), Error);
}

// ---------------------------------------------------------------------------------------
// Projection (COLMAP 3.8's WorldToImage / ImageToWorld)

struct ProjectionCase {
  int model_id;
  std::vector<double> params;  // distortion nonzero where the model has any
};
const std::vector<ProjectionCase> kProjectionCases = {
    {kSimplePinhole, {500, 320, 240}},
    {kPinhole, {500, 510, 320, 240}},
    {kSimpleRadial, {500, 320, 240, -0.03}},
    {kRadial, {500, 320, 240, -0.05, 0.01}},
    {kOpenCV, {500, 510, 320, 240, -0.05, 0.01, 0.001, -0.0005}},
    {kOpenCVFisheye, {500, 510, 320, 240, 0.02, -0.01, 0.002, -0.0005}},
    {kFullOpenCV, {500, 510, 320, 240, -0.05, 0.01, 0.001, -0.0005, 0.002, 0.01, -0.003, 0.001}},
    {kSimpleRadialFisheye, {500, 320, 240, 0.03}},
    {kRadialFisheye, {500, 320, 240, 0.03, -0.01}},
};

TEST(CameraModels, ProjectionSupport) {
  for (const ProjectionCase& c : kProjectionCases) {
    EXPECT_TRUE(CameraModelSupportsProjection(c.model_id)) << CameraModelIdToName(c.model_id);
    EXPECT_NO_THROW(CheckCameraModelProjection(c.model_id, c.params));
  }
  EXPECT_FALSE(CameraModelSupportsProjection(kFOV));
  EXPECT_FALSE(CameraModelSupportsProjection(kThinPrismFisheye));
  EXPECT_FALSE(CameraModelSupportsProjection(-1));
  EXPECT_FALSE(CameraModelSupportsProjection(kNumCameraModels));
  double x, y;
  const std::string fov =
      ErrorText([&] { CameraModelWorldToImage(kFOV, {1, 1, 1, 1, 0.1}, 0.1, 0.1, &x, &y); });
  EXPECT_NE(fov.find("FOV"), std::string::npos) << fov;
  const std::string count =
      ErrorText([&] { CameraModelImageToWorld(kPinhole, {500, 320, 240}, 1, 1, &x, &y); });
  EXPECT_NE(count.find("PINHOLE expects 4"), std::string::npos) << count;
  EXPECT_THROW(CameraModelWorldToImage(kOpenCV, {500, 500, 320, 240}, 0.1, 0.1, &x, &y), Error);
  EXPECT_THROW(CameraModelImageToWorld(42, {500, 320, 240}, 1, 1, &x, &y), Error);
  // The unchecked template gives NaN, not garbage, for a model without projection.
  const double fov_params[5] = {1, 1, 1, 1, 0.1};
  CameraModelWorldToImage(kFOV, fov_params, 0.1, 0.1, &x, &y);
  EXPECT_TRUE(std::isnan(x) && std::isnan(y));
}

TEST(CameraModels, WorldToImageKnownValues) {
  double x, y;
  // PINHOLE: x = fx u + cx, y = fy v + cy (cx, cy already in the pixel-centre convention).
  CameraModelWorldToImage(kPinhole, {500, 510, 320.5, 240.5}, 0.1, -0.2, &x, &y);
  EXPECT_DOUBLE_EQ(x, 500 * 0.1 + 320.5);
  EXPECT_DOUBLE_EQ(y, 510 * -0.2 + 240.5);
  CameraModelWorldToImage(kSimplePinhole, {500, 320, 240}, 0, 0, &x, &y);
  EXPECT_DOUBLE_EQ(x, 320);
  EXPECT_DOUBLE_EQ(y, 240);
  // SIMPLE_RADIAL: (u, v) (1 + k r^2).
  CameraModelWorldToImage(kSimpleRadial, {500, 320, 240, -0.03}, 0.1, 0.2, &x, &y);
  EXPECT_NEAR(x, 500 * 0.1 * (1 - 0.03 * 0.05) + 320, 1e-12);
  EXPECT_NEAR(y, 500 * 0.2 * (1 - 0.03 * 0.05) + 240, 1e-12);
  // RADIAL: 1 + k1 r^2 + k2 r^4.
  CameraModelWorldToImage(kRadial, {500, 320, 240, -0.05, 0.01}, 0.3, 0.4, &x, &y);
  EXPECT_NEAR(x, 500 * 0.3 * (1 - 0.05 * 0.25 + 0.01 * 0.0625) + 320, 1e-12);
  EXPECT_NEAR(y, 500 * 0.4 * (1 - 0.05 * 0.25 + 0.01 * 0.0625) + 240, 1e-12);
  // OPENCV: radial plus tangential 2 p1 u v + p2 (r^2 + 2 u^2), 2 p2 u v + p1 (r^2 + 2 v^2).
  const double u = 0.3, v = -0.1, r2 = u * u + v * v;
  const double k1 = -0.05, k2 = 0.01, p1 = 0.001, p2 = -0.0005;
  CameraModelWorldToImage(kOpenCV, {500, 510, 320, 240, k1, k2, p1, p2}, u, v, &x, &y);
  const double radial = 1 + k1 * r2 + k2 * r2 * r2;
  EXPECT_NEAR(x, 500 * (u * radial + 2 * p1 * u * v + p2 * (r2 + 2 * u * u)) + 320, 1e-12);
  EXPECT_NEAR(y, 510 * (v * radial + 2 * p2 * u * v + p1 * (r2 + 2 * v * v)) + 240, 1e-12);
  // OPENCV_FISHEYE with zero distortion is the equidistant projection: r -> atan(r).
  CameraModelWorldToImage(kOpenCVFisheye, {500, 500, 320, 240, 0, 0, 0, 0}, 0.6, 0.8, &x, &y);
  EXPECT_NEAR(x, 500 * 0.6 * std::atan(1.0) + 320, 1e-12);
  EXPECT_NEAR(y, 500 * 0.8 * std::atan(1.0) + 240, 1e-12);
  // FULL_OPENCV with only k4 (denominator 1 + k4 r^2).
  CameraModelWorldToImage(kFullOpenCV, {500, 500, 320, 240, 0, 0, 0, 0, 0, 0.1, 0, 0}, 0.3, 0.4,
                          &x, &y);
  EXPECT_NEAR(x, 500 * 0.3 / (1 + 0.1 * 0.25) + 320, 1e-12);
}

TEST(CameraModels, ImageToWorldInvertsWorldToImage) {
  for (const ProjectionCase& c : kProjectionCases) {
    const std::string name = CameraModelIdToName(c.model_id);
    double max_err = 0;
    for (double u = -0.6; u <= 0.6 + 1e-9; u += 0.05) {
      for (double v = -0.45; v <= 0.45 + 1e-9; v += 0.05) {
        double x, y, u2, v2;
        CameraModelWorldToImage(c.model_id, c.params, u, v, &x, &y);
        CameraModelImageToWorld(c.model_id, c.params, x, y, &u2, &v2);
        max_err = std::max({max_err, std::abs(u2 - u), std::abs(v2 - v)});
        // And pixels -> world -> pixels.
        double x2, y2;
        CameraModelWorldToImage(c.model_id, c.params, u2, v2, &x2, &y2);
        EXPECT_NEAR(x2, x, 1e-7) << name;
        EXPECT_NEAR(y2, y, 1e-7) << name;
      }
    }
    EXPECT_LT(max_err, 1e-9) << name;
  }
  // Distortion changes the point: the inverse is not just the pinhole one.
  double u, v;
  CameraModelImageToWorld(kSimpleRadial, {500, 320, 240, -0.03}, 620, 440, &u, &v);
  EXPECT_GT(std::abs(u - 0.6), 1e-4);
}

TEST(CameraModels, MeanFocalLength) {
  EXPECT_DOUBLE_EQ(CameraModelMeanFocalLength(kPinhole, {500, 510, 320, 240}), 505);
  EXPECT_DOUBLE_EQ(CameraModelMeanFocalLength(kSimpleRadial, {700, 320, 240, 0.1}), 700);
  EXPECT_DOUBLE_EQ(CameraModelMeanFocalLength(kFOV, {600, 610, 320, 240, 0.1}), 605);
  const std::string msg = ErrorText([] { CameraModelMeanFocalLength(kOpenCV, {500, 500}); });
  EXPECT_NE(msg.find("OPENCV expects 8"), std::string::npos) << msg;
  EXPECT_THROW(CameraModelMeanFocalLength(99, {1}), Error);
}

}  // namespace
}  // namespace hddnet
