#pragma once
// COLMAP 3.8's camera models: ids, names and parameter counts exactly as in COLMAP's
// src/base/camera_models.h, so that the `model` and `params` columns we write into a
// database mean the same thing to `colmap mapper`.
#include <cstddef>
#include <string>
#include <vector>

namespace hddnet {

// Ids in COLMAP's order. They are stored as integers in the database: never renumber.
enum CameraModelId : int {
  kSimplePinhole = 0,        // f, cx, cy
  kPinhole = 1,              // fx, fy, cx, cy
  kSimpleRadial = 2,         // f, cx, cy, k
  kRadial = 3,               // f, cx, cy, k1, k2
  kOpenCV = 4,               // fx, fy, cx, cy, k1, k2, p1, p2
  kOpenCVFisheye = 5,        // fx, fy, cx, cy, k1, k2, k3, k4
  kFullOpenCV = 6,           // fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6
  kFOV = 7,                  // fx, fy, cx, cy, omega
  kSimpleRadialFisheye = 8,  // f, cx, cy, k
  kRadialFisheye = 9,        // f, cx, cy, k1, k2
  kThinPrismFisheye = 10,    // fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, sx1, sy1
};
constexpr int kNumCameraModels = 11;

bool ExistsCameraModelWithId(int model_id);
// Throws Error listing the valid names.
int CameraModelNameToId(const std::string& name);
// Throws Error for an unknown id.
std::string CameraModelIdToName(int model_id);
int CameraModelNumParams(int model_id);
// Human-readable parameter order, e.g. "f, cx, cy, k" (COLMAP's params_info).
std::string CameraModelParamsInfo(int model_id);
// All valid names in id order, comma-separated (for help texts and errors).
std::string CameraModelNames();

// COLMAP's CameraModelInitializeParams: every focal slot = focal, cx = width / 2,
// cy = height / 2, distortion 0 -- except FOV, whose omega starts at 1e-2 as in COLMAP
// (omega = 0 is a removable singularity of its distortion function).
std::vector<double> CameraModelInitialParams(int model_id, double focal, size_t width,
                                             size_t height);

// Parses "fx, fy, cx, cy" (comma-separated, COLMAP's --ImageReader.camera_params).
// Throws Error naming the model and the expected count when the count is wrong, and on
// non-numeric or non-finite values.
std::vector<double> ParseCameraParams(int model_id, const std::string& text);

}  // namespace hddnet
