#pragma once
// Ground truth from a NeRF transforms.json (instant-ngp, nerfstudio, the NeRF synthetic
// scenes): camera-to-world matrices in OpenGL's camera axes, and pinhole intrinsics with
// optional OpenCV distortion, global or per frame.
#include <string>
#include <vector>

#include <Eigen/Core>

#include "geometry/alignment.h"

namespace hddnet {

struct NerfCamera {
  // The frame's file_path without its folders (COLMAP names images by their path under
  // --image_path, which for these layouts is the images/ folder): "./images/0001.jpg" ->
  // "0001.jpg". A file_path without an extension stays without one.
  std::string name;
  // fl_x, fl_y, cx, cy in COLMAP's pixel convention (instant-ngp's colmap2nerf copies them
  // from COLMAP). Focal lengths from camera_angle_x / _y when fl_x / fl_y are absent; cx,
  // cy default to the image centre.
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0;  // OpenCV's radial-tangential model
  int width = 0, height = 0;             // w, h; 0 when the file has neither
  // COLMAP's world-to-camera pose: the file's camera-to-world matrix with the camera's y
  // and z axes flipped (OpenGL looks down -z with y up; COLMAP looks down +z with y down).
  CameraPose pose;
};

// Every frame, in file order. Throws Error naming the file (and the frame) on bad input:
// not JSON, no frames, a transform_matrix that is not 4x4 or whose rotation is not one,
// a repeated name, no focal length.
std::vector<NerfCamera> ReadNerfTransforms(const std::string& path);

// The camera of a COLMAP-convention pose as transforms.json writes it (camera-to-world,
// OpenGL axes), the inverse of the reader's conversion: for writers and tests.
Eigen::Matrix4d NerfTransformMatrix(const CameraPose& pose);

}  // namespace hddnet
