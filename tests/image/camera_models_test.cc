#include "image/camera_models.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <functional>

#include "util/error.h"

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

std::string ErrorText(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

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

}  // namespace
}  // namespace hddnet
