#include "image/camera_models.h"

#include <algorithm>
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

bool CameraModelSupportsProjection(int model_id) {
  switch (model_id) {
    case kSimplePinhole:
    case kPinhole:
    case kSimpleRadial:
    case kRadial:
    case kOpenCV:
    case kOpenCVFisheye:
    case kFullOpenCV:
    case kSimpleRadialFisheye:
    case kRadialFisheye:
      return true;
    default:
      return false;
  }
}

void CheckCameraModelProjection(int model_id, const std::vector<double>& params) {
  const ModelInfo& info = Info(model_id);
  HDDNET_CHECK(CameraModelSupportsProjection(model_id), "camera model ", info.name,
               " has no projection here (supported: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, "
               "RADIAL, OPENCV, OPENCV_FISHEYE, FULL_OPENCV, SIMPLE_RADIAL_FISHEYE, "
               "RADIAL_FISHEYE)");
  HDDNET_CHECK(static_cast<int>(params.size()) == info.num_params, "camera model ", info.name,
               " expects ", info.num_params, " parameters (", info.params_info, ") but ",
               params.size(), " were given");
}

void CameraModelWorldToImage(int model_id, const std::vector<double>& params, double u,
                             double v, double* x, double* y) {
  CheckCameraModelProjection(model_id, params);
  CameraModelWorldToImage(model_id, params.data(), u, v, x, y);
}

void CameraModelImageToWorld(int model_id, const std::vector<double>& params, double x,
                             double y, double* u, double* v) {
  CheckCameraModelProjection(model_id, params);
  const ModelInfo& info = Info(model_id);
  const double fx = params[0], fy = params[info.num_focal - 1];
  const double cx = params[info.num_focal], cy = params[info.num_focal + 1];
  // The distorted normalised coordinates; undistort by solving p + d(p) = p0 for p.
  const double u0 = (x - cx) / fx, v0 = (y - cy) / fy;
  *u = u0;
  *v = v0;
  if (model_id == kSimplePinhole || model_id == kPinhole) return;
  // Newton with a central-difference Jacobian, as COLMAP's IterativeUndistortion, but run
  // to convergence (COLMAP stops at a step of 1e-5, too coarse for a round trip at 1e-9).
  const auto distortion = [&](double a, double b, double* da, double* db) {
    camera_model_internal::Distortion(model_id, params.data(), a, b, da, db);
  };
  constexpr int kMaxIterations = 100;
  constexpr double kRelStep = 1e-6;
  double pu = u0, pv = v0;
  for (int it = 0; it < kMaxIterations; ++it) {
    const double hu = std::max(std::numeric_limits<double>::epsilon(), std::abs(kRelStep * pu));
    const double hv = std::max(std::numeric_limits<double>::epsilon(), std::abs(kRelStep * pv));
    double du, dv, du_ub, dv_ub, du_uf, dv_uf, du_vb, dv_vb, du_vf, dv_vf;
    distortion(pu, pv, &du, &dv);
    distortion(pu - hu, pv, &du_ub, &dv_ub);
    distortion(pu + hu, pv, &du_uf, &dv_uf);
    distortion(pu, pv - hv, &du_vb, &dv_vb);
    distortion(pu, pv + hv, &du_vf, &dv_vf);
    const double j00 = 1 + (du_uf - du_ub) / (2 * hu), j01 = (du_vf - du_vb) / (2 * hv);
    const double j10 = (dv_uf - dv_ub) / (2 * hu), j11 = 1 + (dv_vf - dv_vb) / (2 * hv);
    const double det = j00 * j11 - j01 * j10;
    if (!std::isfinite(det) || std::abs(det) < 1e-300) break;  // distortion folds here
    const double ru = pu + du - u0, rv = pv + dv - v0;
    const double su = (j11 * ru - j01 * rv) / det, sv = (-j10 * ru + j00 * rv) / det;
    if (!std::isfinite(su) || !std::isfinite(sv)) break;
    pu -= su;
    pv -= sv;
    const double scale = 1 + std::abs(pu) + std::abs(pv);
    if (std::abs(su) + std::abs(sv) <= 1e-15 * scale) break;
  }
  *u = pu;
  *v = pv;
}

double CameraModelMeanFocalLength(int model_id, const std::vector<double>& params) {
  const ModelInfo& info = Info(model_id);
  HDDNET_CHECK(static_cast<int>(params.size()) == info.num_params, "camera model ", info.name,
               " expects ", info.num_params, " parameters (", info.params_info, ") but ",
               params.size(), " were given");
  double sum = 0;
  for (int i = 0; i < info.num_focal; ++i) sum += params[i];
  return sum / info.num_focal;
}

}  // namespace hddnet
