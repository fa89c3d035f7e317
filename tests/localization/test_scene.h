#pragma once
// Helpers shared by the localisation tests: a fresh folder per test, small file writers,
// the message of an Error, pose construction and comparison.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "geometry/alignment.h"
#include "testing/error_text.h"
#include "util/error.h"

namespace hddnet {
namespace test {

// A fresh directory per test: HDDNET_TEST_TMP_DIR/<group>/<suite>.<test>.
inline std::string TestDir(const std::string& group) {
  namespace fs = std::filesystem;
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / group /
                       (std::string(info->test_suite_name()) + "." + info->name());
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir.string();
}

inline std::string WriteText(const std::string& path, const std::string& text) {
  namespace fs = std::filesystem;
  if (fs::path(path).has_parent_path()) fs::create_directories(fs::path(path).parent_path());
  std::ofstream(path, std::ios::binary) << text;
  return path;
}

inline std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream os;
  os << in.rdbuf();
  return os.str();
}

// The non-empty lines of a text that do not start with '#'.
inline std::vector<std::string> DataLines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line))
    if (!line.empty() && line[0] != '#') lines.push_back(line);
  return lines;
}

inline std::vector<std::string> SplitTabs(const std::string& line) {
  std::vector<std::string> fields;
  std::string field;
  std::istringstream in(line);
  while (std::getline(in, field, '\t')) fields.push_back(field);
  return fields;
}

using ::hddnet::testing::ErrorText;

inline double Deg(double rad) { return rad * 180.0 / M_PI; }
inline double Rad(double deg) { return deg * M_PI / 180.0; }

// Rotation by yaw (about y), pitch (about x) and roll (about z), degrees.
inline Eigen::Matrix3d SmallRotation(double yaw_deg, double pitch_deg, double roll_deg) {
  return (Eigen::AngleAxisd(Rad(yaw_deg), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(Rad(pitch_deg), Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(Rad(roll_deg), Eigen::Vector3d::UnitZ()))
      .toRotationMatrix();
}

// World-to-camera pose of a camera with orientation R (world-to-camera) at centre c.
inline CameraPose PoseFromCenter(const Eigen::Matrix3d& R, const Eigen::Vector3d& c) {
  CameraPose p;
  p.R = R;
  p.t = -R * c;
  return p;
}

// Angle of R_a R_b^T in degrees (computed independently of the module under test).
inline double RotationDifferenceDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Deg(Eigen::AngleAxisd(a * b.transpose()).angle());
}

}  // namespace test
}  // namespace hddnet
