#include "geometry/alignment.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <Eigen/Geometry>
#include <Eigen/SVD>

#include "geometry/nerf_transforms.h"
#include "sfm/model_analyzer.h"  // JsonString
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {

Similarity3 EstimateSimilarity(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst) {
  HDDNET_CHECK(src.cols() == dst.cols(), "EstimateSimilarity: ", src.cols(), " source and ",
               dst.cols(), " target points");
  HDDNET_CHECK(src.cols() >= 3, "EstimateSimilarity: need at least 3 points, got ", src.cols());
  const Eigen::Vector3d mu_s = src.rowwise().mean(), mu_d = dst.rowwise().mean();
  const Eigen::Matrix3Xd s = src.colwise() - mu_s, d = dst.colwise() - mu_d;
  const double var_s = s.squaredNorm() / src.cols();
  const Eigen::Matrix3d cov = d * s.transpose() / src.cols();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d sv = svd.singularValues();
  // Collinear (or coincident) sources leave the rotation about their line undetermined.
  HDDNET_CHECK(var_s > 0 && sv(1) > 1e-9 * std::max(1e-300, sv(0)),
               "EstimateSimilarity: the points are collinear or coincident");
  Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) S(2, 2) = -1;
  Similarity3 sim;
  sim.R = svd.matrixU() * S * svd.matrixV().transpose();
  sim.scale = (sv.asDiagonal() * S).trace() / var_s;
  sim.t = mu_d - sim.scale * sim.R * mu_s;
  return sim;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// atan2 of the quaternion keeps small angles exact (acos of the trace does not).
double RotationAngleDeg(const Eigen::Matrix3d& R) {
  const Eigen::Quaterniond q(R);
  return 2 * std::atan2(q.vec().norm(), std::abs(q.w())) * 180.0 / M_PI;
}

namespace {

// A half turn about the camera's optical axis, in camera coordinates.
const Eigen::Matrix3d kHalfTurnAboutZ = Eigen::Vector3d(-1, -1, 1).asDiagonal();

// The alignment's rotation: the chordal mean of R_gt^T R_est over the images, not a fit to
// the centres: cameras on an arc or a line leave the rotation about it undetermined by the
// centres, and a small centre error would then tilt every camera.
Eigen::Matrix3d MeanAlignmentRotation(const std::vector<std::string>& names,
                                      const NamedPoses& estimated,
                                      const NamedPoses& ground_truth) {
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  for (const auto& n : names) sum += ground_truth.at(n).R.transpose() * estimated.at(n).R;
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) D(2, 2) = -1;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

// sim maps the estimated world to the true one (X_gt = s R_a X_est + t_a), so the
// estimated camera's rotation in the true world is R_est * R_a^T; this is the rotation
// from the true camera's frame to the estimated one's.
Eigen::Matrix3d CameraFrameError(const CameraPose& est, const CameraPose& gt,
                                 const Eigen::Matrix3d& R_align) {
  return est.R * R_align.transpose() * gt.R.transpose();
}

}  // namespace

CameraPose TurnedInImagePlane(const CameraPose& pose) {
  CameraPose out;
  out.R = kHalfTurnAboutZ * pose.R;
  out.t = kHalfTurnAboutZ * pose.t;  // the centre -R^T t stays
  return out;
}

PoseErrors ComputePoseErrors(const NamedPoses& estimated, const NamedPoses& ground_truth_in) {
  PoseErrors e;
  e.num_ground_truth = static_cast<int>(ground_truth_in.size());
  std::vector<std::string> names;
  for (const auto& [name, pose] : estimated) {
    if (ground_truth_in.count(name)) names.push_back(name);
  }
  e.num_compared = static_cast<int>(names.size());
  HDDNET_CHECK(names.size() >= 3, "pose error needs at least 3 registered images with ground "
               "truth, got ", names.size());
  for (const auto& a : ground_truth_in)
    for (const auto& b : ground_truth_in)
      e.scene_size = std::max(e.scene_size, (a.second.Center() - b.second.Center()).norm());
  // Ground truth that matches its image only after a half turn about the optical axis
  // (Middlebury's gantry views (lat, lon) and (-lat, 180 + lon) are the same image turned by
  // 180 degrees; a copy whose images were turned upright without their cameras has that slip
  // for every such view) is compared turned, and named, so the slip does not read as a
  // 180-degree error. Pixels fix an image's orientation, so an estimate is never upside down.
  NamedPoses ground_truth = ground_truth_in;
  // Fewer than half turned leave this first alignment's rotation right: the mean of R_a and
  // of R_a's half turns about many axes has R_a as its polar factor.
  const Eigen::Matrix3d R_a = MeanAlignmentRotation(names, estimated, ground_truth);
  for (const auto& n : names) {
    const Eigen::Matrix3d E = CameraFrameError(estimated.at(n), ground_truth.at(n), R_a);
    if (RotationAngleDeg(kHalfTurnAboutZ * E) < kHalfTurnToleranceDeg) {
      ground_truth[n] = TurnedInImagePlane(ground_truth.at(n));
      e.turned_in_image_plane.push_back(n);
    }
  }
  Eigen::Matrix3Xd src(3, names.size()), dst(3, names.size());
  for (size_t i = 0; i < names.size(); ++i) {
    src.col(i) = estimated.at(names[i]).Center();
    dst.col(i) = ground_truth.at(names[i]).Center();
  }
  Similarity3 sim;
  // Again over the turned ground truth, where any was turned.
  sim.R = e.turned_in_image_plane.empty() ? R_a
                                          : MeanAlignmentRotation(names, estimated, ground_truth);
  // Scale and translation: least squares over the centres given that rotation.
  const Eigen::Vector3d mu_s = src.rowwise().mean(), mu_d = dst.rowwise().mean();
  const Eigen::Matrix3Xd rs = sim.R * (src.colwise() - mu_s);
  const Eigen::Matrix3Xd cd = dst.colwise() - mu_d;
  HDDNET_CHECK(rs.squaredNorm() > 0, "pose error: the registered camera centres coincide");
  sim.scale = (rs.array() * cd.array()).sum() / rs.squaredNorm();
  sim.t = mu_d - sim.scale * sim.R * mu_s;
  std::vector<double> pos, rot;
  for (size_t i = 0; i < names.size(); ++i) {
    const double p = (sim.Apply(src.col(i)) - dst.col(i)).norm();
    const double r = RotationAngleDeg(
        CameraFrameError(estimated.at(names[i]), ground_truth.at(names[i]), sim.R));
    e.position_errors[names[i]] = p;
    e.rotation_errors_deg[names[i]] = r;
    pos.push_back(p);
    rot.push_back(r);
  }
  e.median_position_error = Median(pos);
  e.median_relative_position_error = e.scene_size > 0 ? e.median_position_error / e.scene_size : 0;
  e.median_rotation_error_deg = Median(rot);
  e.max_rotation_error_deg = *std::max_element(rot.begin(), rot.end());
  return e;
}

StrechaCamera ReadStrechaCameraFile(const std::string& path) {
  std::istringstream in(ReadFileToString(path));
  std::vector<double> v;
  double x;
  while (in >> x) v.push_back(x);
  // K (9), distortion (3), R (9), C (3), W H (2).
  HDDNET_CHECK(v.size() >= 24, "camera file ", path, ": expected K, distortion, "
               "R and C (24 numbers), got ", v.size());
  StrechaCamera camera;
  camera.path = path;
  Eigen::Matrix3d Rcw;  // camera-to-world
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      camera.K(r, c) = v[3 * r + c];
      Rcw(r, c) = v[12 + 3 * r + c];
    }
  }
  const Eigen::Vector3d C(v[21], v[22], v[23]);
  HDDNET_CHECK(std::abs(Rcw.determinant() - 1) < 1e-3, "camera file ", path,
               ": R is not a rotation (det ", Rcw.determinant(), ")");
  camera.pose.R = Rcw.transpose();
  camera.pose.t = -camera.pose.R * C;
  if (v.size() >= 26) {
    camera.width = static_cast<int>(v[24]);
    camera.height = static_cast<int>(v[25]);
  }
  return camera;
}

std::map<std::string, StrechaCamera> ReadStrechaCameraFolder(const std::string& dir) {
  namespace fs = std::filesystem;
  HDDNET_CHECK(fs::is_directory(dir), "ground-truth camera folder ", dir, " does not exist");
  std::map<std::string, StrechaCamera> cameras;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string file = entry.path().filename().string();
    const std::string suffix = ".camera";
    if (file.size() <= suffix.size() || file.compare(file.size() - suffix.size(), suffix.size(), suffix))
      continue;
    cameras[file.substr(0, file.size() - suffix.size())] = ReadStrechaCameraFile(entry.path().string());
  }
  HDDNET_CHECK(!cameras.empty(), "no *.camera files in ", dir);
  return cameras;
}

NamedPoses ReadStrechaCameras(const std::string& dir) {
  NamedPoses poses;
  for (const auto& [name, camera] : ReadStrechaCameraFolder(dir)) poses[name] = camera.pose;
  return poses;
}

NamedPoses ReadColmapImagesText(const std::string& images_txt) {
  std::istringstream in(ReadFileToString(images_txt));
  NamedPoses poses;
  std::string line;
  int line_no = 0;
  bool expect_points = false;
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line[0] == '#') continue;
    if (expect_points) {  // the 2D points line (may be empty)
      expect_points = false;
      continue;
    }
    if (Trim(line).empty()) continue;
    std::istringstream ls(line);
    long id = 0, camera_id = 0;
    double qw, qx, qy, qz, tx, ty, tz;
    std::string name;
    HDDNET_CHECK(static_cast<bool>(ls >> id >> qw >> qx >> qy >> qz >> tx >> ty >> tz >> camera_id >> name),
                 images_txt, ":", line_no, ": expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME");
    CameraPose p;
    p.R = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
    p.t = Eigen::Vector3d(tx, ty, tz);
    poses[name] = p;
    expect_points = true;
  }
  return poses;
}

std::vector<MiddleburyCamera> ReadMiddleburyParFile(const std::string& path) {
  int count = -1;
  std::vector<MiddleburyCamera> out;
  ForEachDataLine(path, [&](const std::string& line, int line_number) {
    std::istringstream ls(line);
    if (count < 0) {
      HDDNET_CHECK(static_cast<bool>(ls >> count) && count > 0, path, ":", line_number,
                   ": expected the camera count");
      return;
    }
    MiddleburyCamera c;
    c.line_number = line_number;
    std::vector<double> v(21);
    ls >> c.name;
    for (double& x : v) ls >> x;
    HDDNET_CHECK(!ls.fail(), path, ":", line_number, ": expected 'name k11..k33 r11..r33 t1 t2 t3'");
    for (int r = 0; r < 3; ++r) {
      for (int k = 0; k < 3; ++k) {
        c.K(r, k) = v[3 * r + k];
        c.pose.R(r, k) = v[9 + 3 * r + k];
      }
    }
    HDDNET_CHECK(std::abs(c.pose.R.determinant() - 1) < 1e-3, path, ":", line_number,
                 ": R is not a rotation (det ", c.pose.R.determinant(), ")");
    c.pose.t = Eigen::Vector3d(v[18], v[19], v[20]);
    out.push_back(c);
  });
  HDDNET_CHECK(count > 0 && static_cast<int>(out.size()) == count, path, ": announces ", count,
               " cameras but lists ", out.size());
  return out;
}

GroundTruthFormat DetectGroundTruthFormat(const std::string& path) {
  namespace fs = std::filesystem;
  HDDNET_CHECK(fs::exists(path), "ground truth ", path, " does not exist");
  if (fs::is_regular_file(path)) {
    if (fs::path(path).extension() == ".json") return GroundTruthFormat::kNerfTransforms;
    // Middlebury's files start with the camera count; an images.txt with '#' comments or
    // an image line of ten fields.
    std::ifstream in(path);
    std::string line;
    while (std::getline(in, line) && line.find_first_not_of(" \t\r") == std::string::npos) {
    }
    std::istringstream ls(line);
    long count = -1;
    std::string rest;
    return (ls >> count) && count >= 0 && !(ls >> rest) ? GroundTruthFormat::kMiddleburyPar
                                                        : GroundTruthFormat::kColmapImagesText;
  }
  if (fs::exists(fs::path(path) / "images.txt") || fs::exists(fs::path(path) / "images.bin"))
    return GroundTruthFormat::kColmapModel;
  return GroundTruthFormat::kStrechaFolder;
}

NamedPoses ReadGroundTruthPoses(const std::string& path) {
  namespace fs = std::filesystem;
  switch (DetectGroundTruthFormat(path)) {
    case GroundTruthFormat::kMiddleburyPar: {
      NamedPoses poses;
      for (const MiddleburyCamera& c : ReadMiddleburyParFile(path)) poses[c.name] = c.pose;
      return poses;
    }
    case GroundTruthFormat::kColmapImagesText:
      return ReadColmapImagesText(path);
    case GroundTruthFormat::kColmapModel:
      HDDNET_CHECK(fs::is_regular_file(fs::path(path) / "images.txt"), "ground truth ", path,
                   " is a binary COLMAP model: convert it to text first (colmap model_converter "
                   "--input_path ", path, " --output_path DIR --output_type TXT)");
      return ReadColmapImagesText((fs::path(path) / "images.txt").string());
    case GroundTruthFormat::kNerfTransforms: {
      NamedPoses poses;
      for (const NerfCamera& c : ReadNerfTransforms(path)) poses[c.name] = c.pose;
      return poses;
    }
    case GroundTruthFormat::kStrechaFolder:
      break;
  }
  return ReadStrechaCameras(path);
}

std::string PoseErrorsToJson(const PoseErrors& e, int indent) {
  const std::string pad(indent, ' ');
  const std::string close(indent >= 2 ? indent - 2 : 0, ' ');
  std::ostringstream o;
  o.precision(8);
  o << "{\n"
    << pad << "\"num_ground_truth\": " << e.num_ground_truth << ",\n"
    << pad << "\"num_compared\": " << e.num_compared << ",\n"
    << pad << "\"scene_size\": " << e.scene_size << ",\n"
    << pad << "\"median_position_error\": " << e.median_position_error << ",\n"
    << pad << "\"median_relative_position_error\": " << e.median_relative_position_error << ",\n"
    << pad << "\"median_rotation_error_deg\": " << e.median_rotation_error_deg << ",\n"
    << pad << "\"max_rotation_error_deg\": " << e.max_rotation_error_deg << ",\n"
    << pad << "\"ground_truth_turned_in_image_plane\": [";
  for (size_t i = 0; i < e.turned_in_image_plane.size(); ++i)
    o << (i ? ", " : "") << JsonString(e.turned_in_image_plane[i]);
  o << "],\n" << pad << "\"per_image\": {";
  // Per image: which cameras carry the median (names are image file names: escaped).
  bool first = true;
  for (const auto& [name, position_error] : e.position_errors) {
    const auto r = e.rotation_errors_deg.find(name);
    o << (first ? "\n" : ",\n") << pad << "  " << JsonString(name)
      << ": {\"position_error\": " << position_error
      << ", \"rotation_error_deg\": " << (r == e.rotation_errors_deg.end() ? 0.0 : r->second)
      << "}";
    first = false;
  }
  o << (first ? "" : "\n" + pad) << "}\n" << close << "}";
  return o.str();
}

}  // namespace hddnet
