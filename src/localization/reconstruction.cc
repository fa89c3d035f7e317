#include "localization/reconstruction.h"

#include <cerrno>
#include <cmath>
#include <cstring>
#include <cstdlib>
#include <filesystem>
#include <iomanip>
#include <sstream>
#include <unordered_map>

#include <Eigen/Geometry>

#include "image/camera_models.h"
#include "sfm/colmap_runner.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

// Whitespace-separated fields (spaces and tabs alike).
std::vector<std::string> Fields(const std::string& line) {
  std::istringstream in(line);
  std::vector<std::string> out;
  std::string f;
  while (in >> f) out.push_back(f);
  return out;
}

// "file:line: " for error messages.
std::string Where(const std::string& path, int line) { return Msg(path, ":", line, ": "); }

// Strict conversions: the whole field must be the number. istream >> double would read
// "1.5x" as 1.5 and leave "x" to shift every later field.
double ParseDouble(const std::string& field, const std::string& where, const char* what) {
  char* end = nullptr;
  const double v = std::strtod(field.c_str(), &end);
  HDDNET_CHECK(!field.empty() && end && *end == '\0' && std::isfinite(v), where,
               what, " '", field, "' is not a finite number");
  return v;
}

uint64_t ParseUnsigned(const std::string& field, const std::string& where, const char* what,
                       uint64_t max_value = std::numeric_limits<uint64_t>::max()) {
  bool digits = !field.empty();
  for (char c : field) digits = digits && c >= '0' && c <= '9';
  errno = 0;
  const unsigned long long v = digits ? std::strtoull(field.c_str(), nullptr, 10) : 0;
  HDDNET_CHECK(digits && errno != ERANGE && v <= max_value, where, what, " '", field,
               "' is not an integer in [0, ", max_value, "]");
  return static_cast<uint64_t>(v);
}

uint32_t ParseId(const std::string& field, const std::string& where, const char* what) {
  return static_cast<uint32_t>(
      ParseUnsigned(field, where, what, std::numeric_limits<uint32_t>::max()));
}

uint64_t ParsePositive(const std::string& field, const std::string& where, const char* what) {
  const uint64_t v = ParseUnsigned(field, where, what);
  HDDNET_CHECK(v > 0, where, what, " must be positive, got ", field);
  return v;
}

int ParseModel(const std::string& field, const std::string& where) {
  try {
    return CameraModelNameToId(field);
  } catch (const Error& e) {
    throw Error(where + e.what());
  }
}

// A world-to-camera pose from `qw qx qy qz tx ty tz` at fields[first..first+6]. The
// quaternion is normalised; one far from unit norm means the columns are not what we think.
CameraPose ParsePose(const std::vector<std::string>& f, size_t first, const std::string& where) {
  Eigen::Vector4d q;
  for (int i = 0; i < 4; ++i) q(i) = ParseDouble(f[first + i], where, "quaternion component");
  HDDNET_CHECK(std::abs(q.norm() - 1) < 1e-2, where, "quaternion (", f[first], " ", f[first + 1],
               " ", f[first + 2], " ", f[first + 3], ") is not of unit norm (norm ", q.norm(), ")");
  CameraPose p;
  p.R = QuaternionToRotation(q);
  for (int i = 0; i < 3; ++i) p.t(i) = ParseDouble(f[first + 4 + i], where, "translation");
  return p;
}

void AppendPose(std::ostringstream* os, const CameraPose& pose) {
  const Eigen::Vector4d q = RotationToQuaternion(pose.R);
  for (int i = 0; i < 4; ++i) *os << ' ' << FormatDouble(q(i));
  for (int i = 0; i < 3; ++i) *os << ' ' << FormatDouble(pose.t(i));
}

// Names are single whitespace-separated fields in every format here.
void CheckName(const std::string& name, const std::string& what) {
  HDDNET_CHECK(!name.empty() && name.find_first_of(" \t\r\n\v\f") == std::string::npos, what,
               ": image name '", name, "' is empty or contains whitespace, which the text "
               "format cannot hold");
}

void CreateFolder(const std::string& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  HDDNET_CHECK(!ec, "cannot create folder '", dir, "': ", ec.message());
}

std::map<uint32_t, ModelCamera> ReadCamerasText(const std::string& path) {
  std::map<uint32_t, ModelCamera> cameras;
  std::map<uint32_t, int> line_of;
  ForEachDataLine(path, [&](const std::string& line, int line_no) {
    const std::string where = Where(path, line_no);
    const std::vector<std::string> f = Fields(line);
    HDDNET_CHECK(f.size() >= 4, where, "expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]");
    ModelCamera c;
    c.camera_id = ParseId(f[0], where, "camera id");
    c.model_id = ParseModel(f[1], where);
    c.width = ParsePositive(f[2], where, "width");
    c.height = ParsePositive(f[3], where, "height");
    const size_t n = CameraModelNumParams(c.model_id);
    HDDNET_CHECK(f.size() == 4 + n, where, "camera model ", f[1], " expects ", n,
                 " parameters, got ", f.size() - 4);
    for (size_t i = 0; i < n; ++i) c.params.push_back(ParseDouble(f[4 + i], where, "parameter"));
    const auto [it, added] = line_of.emplace(c.camera_id, line_no);
    HDDNET_CHECK(added, where, "camera id ", c.camera_id, " already defined on line ", it->second);
    cameras[c.camera_id] = std::move(c);
  });
  return cameras;
}

// Also returns, per image id, the line of its 2D points (for errors found later).
std::map<uint32_t, ModelImage> ReadImagesText(const std::string& path,
                                              std::map<uint32_t, int>* points_line_of) {
  std::istringstream in(ReadFileToString(path));
  std::map<uint32_t, ModelImage> images;
  std::map<uint32_t, int> line_of;
  std::unordered_map<std::string, int> line_of_name;
  std::string line;
  int line_no = 0;
  ModelImage* expect_points = nullptr;  // the image whose 2D points line comes next
  while (std::getline(in, line)) {
    ++line_no;
    line = Trim(line);
    // Points lines never start with '#', so comments may be skipped everywhere.
    if (!line.empty() && line[0] == '#') continue;
    const std::string where = Where(path, line_no);
    if (expect_points) {  // the 2D points line: X Y POINT3D_ID triples; may be empty
      ModelImage& image = *expect_points;
      expect_points = nullptr;
      (*points_line_of)[image.image_id] = line_no;
      const std::vector<std::string> f = Fields(line);
      HDDNET_CHECK(f.size() % 3 == 0, where, "expected X Y POINT3D_ID triples, got ", f.size(),
                   " fields");
      for (size_t i = 0; i < f.size(); i += 3) {
        image.points2D.emplace_back(ParseDouble(f[i], where, "X"),
                                    ParseDouble(f[i + 1], where, "Y"));
        image.point3D_ids.push_back(f[i + 2] == "-1" ? kInvalidPoint3DId
                                                     : ParseUnsigned(f[i + 2], where, "POINT3D_ID"));
      }
      continue;
    }
    if (line.empty()) continue;
    const std::vector<std::string> f = Fields(line);
    HDDNET_CHECK(f.size() == 10, where, "expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME (10 "
                 "fields, the name without spaces), got ", f.size(), " fields");
    ModelImage image;
    image.image_id = ParseId(f[0], where, "image id");
    image.pose = ParsePose(f, 1, where);
    image.camera_id = ParseId(f[8], where, "camera id");
    image.name = f[9];
    const auto [it, added] = line_of.emplace(image.image_id, line_no);
    HDDNET_CHECK(added, where, "image id ", image.image_id, " already defined on line ", it->second);
    const auto [nit, name_added] = line_of_name.emplace(image.name, line_no);
    HDDNET_CHECK(name_added, where, "image name '", image.name, "' already used on line ",
                 nit->second);
    const uint32_t id = image.image_id;
    expect_points = &(images[id] = std::move(image));
  }
  // A file cut after the last image line: that image simply has no 2D points.
  if (expect_points) (*points_line_of)[expect_points->image_id] = line_no + 1;
  return images;
}

std::map<point3D_t, ModelPoint3D> ReadPoints3DText(const std::string& path) {
  std::map<point3D_t, ModelPoint3D> points;
  if (!fs::exists(path)) return points;  // no points3D.txt: no points
  std::map<point3D_t, int> line_of;
  ForEachDataLine(path, [&](const std::string& line, int line_no) {
    const std::string where = Where(path, line_no);
    const std::vector<std::string> f = Fields(line);
    HDDNET_CHECK(f.size() >= 8 && f.size() % 2 == 0, where, "expected POINT3D_ID X Y Z R G B ERROR "
                 "and (IMAGE_ID, POINT2D_IDX) pairs, got ", f.size(), " fields");
    ModelPoint3D p;
    p.point3D_id = ParseUnsigned(f[0], where, "point id");
    HDDNET_CHECK(p.point3D_id != kInvalidPoint3DId, where, "point id ", f[0], " is reserved");
    for (int i = 0; i < 3; ++i) p.xyz(i) = ParseDouble(f[1 + i], where, "coordinate");
    for (int i = 0; i < 3; ++i)
      p.color[i] = static_cast<uint8_t>(ParseUnsigned(f[4 + i], where, "colour", 255));
    p.error = ParseDouble(f[7], where, "error");
    for (size_t i = 8; i < f.size(); i += 2)
      p.track.emplace_back(ParseId(f[i], where, "track image id"),
                           ParseId(f[i + 1], where, "track POINT2D_IDX"));
    const auto [it, added] = line_of.emplace(p.point3D_id, line_no);
    HDDNET_CHECK(added, where, "point id ", p.point3D_id, " already defined on line ", it->second);
    points[p.point3D_id] = std::move(p);
  });
  return points;
}

}  // namespace

Eigen::Vector4d RotationToQuaternion(const Eigen::Matrix3d& R) {
  // Eigen's conversion picks the largest of w, x, y, z to divide by (stable everywhere).
  Eigen::Quaterniond q(R);
  q.normalize();
  Eigen::Vector4d wxyz(q.w(), q.x(), q.y(), q.z());
  if (wxyz(0) < 0) wxyz = -wxyz;  // q and -q are the same rotation; w >= 0 is canonical
  return wxyz;
}

Eigen::Matrix3d QuaternionToRotation(const Eigen::Vector4d& wxyz) {
  const double n = wxyz.norm();
  HDDNET_CHECK(std::isfinite(n) && n > 1e-12, "quaternion (", wxyz(0), ", ", wxyz(1), ", ",
               wxyz(2), ", ", wxyz(3), ") has zero or non-finite norm");
  return Eigen::Quaterniond(wxyz(0) / n, wxyz(1) / n, wxyz(2) / n, wxyz(3) / n).toRotationMatrix();
}

const ModelImage* Reconstruction::FindImageWithName(const std::string& name) const {
  for (const auto& [id, image] : images) {
    if (image.name == name) return &image;
  }
  return nullptr;
}

void Reconstruction::CheckConsistency(const std::string& what) const {
  // The map keys are the ids everyone looks up by: a different id inside is a bug.
  for (const auto& [id, camera] : cameras) {
    HDDNET_CHECK(camera.camera_id == id, what, ": camera stored under id ", id, " has id ",
                 camera.camera_id);
  }
  for (const auto& [id, image] : images) {
    HDDNET_CHECK(image.image_id == id, what, ": image stored under id ", id, " has id ",
                 image.image_id);
    HDDNET_CHECK(cameras.count(image.camera_id), what, ": image ", id, " ('", image.name,
                 "') names camera ", image.camera_id, ", which the model does not have");
    HDDNET_CHECK(image.points2D.size() == image.point3D_ids.size(), what, ": image ", id, " ('",
                 image.name, "') has ", image.points2D.size(), " 2D points but ",
                 image.point3D_ids.size(), " 3D point ids");
    for (size_t i = 0; i < image.point3D_ids.size(); ++i) {
      const point3D_t p = image.point3D_ids[i];
      HDDNET_CHECK(p == kInvalidPoint3DId || points3D.count(p), what, ": 2D point ", i,
                   " of image ", id, " ('", image.name, "') observes 3D point ", p,
                   ", which the model does not have");
    }
  }
  for (const auto& [id, point] : points3D) {
    HDDNET_CHECK(point.point3D_id == id, what, ": 3D point stored under id ", id, " has id ",
                 point.point3D_id);
    for (const auto& [image_id, point2D_idx] : point.track) {
      const auto it = images.find(image_id);
      HDDNET_CHECK(it != images.end(), what, ": the track of 3D point ", id, " names image ",
                   image_id, ", which the model does not have");
      HDDNET_CHECK(point2D_idx < it->second.points2D.size(), what, ": the track of 3D point ", id,
                   " names 2D point ", point2D_idx, " of image ", image_id, ", which has only ",
                   it->second.points2D.size(), " 2D points");
    }
  }
}

Reconstruction ReadColmapTextModel(const std::string& dir) {
  HDDNET_CHECK(fs::is_directory(dir), "model folder '", dir, "' does not exist");
  const std::string images_txt = (fs::path(dir) / "images.txt").string();
  Reconstruction r;
  r.cameras = ReadCamerasText((fs::path(dir) / "cameras.txt").string());
  std::map<uint32_t, int> points_line_of;
  r.images = ReadImagesText(images_txt, &points_line_of);
  r.points3D = ReadPoints3DText((fs::path(dir) / "points3D.txt").string());
  // Checked here rather than by CheckConsistency alone, to name the line to fix.
  for (const auto& [id, image] : r.images) {
    for (size_t i = 0; i < image.point3D_ids.size(); ++i) {
      const point3D_t p = image.point3D_ids[i];
      HDDNET_CHECK(p == kInvalidPoint3DId || r.points3D.count(p), Where(images_txt,
                   points_line_of.at(id)), "2D point ", i, " of image ", id, " observes 3D point ",
                   p, ", which points3D.txt does not list");
    }
  }
  r.CheckConsistency(dir);
  return r;
}

void WriteColmapTextModel(const Reconstruction& reconstruction, const std::string& dir) {
  reconstruction.CheckConsistency("WriteColmapTextModel: " + dir);
  CreateFolder(dir);

  std::ostringstream cams;
  cams << "# Camera list with one line of data per camera:\n"
       << "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
       << "# Number of cameras: " << reconstruction.cameras.size() << "\n";
  for (const auto& [id, c] : reconstruction.cameras) {
    const std::string model = CameraModelIdToName(c.model_id);
    HDDNET_CHECK(c.params.size() == static_cast<size_t>(CameraModelNumParams(c.model_id)),
                 "WriteColmapTextModel: camera ", id, " (", model, ") has ", c.params.size(),
                 " parameters, the model expects ", CameraModelNumParams(c.model_id));
    cams << id << ' ' << model << ' ' << c.width << ' ' << c.height;
    for (double v : c.params) cams << ' ' << FormatDouble(v);
    cams << '\n';
  }

  size_t num_observations = 0;
  for (const auto& [id, image] : reconstruction.images) {
    for (point3D_t p : image.point3D_ids) num_observations += p != kInvalidPoint3DId;
  }
  std::ostringstream imgs;
  imgs << "# Image list with two lines of data per image:\n"
       << "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
       << "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
       << "# Number of images: " << reconstruction.images.size()
       << ", mean observations per image: "
       << (reconstruction.images.empty()
               ? 0.0
               : static_cast<double>(num_observations) / reconstruction.images.size())
       << "\n";
  for (const auto& [id, image] : reconstruction.images) {
    CheckName(image.name, "WriteColmapTextModel: " + dir);
    imgs << id;
    AppendPose(&imgs, image.pose);
    imgs << ' ' << image.camera_id << ' ' << image.name << '\n';
    // Always a second line, empty when there are no points: COLMAP reads it unconditionally.
    for (size_t i = 0; i < image.points2D.size(); ++i) {
      if (i) imgs << ' ';
      imgs << FormatDouble(image.points2D[i].x()) << ' ' << FormatDouble(image.points2D[i].y())
           << ' ';
      if (image.point3D_ids[i] == kInvalidPoint3DId) {
        imgs << -1;
      } else {
        imgs << image.point3D_ids[i];
      }
    }
    imgs << '\n';
  }

  size_t track_sum = 0;
  for (const auto& [id, p] : reconstruction.points3D) track_sum += p.track.size();
  std::ostringstream pts;
  pts << "# 3D point list with one line of data per point:\n"
      << "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
      << "# Number of points: " << reconstruction.points3D.size() << ", mean track length: "
      << (reconstruction.points3D.empty()
              ? 0.0
              : static_cast<double>(track_sum) / reconstruction.points3D.size())
      << "\n";
  for (const auto& [id, p] : reconstruction.points3D) {
    pts << id;
    for (int i = 0; i < 3; ++i) pts << ' ' << FormatDouble(p.xyz(i));
    for (int i = 0; i < 3; ++i) pts << ' ' << static_cast<int>(p.color[i]);
    pts << ' ' << FormatDouble(p.error);
    for (const auto& [image_id, idx] : p.track) pts << ' ' << image_id << ' ' << idx;
    pts << '\n';
  }

  WriteFileAtomic((fs::path(dir) / "cameras.txt").string(), cams.str());
  WriteFileAtomic((fs::path(dir) / "images.txt").string(), imgs.str());
  WriteFileAtomic((fs::path(dir) / "points3D.txt").string(), pts.str());
}

namespace {

// COLMAP's binary model files (src/base/reconstruction.cc, Read*Binary): little-endian
// fixed-size fields, names NUL-terminated. Reads are bounds-checked, so a truncated or
// corrupt file is an error naming it, never a read past the end or a huge allocation.
class BinaryReader {
 public:
  explicit BinaryReader(const std::string& path) : path_(path), data_(ReadFileToString(path)) {}
  template <typename T>
  T Read() {
    Need(sizeof(T));
    T v;
    std::memcpy(&v, data_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  std::string ReadName() {
    const size_t end = data_.find('\0', pos_);
    HDDNET_CHECK(end != std::string::npos, path_, ": truncated at byte ", pos_, " (an image name)");
    std::string name = data_.substr(pos_, end - pos_);
    pos_ = end + 1;
    return name;
  }
  // A count of records of at least min_record_bytes each: bounded by what is left.
  uint64_t ReadCount(size_t min_record_bytes, const char* what) {
    const uint64_t n = Read<uint64_t>();
    HDDNET_CHECK(n <= (data_.size() - pos_) / min_record_bytes, path_, ": truncated or corrupt: ",
                 n, " ", what, " announced at byte ", pos_ - 8, " but only ",
                 data_.size() - pos_, " bytes follow");
    return n;
  }
  void ExpectEnd() const {
    HDDNET_CHECK(pos_ == data_.size(), path_, ": ", data_.size() - pos_,
                 " bytes after the last record");
  }
  const std::string& path() const { return path_; }

 private:
  void Need(size_t n) const {
    HDDNET_CHECK(data_.size() - pos_ >= n, path_, ": truncated at byte ", pos_);
  }
  std::string path_, data_;
  size_t pos_ = 0;
};

Reconstruction ReadColmapBinaryModel(const fs::path& dir) {
  Reconstruction model;
  {
    BinaryReader in((dir / "cameras.bin").string());
    const uint64_t n = in.ReadCount(24, "cameras");
    for (uint64_t i = 0; i < n; ++i) {
      ModelCamera c;
      c.camera_id = in.Read<uint32_t>();
      c.model_id = in.Read<int32_t>();
      HDDNET_CHECK(ExistsCameraModelWithId(c.model_id), in.path(), ": camera ", c.camera_id,
                   " has unknown model id ", c.model_id);
      c.width = in.Read<uint64_t>();
      c.height = in.Read<uint64_t>();
      c.params.resize(CameraModelNumParams(c.model_id));
      for (double& p : c.params) p = in.Read<double>();
      HDDNET_CHECK(model.cameras.emplace(c.camera_id, c).second, in.path(), ": camera id ",
                   c.camera_id, " appears twice");
    }
    in.ExpectEnd();
  }
  {
    BinaryReader in((dir / "images.bin").string());
    const uint64_t n = in.ReadCount(73, "images");
    for (uint64_t i = 0; i < n; ++i) {
      ModelImage image;
      image.image_id = in.Read<uint32_t>();
      Eigen::Vector4d q;
      for (int k = 0; k < 4; ++k) q(k) = in.Read<double>();
      for (int k = 0; k < 3; ++k) image.pose.t(k) = in.Read<double>();
      image.pose.R = QuaternionToRotation(q);
      image.camera_id = in.Read<uint32_t>();
      image.name = in.ReadName();
      const uint64_t num_points = in.ReadCount(24, "2D points");
      image.points2D.resize(num_points);
      image.point3D_ids.resize(num_points);
      for (uint64_t k = 0; k < num_points; ++k) {
        image.points2D[k].x() = in.Read<double>();
        image.points2D[k].y() = in.Read<double>();
        image.point3D_ids[k] = in.Read<uint64_t>();  // max = none, as kInvalidPoint3DId
      }
      HDDNET_CHECK(model.images.emplace(image.image_id, std::move(image)).second, in.path(),
                   ": image id appears twice");
    }
    in.ExpectEnd();
  }
  {
    BinaryReader in((dir / "points3D.bin").string());
    const uint64_t n = in.ReadCount(51, "points");
    for (uint64_t i = 0; i < n; ++i) {
      ModelPoint3D p;
      p.point3D_id = in.Read<uint64_t>();
      for (int k = 0; k < 3; ++k) p.xyz(k) = in.Read<double>();
      for (int k = 0; k < 3; ++k) p.color[k] = in.Read<uint8_t>();
      p.error = in.Read<double>();
      const uint64_t track_length = in.ReadCount(8, "track elements");
      p.track.resize(track_length);
      for (auto& [image_id, point2D_idx] : p.track) {
        image_id = in.Read<uint32_t>();
        point2D_idx = in.Read<uint32_t>();
      }
      HDDNET_CHECK(model.points3D.emplace(p.point3D_id, std::move(p)).second, in.path(),
                   ": point id appears twice");
    }
    in.ExpectEnd();
  }
  model.CheckConsistency(dir.string());
  return model;
}

}  // namespace

Reconstruction ReadColmapModel(const std::string& dir) {
  HDDNET_CHECK(fs::is_directory(dir), "model folder '", dir, "' does not exist");
  const fs::path d(dir);
  if (fs::exists(d / "cameras.txt") || fs::exists(d / "images.txt")) return ReadColmapTextModel(dir);
  HDDNET_CHECK(fs::exists(d / "cameras.bin") && fs::exists(d / "images.bin") &&
                   fs::exists(d / "points3D.bin"),
               "model folder '", dir, "' holds neither a text model (cameras.txt, images.txt, "
               "points3D.txt) nor a binary one (cameras.bin, images.bin, points3D.bin)");
  return ReadColmapBinaryModel(d);
}

NamedPoses PosesOf(const Reconstruction& reconstruction) {
  NamedPoses poses;
  for (const auto& [id, image] : reconstruction.images) poses[image.name] = image.pose;
  return poses;
}

NamedPoses ReadModelPoses(const std::string& dir) { return PosesOf(ReadColmapModel(dir)); }

namespace {

// The first model of an NVM_V3 file: its cameras and, where `points` is given, its points
// (`x y z r g b n` then n measurements `image feature u v`).
std::vector<NvmCamera> ParseNvm(const std::string& path, std::map<point3D_t, ModelPoint3D>* points) {
  std::istringstream in(ReadFileToString(path));
  std::string line;
  int line_no = 0;
  // The next non-blank line, trimmed; false at the end of the file.
  auto next = [&]() {
    while (std::getline(in, line)) {
      ++line_no;
      line = Trim(line);
      if (!line.empty()) return true;
    }
    return false;
  };
  // The header may carry options after the tag (e.g. "NVM_V3 FixedK fx cx fy cy r").
  HDDNET_CHECK(next() && line.rfind("NVM_V3", 0) == 0, Where(path, line_no),
               "not an NVM_V3 file (the first line must start with NVM_V3)");
  HDDNET_CHECK(next(), Where(path, line_no + 1), "expected the camera count, got the end of the "
               "file");
  std::vector<std::string> f = Fields(line);
  HDDNET_CHECK(f.size() == 1, Where(path, line_no), "expected the camera count alone on the line, "
               "got ", f.size(), " fields");
  const uint64_t n = ParseUnsigned(f[0], Where(path, line_no), "camera count");
  std::vector<NvmCamera> cameras;
  cameras.reserve(n);
  for (uint64_t i = 0; i < n; ++i) {
    HDDNET_CHECK(next(), Where(path, line_no + 1), "the file ends after ", i, " of the ", n,
                 " cameras it announces");
    const std::string where = Where(path, line_no);
    f = Fields(line);
    HDDNET_CHECK(f.size() == 11, where, "expected a camera line 'name focal qw qx qy qz cx cy cz "
                 "radial 0' (11 fields), got ", f.size(), " fields (camera ", i + 1, " of ", n, ")");
    NvmCamera c;
    c.name = f[0];
    c.focal_length = ParseDouble(f[1], where, "focal length");
    Eigen::Vector4d q;
    for (int k = 0; k < 4; ++k) q(k) = ParseDouble(f[2 + k], where, "quaternion component");
    HDDNET_CHECK(q.norm() > 1e-12, where, "zero quaternion");
    for (int k = 0; k < 3; ++k) c.center(k) = ParseDouble(f[6 + k], where, "camera centre");
    c.radial_distortion = ParseDouble(f[9], where, "radial distortion");
    ParseDouble(f[10], where, "last field");
    c.pose.R = QuaternionToRotation(q);
    c.pose.t = -c.pose.R * c.center;
    cameras.push_back(std::move(c));
  }
  if (points == nullptr || !next()) return cameras;  // a file may end after its cameras
  f = Fields(line);
  HDDNET_CHECK(f.size() == 1, Where(path, line_no), "expected the point count alone on the line, "
               "got ", f.size(), " fields");
  const uint64_t m = ParseUnsigned(f[0], Where(path, line_no), "point count");
  for (uint64_t i = 0; i < m; ++i) {
    HDDNET_CHECK(next(), Where(path, line_no + 1), "the file ends after ", i, " of the ", m,
                 " points it announces");
    const std::string where = Where(path, line_no);
    f = Fields(line);
    HDDNET_CHECK(f.size() >= 7, where, "expected a point line 'x y z r g b n' and n "
                 "measurements, got ", f.size(), " fields (point ", i + 1, " of ", m, ")");
    ModelPoint3D p;
    p.point3D_id = static_cast<point3D_t>(i + 1);
    for (int k = 0; k < 3; ++k) p.xyz(k) = ParseDouble(f[k], where, "point coordinate");
    for (int k = 0; k < 3; ++k) {
      const uint64_t c = ParseUnsigned(f[3 + k], where, "colour");
      HDDNET_CHECK(c <= 255, where, "colour ", c, " is above 255");
      p.color[k] = static_cast<uint8_t>(c);
    }
    const uint64_t n = ParseUnsigned(f[6], where, "measurement count");
    HDDNET_CHECK(f.size() == 7 + 4 * n, where, "the point announces ", n, " measurements (",
                 7 + 4 * n, " fields), the line has ", f.size(), " fields");
    for (uint64_t j = 0; j < n; ++j) {
      const uint64_t image = ParseUnsigned(f[7 + 4 * j], where, "measurement image index");
      HDDNET_CHECK(image < cameras.size(), where, "measurement ", j + 1, " names camera ", image,
                   " of the ", cameras.size(), " cameras (indices from 0)");
      const uint64_t feature = ParseUnsigned(f[8 + 4 * j], where, "measurement feature index");
      ParseDouble(f[9 + 4 * j], where, "measurement x");
      ParseDouble(f[10 + 4 * j], where, "measurement y");
      p.track.emplace_back(static_cast<uint32_t>(image + 1), static_cast<uint32_t>(feature));
    }
    (*points)[p.point3D_id] = std::move(p);
  }
  return cameras;
}

}  // namespace

std::vector<NvmCamera> ReadNvmCameras(const std::string& path) { return ParseNvm(path, nullptr); }

Reconstruction ReadNvmModel(const std::string& path) {
  Reconstruction model;
  const std::vector<NvmCamera> cameras = ParseNvm(path, &model.points3D);
  for (size_t i = 0; i < cameras.size(); ++i) {
    ModelImage& image = model.images[static_cast<uint32_t>(i + 1)];
    image.image_id = static_cast<uint32_t>(i + 1);
    image.name = cameras[i].name;
    image.pose = cameras[i].pose;
  }
  return model;
}

void WriteNvmCameras(const std::string& path, const std::vector<NvmCamera>& cameras) {
  std::ostringstream os;
  os << "NVM_V3\n\n" << cameras.size() << '\n';
  for (const NvmCamera& c : cameras) {
    HDDNET_CHECK(!c.name.empty() && c.name.find_first_of(" \t\n") == std::string::npos, path,
                 ": NVM image names cannot hold whitespace: '", c.name, "'");
    const Eigen::Vector4d q = RotationToQuaternion(c.pose.R);
    const Eigen::Vector3d center = c.pose.Center();
    os << c.name << ' ' << FormatDouble(c.focal_length);
    for (int i = 0; i < 4; ++i) os << ' ' << FormatDouble(q(i));
    for (int i = 0; i < 3; ++i) os << ' ' << FormatDouble(center(i));
    os << ' ' << FormatDouble(c.radial_distortion) << " 0\n";
  }
  os << "\n0\n";  // no points
  WriteFileAtomic(path, os.str());
}

std::vector<ImageIntrinsics> ReadIntrinsicsList(const std::string& path) {
  std::vector<ImageIntrinsics> list;
  std::unordered_map<std::string, int> line_of;
  ForEachDataLine(path, [&](const std::string& line, int line_no) {
    const std::string where = Where(path, line_no);
    const std::vector<std::string> f = Fields(line);
    HDDNET_CHECK(f.size() >= 4, where, "expected 'name MODEL WIDTH HEIGHT params...', got ",
                 f.size(), " fields");
    ImageIntrinsics x;
    x.name = f[0];
    x.model_id = ParseModel(f[1], where);
    x.width = ParsePositive(f[2], where, "width");
    x.height = ParsePositive(f[3], where, "height");
    const size_t n = CameraModelNumParams(x.model_id);
    HDDNET_CHECK(f.size() == 4 + n, where, "camera model ", f[1], " expects ", n, " parameters (",
                 CameraModelParamsInfo(x.model_id), "), got ", f.size() - 4);
    for (size_t i = 0; i < n; ++i) x.params.push_back(ParseDouble(f[4 + i], where, "parameter"));
    const auto [it, added] = line_of.emplace(x.name, line_no);
    HDDNET_CHECK(added, where, "image '", x.name, "' is listed again (first on line ", it->second,
                 ")");
    list.push_back(std::move(x));
  });
  return list;
}

void WriteIntrinsicsList(const std::string& path, const std::vector<ImageIntrinsics>& list) {
  std::ostringstream os;
  for (const auto& x : list) {
    CheckName(x.name, "WriteIntrinsicsList: " + path);
    const std::string model = CameraModelIdToName(x.model_id);
    HDDNET_CHECK(x.params.size() == static_cast<size_t>(CameraModelNumParams(x.model_id)),
                 "WriteIntrinsicsList: ", path, ": image '", x.name, "' (", model, ") has ",
                 x.params.size(), " parameters, the model expects ",
                 CameraModelNumParams(x.model_id));
    os << x.name << ' ' << model << ' ' << x.width << ' ' << x.height;
    for (double v : x.params) os << ' ' << FormatDouble(v);
    os << '\n';
  }
  WriteFileAtomic(path, os.str());
}

PoseList ReadPoseFile(const std::string& path) {
  PoseList poses;
  std::unordered_map<std::string, int> line_of;
  ForEachDataLine(path, [&](const std::string& line, int line_no) {
    const std::string where = Where(path, line_no);
    const std::vector<std::string> f = Fields(line);
    HDDNET_CHECK(f.size() == 8, where, "expected 'name qw qx qy qz tx ty tz' (8 fields), got ",
                 f.size(), " fields");
    const auto [it, added] = line_of.emplace(f[0], line_no);
    HDDNET_CHECK(added, where, "image '", f[0], "' has a pose already (line ", it->second, ")");
    poses.emplace_back(f[0], ParsePose(f, 1, where));
  });
  return poses;
}

void WritePoseFile(const std::string& path, const PoseList& poses) {
  std::ostringstream os;
  std::unordered_map<std::string, size_t> seen;
  for (const auto& [name, pose] : poses) {
    CheckName(name, "WritePoseFile: " + path);
    HDDNET_CHECK(seen.emplace(name, 0).second, "WritePoseFile: ", path, ": image '", name,
                 "' has two poses");
    os << name;
    AppendPose(&os, pose);
    os << '\n';
  }
  WriteFileAtomic(path, os.str());
}

}  // namespace hddnet
