#include "image/camera_models.h"

#include <cmath>

#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace {

struct ModelInfo {
  const char* name;
  int num_params;
  const char* params_info;
  int num_focal;  // leading focal-length slots (1 or 2); cx, cy follow them
};

// Indexed by model id; must stay in COLMAP's order.
const ModelInfo kModels[kNumCameraModels] = {
    {"SIMPLE_PINHOLE", 3, "f, cx, cy", 1},
    {"PINHOLE", 4, "fx, fy, cx, cy", 2},
    {"SIMPLE_RADIAL", 4, "f, cx, cy, k", 1},
    {"RADIAL", 5, "f, cx, cy, k1, k2", 1},
    {"OPENCV", 8, "fx, fy, cx, cy, k1, k2, p1, p2", 2},
    {"OPENCV_FISHEYE", 8, "fx, fy, cx, cy, k1, k2, k3, k4", 2},
    {"FULL_OPENCV", 12, "fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6", 2},
    {"FOV", 5, "fx, fy, cx, cy, omega", 2},
    {"SIMPLE_RADIAL_FISHEYE", 4, "f, cx, cy, k", 1},
    {"RADIAL_FISHEYE", 5, "f, cx, cy, k1, k2", 1},
    {"THIN_PRISM_FISHEYE", 12, "fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, sx1, sy1", 2},
};

const ModelInfo& Info(int model_id) {
  HDDNET_CHECK(ExistsCameraModelWithId(model_id), "unknown camera model id ", model_id,
               " (valid ids are 0..", kNumCameraModels - 1, ")");
  return kModels[model_id];
}

}  // namespace

bool ExistsCameraModelWithId(int model_id) {
  return model_id >= 0 && model_id < kNumCameraModels;
}

std::string CameraModelNames() {
  std::string out;
  for (int i = 0; i < kNumCameraModels; ++i) {
    if (i > 0) out += ", ";
    out += kModels[i].name;
  }
  return out;
}

int CameraModelNameToId(const std::string& name) {
  // Exact, case-sensitive match, as COLMAP does.
  for (int i = 0; i < kNumCameraModels; ++i) {
    if (name == kModels[i].name) return i;
  }
  throw Error(Msg("unknown camera model '", name, "'; valid models are: ", CameraModelNames()));
}

std::string CameraModelIdToName(int model_id) { return Info(model_id).name; }

int CameraModelNumParams(int model_id) { return Info(model_id).num_params; }

std::string CameraModelParamsInfo(int model_id) { return Info(model_id).params_info; }

std::vector<double> CameraModelInitialParams(int model_id, double focal, size_t width,
                                             size_t height) {
  const ModelInfo& info = Info(model_id);
  std::vector<double> params(info.num_params, 0.0);
  for (int i = 0; i < info.num_focal; ++i) params[i] = focal;
  params[info.num_focal] = width / 2.0;
  params[info.num_focal + 1] = height / 2.0;
  if (model_id == kFOV) params[4] = 1e-2;
  return params;
}

std::vector<double> ParseCameraParams(int model_id, const std::string& text) {
  const ModelInfo& info = Info(model_id);
  const std::vector<double> params = ParseDoubleList(text, "camera_params");
  HDDNET_CHECK(static_cast<int>(params.size()) == info.num_params, "camera_params '", text,
               "': camera model ", info.name, " expects ", info.num_params, " parameters (",
               info.params_info, ") but ", params.size(), " were given");
  for (const double p : params) {
    HDDNET_CHECK(std::isfinite(p), "camera_params '", text, "': values must be finite");
  }
  return params;
}

}  // namespace hddnet
