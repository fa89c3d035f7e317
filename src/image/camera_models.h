#pragma once
// COLMAP 3.8's camera models: ids, names and parameter counts exactly as in COLMAP's
// src/base/camera_models.h, so that the `model` and `params` columns we write into a
// database mean the same thing to `colmap mapper`.
#include <cmath>
#include <cstddef>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>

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

// ---------------------------------------------------------------------------------------
// Projection, exactly as COLMAP 3.8's WorldToImage / ImageToWorld (src/base/camera_models.h).
// (u, v) = (X / Z, Y / Z) are normalised camera coordinates; (x, y) are pixels with the
// centre of the upper-left pixel at (0.5, 0.5), the convention cx, cy already use.

// True for the models with a projection here: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL,
// RADIAL, OPENCV, OPENCV_FISHEYE, FULL_OPENCV, SIMPLE_RADIAL_FISHEYE and RADIAL_FISHEYE
// (not FOV, THIN_PRISM_FISHEYE). False for unknown ids.
bool CameraModelSupportsProjection(int model_id);

// Throws Error naming the model when it has no projection or when params does not hold
// its number of parameters. The checked entry points below call it.
void CheckCameraModelProjection(int model_id, const std::vector<double>& params);

namespace camera_model_internal {

// COLMAP's Distortion(extra_params, u, v, &du, &dv): the offset added to the undistorted
// normalised coordinates. Plain templates so that Ceres can differentiate them (Jets find
// sqrt / atan by argument-dependent lookup).
template <typename T>
void RadialDistortion(const T k1, const T k2, const T& u, const T& v, T* du, T* dv) {
  const T r2 = u * u + v * v;
  const T radial = k1 * r2 + k2 * r2 * r2;
  *du = u * radial;
  *dv = v * radial;
}

template <typename T>
void OpenCVDistortion(const T* extra, const T& u, const T& v, T* du, T* dv) {
  const T k1 = extra[0], k2 = extra[1], p1 = extra[2], p2 = extra[3];
  const T u2 = u * u, uv = u * v, v2 = v * v;
  const T r2 = u2 + v2;
  const T radial = k1 * r2 + k2 * r2 * r2;
  *du = u * radial + T(2) * p1 * uv + p2 * (r2 + T(2) * u2);
  *dv = v * radial + T(2) * p2 * uv + p1 * (r2 + T(2) * v2);
}

template <typename T>
void FullOpenCVDistortion(const T* extra, const T& u, const T& v, T* du, T* dv) {
  const T k1 = extra[0], k2 = extra[1], p1 = extra[2], p2 = extra[3];
  const T k3 = extra[4], k4 = extra[5], k5 = extra[6], k6 = extra[7];
  const T u2 = u * u, uv = u * v, v2 = v * v;
  const T r2 = u2 + v2, r4 = r2 * r2, r6 = r4 * r2;
  const T radial = (T(1) + k1 * r2 + k2 * r4 + k3 * r6) / (T(1) + k4 * r2 + k5 * r4 + k6 * r6);
  *du = u * radial + T(2) * p1 * uv + p2 * (r2 + T(2) * u2) - u;
  *dv = v * radial + T(2) * p2 * uv + p1 * (r2 + T(2) * v2) - v;
}

// The equidistant fisheye models: theta_d = theta (1 + k1 theta^2 + ... + k4 theta^8),
// theta = atan(r); num_k of the k's are used (1, 2 or 4).
template <typename T>
void FisheyeDistortion(const T* k, int num_k, const T& u, const T& v, T* du, T* dv) {
  using std::atan;
  using std::sqrt;
  const T r = sqrt(u * u + v * v);
  if (r > T(std::numeric_limits<double>::epsilon())) {
    const T theta = atan(r);
    const T theta2 = theta * theta;
    T poly = T(1), power = theta2;
    for (int i = 0; i < num_k; ++i) {
      poly += k[i] * power;
      power *= theta2;
    }
    const T thetad = theta * poly;
    *du = u * thetad / r - u;
    *dv = v * thetad / r - v;
  } else {
    *du = T(0);
    *dv = T(0);
  }
}

// Distortion offset of any supported model, given its full parameter vector; false for a
// model without projection.
template <typename T>
bool Distortion(int model_id, const T* params, const T& u, const T& v, T* du, T* dv) {
  switch (model_id) {
    case kSimplePinhole:
    case kPinhole:
      *du = T(0);
      *dv = T(0);
      return true;
    case kSimpleRadial: RadialDistortion(params[3], T(0), u, v, du, dv); return true;
    case kRadial: RadialDistortion(params[3], params[4], u, v, du, dv); return true;
    case kOpenCV: OpenCVDistortion(params + 4, u, v, du, dv); return true;
    case kOpenCVFisheye: FisheyeDistortion(params + 4, 4, u, v, du, dv); return true;
    case kFullOpenCV: FullOpenCVDistortion(params + 4, u, v, du, dv); return true;
    case kSimpleRadialFisheye: FisheyeDistortion(params + 3, 1, u, v, du, dv); return true;
    case kRadialFisheye: FisheyeDistortion(params + 3, 2, u, v, du, dv); return true;
    default: return false;
  }
}

}  // namespace camera_model_internal

// Normalised camera coordinates (u, v) to pixels (x, y), distortion included: COLMAP's
// x = fx * (u + du) + cx. `params` holds CameraModelNumParams(model_id) values. Unchecked
// and inline (Ceres calls it with Jets): the caller must have checked
// CameraModelSupportsProjection (or called CheckCameraModelProjection); for a model
// without projection x and y are set to NaN.
template <typename T>
void CameraModelWorldToImage(int model_id, const T* params, const T& u, const T& v, T* x,
                             T* y) {
  T du, dv;
  if (!camera_model_internal::Distortion(model_id, params, u, v, &du, &dv)) {
    *x = T(std::numeric_limits<double>::quiet_NaN());
    *y = T(std::numeric_limits<double>::quiet_NaN());
    return;
  }
  // Models with one focal length: f, cx, cy, ...; with two: fx, fy, cx, cy, ...
  const bool one_focal = model_id == kSimplePinhole || model_id == kSimpleRadial ||
                         model_id == kRadial || model_id == kSimpleRadialFisheye ||
                         model_id == kRadialFisheye;
  const T& fx = params[0];
  const T& fy = one_focal ? params[0] : params[1];
  const T& cx = one_focal ? params[1] : params[2];
  const T& cy = one_focal ? params[2] : params[3];
  *x = fx * (u + du) + cx;
  *y = fy * (v + dv) + cy;
}

// Checked entry point: throws Error (CheckCameraModelProjection) on an unsupported model
// or a wrong parameter count.
void CameraModelWorldToImage(int model_id, const std::vector<double>& params, double u,
                             double v, double* x, double* y);

// Pixels to normalised camera coordinates: removes cx, cy and the focal length, then the
// distortion by Newton iteration on u + du(u, v) = u_distorted (COLMAP's
// IterativeUndistortion, run to convergence). Throws Error like the checked
// CameraModelWorldToImage.
void CameraModelImageToWorld(int model_id, const std::vector<double>& params, double x,
                             double y, double* u, double* v);

// The mean of the focal-length parameters (f, or (fx + fy) / 2), for every model. Throws
// Error for an unknown model or a wrong parameter count.
double CameraModelMeanFocalLength(int model_id, const std::vector<double>& params);

// Eigen forms of the checked entry points.
inline Eigen::Vector2d CameraModelWorldToImage(int model_id, const std::vector<double>& params,
                                               const Eigen::Vector2d& uv) {
  Eigen::Vector2d xy;
  CameraModelWorldToImage(model_id, params, uv.x(), uv.y(), &xy.x(), &xy.y());
  return xy;
}
inline Eigen::Vector2d CameraModelImageToWorld(int model_id, const std::vector<double>& params,
                                               const Eigen::Vector2d& xy) {
  Eigen::Vector2d uv;
  CameraModelImageToWorld(model_id, params, xy.x(), xy.y(), &uv.x(), &uv.y());
  return uv;
}

}  // namespace hddnet
