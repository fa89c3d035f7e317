#pragma once
// The files of a localisation benchmark, read and written without COLMAP's headers:
// COLMAP models (text: cameras.txt, images.txt, points3D.txt; or binary: *.bin), VisualSfM
// NVM reference models (Aachen's aachen_cvpr2018_db.nvm), intrinsics lists (`name MODEL W H params...`, Aachen's
// database_intrinsics.txt and *_queries_with_intrinsics.txt) and pose files
// (`name qw qx qy qz tx ty tz`, the benchmark's submission format).
//
// Conventions (COLMAP's): poses are world-to-camera x_cam = R X + t, quaternions are
// (w, x, y, z); image points are in pixels with the upper-left pixel's centre at (0.5, 0.5).
// Every reader throws Error naming the file and the 1-based line of bad input.
#include <array>
#include <cstdint>
#include <limits>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "geometry/alignment.h"

namespace hddnet {

using point3D_t = uint64_t;
constexpr point3D_t kInvalidPoint3DId = std::numeric_limits<point3D_t>::max();

struct ModelCamera {
  uint32_t camera_id = 0;
  int model_id = 0;  // image/camera_models.h
  uint64_t width = 0, height = 0;
  std::vector<double> params;
};

struct ModelImage {
  uint32_t image_id = 0;
  std::string name;
  uint32_t camera_id = 0;
  CameraPose pose;
  // The image's 2D points as images.txt lists them, and the 3D point each observes
  // (kInvalidPoint3DId for none; "-1" in the file).
  std::vector<Eigen::Vector2d> points2D;
  std::vector<point3D_t> point3D_ids;
};

struct ModelPoint3D {
  point3D_t point3D_id = 0;
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  std::array<uint8_t, 3> color{0, 0, 0};
  double error = 0;  // mean reprojection error, pixels
  std::vector<std::pair<uint32_t, uint32_t>> track;  // (image_id, point2D_idx)
};

struct Reconstruction {
  std::map<uint32_t, ModelCamera> cameras;
  std::map<uint32_t, ModelImage> images;
  std::map<point3D_t, ModelPoint3D> points3D;

  // nullptr when no image has the name.
  const ModelImage* FindImageWithName(const std::string& name) const;
  // Throws Error naming `what` (e.g. the folder) when an image names a missing camera, a
  // 2D point names a missing 3D point, or a track names a missing image or 2D point.
  void CheckConsistency(const std::string& what) const;
};

// A COLMAP text model folder (cameras.txt, images.txt, points3D.txt; a missing or empty
// points3D.txt means no points). Checked with CheckConsistency.
Reconstruction ReadColmapTextModel(const std::string& dir);
// Writes the three files into `dir` (created), each atomically, in COLMAP's layout with
// its header comments; images without 2D points get the empty second line COLMAP expects.
void WriteColmapTextModel(const Reconstruction& reconstruction, const std::string& dir);
// A text or binary (cameras.bin, images.bin, points3D.bin, COLMAP's layout read natively)
// model folder. Checked with CheckConsistency; a truncated binary file is an error naming it.
Reconstruction ReadColmapModel(const std::string& dir);
// The registered images' poses of a model, by image name.
NamedPoses PosesOf(const Reconstruction& reconstruction);
// PosesOf(ReadColmapModel(dir)).
NamedPoses ReadModelPoses(const std::string& dir);

// One camera of an NVM_V3 file: `name focal qw qx qy qz cx cy cz radial 0`, where q is the
// world-to-camera rotation and c the camera centre, so t = -R c.
struct NvmCamera {
  std::string name;
  double focal_length = 0;
  double radial_distortion = 0;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  CameraPose pose;
};
// The cameras of the first model of an NVM_V3 file (the points are skipped: a reference
// model is triangulated anew from the features). Throws Error when the header is not
// NVM_V3, the camera count is wrong or a camera line is malformed.
std::vector<NvmCamera> ReadNvmCameras(const std::string& path);
// The first model of an NVM_V3 file with its points: images numbered from 1 in the file's
// order with their poses, points numbered from 1 with tracks (image id, feature index).
// It has no cameras (NVM gives no image sizes) and no 2D points, so it is not one for
// CheckConsistency; covisibility needs only the tracks (Aachen's SIFT model, as hloc uses
// it). Errors name the file and line (counts, measurement fields, camera indices).
Reconstruction ReadNvmModel(const std::string& path);
// Writes the cameras as an NVM_V3 file with no points (what ReadNvmCameras reads back:
// a reference model of known poses, as a benchmark ships it). Atomic.
void WriteNvmCameras(const std::string& path, const std::vector<NvmCamera>& cameras);

// One line of an intrinsics list: `name MODEL W H params...` (MODEL a COLMAP model name,
// the parameter count that model's).
struct ImageIntrinsics {
  std::string name;
  int model_id = 0;
  uint64_t width = 0, height = 0;
  std::vector<double> params;
};
// '#' comments and blank lines are skipped; a repeated name is an error.
std::vector<ImageIntrinsics> ReadIntrinsicsList(const std::string& path);
void WriteIntrinsicsList(const std::string& path, const std::vector<ImageIntrinsics>& list);

// Pose files: `name qw qx qy qz tx ty tz` per line (world-to-camera), in the given order.
using PoseList = std::vector<std::pair<std::string, CameraPose>>;
PoseList ReadPoseFile(const std::string& path);
// Written atomically, each number in the shortest form that reads back exactly (FormatDouble).
void WritePoseFile(const std::string& path, const PoseList& poses);

// Quaternion (w, x, y, z) of a rotation matrix with w >= 0, and back (normalised first).
Eigen::Vector4d RotationToQuaternion(const Eigen::Matrix3d& R);
Eigen::Matrix3d QuaternionToRotation(const Eigen::Vector4d& wxyz);

}  // namespace hddnet
