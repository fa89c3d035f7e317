#include "geometry/nerf_transforms.h"

#include <cmath>
#include <filesystem>
#include <set>
#include <sstream>

#include <Eigen/LU>
#include <boost/property_tree/json_parser.hpp>
#include <boost/property_tree/ptree.hpp>

#include "util/error.h"

namespace hddnet {

namespace pt = boost::property_tree;

namespace {

// OpenGL camera axes (x right, y up, looking down -z) to COLMAP's (x right, y down,
// looking down +z): flip y and z.
const Eigen::Matrix3d kGlToColmap = Eigen::Vector3d(1, -1, -1).asDiagonal();

// A frame's own value, else the file's, else `fallback`.
double Value(const pt::ptree& frame, const pt::ptree& root, const std::string& key,
             double fallback) {
  if (const auto v = frame.get_optional<double>(key)) return *v;
  if (const auto v = root.get_optional<double>(key)) return *v;
  return fallback;
}

}  // namespace

Eigen::Matrix4d NerfTransformMatrix(const CameraPose& pose) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = pose.R.transpose() * kGlToColmap;
  m.topRightCorner<3, 1>() = pose.Center();
  return m;
}

std::vector<NerfCamera> ReadNerfTransforms(const std::string& path) {
  pt::ptree root;
  try {
    pt::read_json(path, root);
  } catch (const pt::json_parser_error& e) {
    throw Error(Msg(path, ":", e.line(), ": not a NeRF transforms.json (", e.message(), ")"));
  }
  const auto frames = root.get_child_optional("frames");
  HDDNET_CHECK(frames && !frames->empty(), path, ": no \"frames\" (a NeRF transforms.json lists "
               "its images there, each with \"file_path\" and \"transform_matrix\")");
  std::vector<NerfCamera> out;
  std::set<std::string> names;
  int index = 0;
  for (const auto& [unused_key, frame] : *frames) {
    const std::string where = Msg(path, ": frame ", index++);
    const auto file = frame.get_optional<std::string>("file_path");
    HDDNET_CHECK(file && !file->empty(), where, ": no \"file_path\"");
    NerfCamera c;
    c.name = std::filesystem::path(*file).filename().string();
    HDDNET_CHECK(names.insert(c.name).second, where, ": image name '", c.name,
                 "' repeats an earlier frame's");
    // transform_matrix: 4 rows of 4 numbers.
    const auto rows = frame.get_child_optional("transform_matrix");
    HDDNET_CHECK(rows && rows->size() == 4, where, " (", *file,
                 "): \"transform_matrix\" must be 4 rows of 4 numbers");
    Eigen::Matrix4d m;
    int r = 0;
    for (const auto& [k1, row] : *rows) {
      HDDNET_CHECK(row.size() == 4, where, " (", *file, "): transform_matrix row ", r,
                   " has ", row.size(), " numbers, not 4");
      int col = 0;
      for (const auto& [k2, v] : row) {
        try {
          m(r, col++) = v.get_value<double>();
        } catch (const pt::ptree_bad_data&) {
          throw Error(Msg(where, " (", *file, "): transform_matrix has a value that is not a number"));
        }
      }
      ++r;
    }
    const Eigen::Matrix3d R_c2w_gl = m.topLeftCorner<3, 3>();
    HDDNET_CHECK(std::abs(R_c2w_gl.determinant() - 1) < 1e-3 &&
                     (R_c2w_gl.transpose() * R_c2w_gl - Eigen::Matrix3d::Identity()).norm() < 1e-3,
                 where, " (", *file, "): transform_matrix's rotation is not a rotation (det ",
                 R_c2w_gl.determinant(), "; a scaled world is fine, a scaled rotation is not)");
    const Eigen::Matrix3d R_c2w = R_c2w_gl * kGlToColmap;
    c.pose.R = R_c2w.transpose();
    c.pose.t = -c.pose.R * m.topRightCorner<3, 1>();
    c.width = static_cast<int>(Value(frame, root, "w", 0));
    c.height = static_cast<int>(Value(frame, root, "h", 0));
    double fx = Value(frame, root, "fl_x", 0), fy = Value(frame, root, "fl_y", 0);
    const double ax = Value(frame, root, "camera_angle_x", 0);
    const double ay = Value(frame, root, "camera_angle_y", 0);
    if (fx <= 0 && ax > 0 && c.width > 0) fx = 0.5 * c.width / std::tan(0.5 * ax);
    if (fy <= 0 && ay > 0 && c.height > 0) fy = 0.5 * c.height / std::tan(0.5 * ay);
    if (fy <= 0) fy = fx;
    if (fx <= 0) fx = fy;
    HDDNET_CHECK(fx > 0, where, " (", *file, "): no focal length (\"fl_x\", \"fl_y\", or "
                 "\"camera_angle_x\" with \"w\")");
    c.K << fx, 0, Value(frame, root, "cx", 0.5 * c.width), 0, fy,
        Value(frame, root, "cy", 0.5 * c.height), 0, 0, 1;
    c.k1 = Value(frame, root, "k1", 0);
    c.k2 = Value(frame, root, "k2", 0);
    c.p1 = Value(frame, root, "p1", 0);
    c.p2 = Value(frame, root, "p2", 0);
    out.push_back(c);
  }
  return out;
}

}  // namespace hddnet
