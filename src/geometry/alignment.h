#pragma once
// Pose error of a reconstruction against ground-truth cameras: a similarity transform maps
// the reconstruction onto the truth, then per camera the position error (as a fraction of
// the scene size) and the rotation error (degrees).
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace hddnet {

// A camera pose, COLMAP's convention: world-to-camera x_cam = R * X + t.
struct CameraPose {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::Vector3d Center() const { return -R.transpose() * t; }
};
using NamedPoses = std::map<std::string, CameraPose>;  // by image name

// dst ~ scale * R * src + t.
struct Similarity3 {
  double scale = 1;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::Vector3d Apply(const Eigen::Vector3d& x) const { return scale * R * x + t; }
};

// Least-squares similarity (Umeyama 1991) from columns of src to columns of dst. Throws
// Error with fewer than 3 points or when the source points are (nearly) collinear.
Similarity3 EstimateSimilarity(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst);

// Median of the values (mean of the middle two for an even count; 0 when empty).
double Median(std::vector<double> values);
// Angle of a rotation matrix, degrees in [0, 180].
double RotationAngleDeg(const Eigen::Matrix3d& R);

struct PoseErrors {
  int num_ground_truth = 0;
  int num_compared = 0;  // estimated images that have ground truth
  // Scene size: the largest distance between two ground-truth camera centres.
  double scene_size = 0;
  double median_position_error = 0;           // ground-truth units
  double median_relative_position_error = 0;  // median_position_error / scene_size
  double median_rotation_error_deg = 0;
  double max_rotation_error_deg = 0;
  std::map<std::string, double> position_errors, rotation_errors_deg;  // per image
  // Images whose ground truth matched only turned by 180 degrees about the optical axis
  // (and was compared turned): see ComputePoseErrors.
  std::vector<std::string> turned_in_image_plane;
};

// A ground-truth camera within this many degrees of the estimate turned by 180 degrees
// about its optical axis is taken as turned (a real pose error is a few degrees at most).
inline constexpr double kHalfTurnToleranceDeg = 20.0;

// The same camera centre, turned by 180 degrees about the optical axis: the camera of the
// image rotated by 180 degrees in its plane (about the principal point).
CameraPose TurnedInImagePlane(const CameraPose& pose);

// Aligns `estimated` to `ground_truth` by a similarity over their common images -- the
// rotation from the camera orientations (chordal mean), scale and translation by least
// squares over the camera centres -- and measures the errors. Ground truth that matches an
// image only turned by 180 degrees in its plane (Middlebury's gantry convention) is compared
// turned and listed in turned_in_image_plane. Throws Error with fewer than 3 common images.
PoseErrors ComputePoseErrors(const NamedPoses& estimated, const NamedPoses& ground_truth);

// Ground-truth readers.
// Strecha et al.'s `<image name>.camera` files in `dir` (K, distortion, camera-to-world R,
// centre C, size): the pose is R_wc = R^T, t = -R^T C.
NamedPoses ReadStrechaCameras(const std::string& dir);
// One Strecha camera file with its intrinsics: K (pixel convention as the file gives it),
// the image size and the pose. Throws Error naming the file on bad input.
struct StrechaCamera {
  std::string path;  // the file it was read from
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  int width = 0, height = 0;  // 0 when the file has no size line
  CameraPose pose;
};
StrechaCamera ReadStrechaCameraFile(const std::string& path);
// Every <image name>.camera file of `dir`, by image name. Throws Error when the folder is
// missing or holds none.
std::map<std::string, StrechaCamera> ReadStrechaCameraFolder(const std::string& dir);
// One camera of a Middlebury multi-view parameter file (*_par.txt: the camera count, then
// `name k11..k33 r11..r33 t1 t2 t3` per line, P = K [R | t]).
struct MiddleburyCamera {
  std::string name;
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  CameraPose pose;
  int line_number = 0;  // in the file, for messages about the camera
};
// The file's cameras in file order. Throws Error naming the file and line on bad input.
std::vector<MiddleburyCamera> ReadMiddleburyParFile(const std::string& path);
// A COLMAP text model's images.txt (IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, then a
// line of points per image). Throws Error naming the file and line on bad input.
NamedPoses ReadColmapImagesText(const std::string& images_txt);

// What a ground-truth path holds, by one set of rules for every reader of ground truth
// (model_analyzer, set_intrinsics, localization_split, localization_evaluator):
//  - a file named *.json: a NeRF transforms.json (geometry/nerf_transforms.h);
//  - a file whose first line is a number alone: a Middlebury parameter file (*_par.txt);
//  - any other file: a COLMAP images.txt (poses only);
//  - a folder with images.txt or images.bin: a COLMAP model (text or binary);
//  - any other folder: Strecha *.camera files.
// Throws Error naming the path when it does not exist.
enum class GroundTruthFormat {
  kMiddleburyPar,
  kColmapImagesText,
  kColmapModel,
  kStrechaFolder,
  kNerfTransforms
};
GroundTruthFormat DetectGroundTruthFormat(const std::string& path);

// Ground-truth poses from `path` (DetectGroundTruthFormat). A binary COLMAP model is an
// error that says how to convert it (poses only need its text form here; the readers with
// intrinsics, localization/benchmark_split.h, read both).
NamedPoses ReadGroundTruthPoses(const std::string& path);

// JSON object of the summary values and, under "per_image", each image's errors.
std::string PoseErrorsToJson(const PoseErrors& e, int indent = 2);

}  // namespace hddnet
