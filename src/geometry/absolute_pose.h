#pragma once
// Absolute pose of a calibrated camera from 2D-3D correspondences: P3P (minimal solver)
// inside LO-RANSAC, then a robust refinement of the pose on the inliers with Ceres, the
// intrinsics fixed -- what `colmap image_registrator` does for one image, natively, so the
// localiser needs no subprocess per query.
//
// Conventions (COLMAP's): pose world-to-camera x_cam = R X + t; image points in pixels
// with the centre of the upper-left pixel at (0.5, 0.5); the camera is one of COLMAP's
// models (image/camera_models.h), distortion included.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "geometry/alignment.h"

namespace hddnet {

// COLMAP 3.8's Mapper.abs_pose_* defaults where it has one.
struct AbsolutePoseOptions {
  double max_error = 12;        // pixels (RANSAC inlier threshold on the reprojection error)
  double confidence = 0.99999;  // RANSAC stops when this sure of having the best model
  int min_num_trials = 100;
  int max_num_trials = 10000;
  int min_num_inliers = 30;       // fewer: no pose (success false)
  double min_inlier_ratio = 0.25; // lower: no pose
  bool local_optimization = true; // LO-RANSAC: re-estimate from the inliers of each new best
  uint32_t seed = 1;              // the same inputs and seed give the same pose
  // Refinement: robust loss on the reprojection error (pixels).
  std::string loss = "cauchy";    // "cauchy", "huber" or "trivial"
  double loss_scale = 1;          // pixels
  int max_refinement_iterations = 100;
  bool refine = true;
  void Check() const;  // throws Error naming the bad option
};

struct AbsolutePoseResult {
  bool success = false;
  CameraPose pose;                // world-to-camera
  std::vector<char> inlier_mask;  // per correspondence, after refinement
  int num_inliers = 0;
  int num_trials = 0;             // RANSAC iterations run
  double mean_inlier_error = 0;   // pixels, after refinement
};

// Minimal solver: the poses (at most 4) that map the three world points onto the three
// unit bearing vectors (camera frame, z forward). Degenerate input (collinear points,
// parallel bearings) gives no solution, never NaN.
std::vector<CameraPose> SolveP3P(const std::array<Eigen::Vector3d, 3>& bearings,
                                 const std::array<Eigen::Vector3d, 3>& points3D);

// Reprojection error (pixels) of X under the pose and camera; +infinity when X is not in
// front of the camera.
double ReprojectionError(int camera_model_id, const std::vector<double>& camera_params,
                         const CameraPose& pose, const Eigen::Vector2d& point2D,
                         const Eigen::Vector3d& point3D);

// LO-RANSAC P3P on the correspondences (points2D[i] <-> points3D[i]), then Refine. Throws
// Error when the sizes differ or the camera model has no projection (see
// CameraModelSupportsProjection); fewer than 4 correspondences or too few inliers give
// success = false.
AbsolutePoseResult EstimateAbsolutePose(int camera_model_id, const std::vector<double>& camera_params,
                                        const std::vector<Eigen::Vector2d>& points2D,
                                        const std::vector<Eigen::Vector3d>& points3D,
                                        const AbsolutePoseOptions& options);

// Minimises the robust reprojection error of the correspondences with inlier_mask set,
// over the pose only (Ceres, angle-axis + translation). Returns false (pose unchanged)
// when Ceres reports no usable solution or fewer than 3 inliers are given.
bool RefineAbsolutePose(int camera_model_id, const std::vector<double>& camera_params,
                        const std::vector<Eigen::Vector2d>& points2D,
                        const std::vector<Eigen::Vector3d>& points3D,
                        const std::vector<char>& inlier_mask, const AbsolutePoseOptions& options,
                        CameraPose* pose);

}  // namespace hddnet
