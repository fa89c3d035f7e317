#include "database/database.h"

#include "database/statement.h"

#include <cmath>

namespace hddnet {

using database_internal::HasColumn;
using database_internal::HasTable;
using database_internal::SqliteMessage;
using database_internal::Statement;

// --- Cameras -------------------------------------------------------------------------

namespace {

void CheckCamera(const std::string& path, const Camera& camera) {
  HDDNET_CHECK(ExistsCameraModelWithId(camera.model_id), "Database ", path, ": camera model id ",
               camera.model_id, " is not a COLMAP 3.8 model");
  const int num_params = CameraModelNumParams(camera.model_id);
  HDDNET_CHECK(static_cast<int>(camera.params.size()) == num_params, "Database ", path,
               ": camera model ", camera.model_id, " needs ", num_params, " params, got ",
               camera.params.size());
  HDDNET_CHECK(camera.width > 0 && camera.height > 0, "Database ", path,
               ": camera size must be positive, got ", camera.width, "x", camera.height);
}

Camera ReadCameraRow(const Statement& stmt) {
  Camera camera;
  camera.camera_id = static_cast<camera_t>(stmt.Int64(0));
  camera.model_id = static_cast<int>(stmt.Int64(1));
  camera.width = static_cast<uint64_t>(stmt.Int64(2));
  camera.height = static_cast<uint64_t>(stmt.Int64(3));
  const auto blob = stmt.Blob(4);
  camera.params.resize(blob.second / sizeof(double));
  if (!camera.params.empty()) {
    std::memcpy(camera.params.data(), blob.first, camera.params.size() * sizeof(double));
  }
  camera.prior_focal_length = stmt.Int64(5) != 0;
  return camera;
}

constexpr const char* kCameraColumns =
    "camera_id, model, width, height, params, prior_focal_length";

}  // namespace

camera_t Database::WriteCamera(const Camera& camera, bool use_camera_id) {
  CheckCamera(path_, camera);
  if (use_camera_id) {
    HDDNET_CHECK(camera.camera_id > 0, "Database ", path_, ": camera id must be > 0");
    HDDNET_CHECK(!ExistsCamera(camera.camera_id), "Database ", path_, ": camera ",
                 camera.camera_id, " already exists");
  }
  Statement stmt(db_, path_,
                 Msg("INSERT INTO cameras(", kCameraColumns, ") VALUES(?1, ?2, ?3, ?4, ?5, ?6)"));
  if (use_camera_id) {
    stmt.BindInt64(1, camera.camera_id);
  } else {
    stmt.BindNull(1);
  }
  stmt.BindInt64(2, camera.model_id);
  stmt.BindInt64(3, static_cast<int64_t>(camera.width));
  stmt.BindInt64(4, static_cast<int64_t>(camera.height));
  stmt.BindBlob(5, camera.params.data(), camera.params.size() * sizeof(double));
  stmt.BindInt64(6, camera.prior_focal_length ? 1 : 0);
  stmt.Step();
  return static_cast<camera_t>(sqlite3_last_insert_rowid(db_));
}

void Database::UpdateCamera(const Camera& camera) {
  CheckCamera(path_, camera);
  Statement stmt(db_, path_,
                 "UPDATE cameras SET model = ?2, width = ?3, height = ?4, params = ?5, "
                 "prior_focal_length = ?6 WHERE camera_id = ?1");
  stmt.BindInt64(1, camera.camera_id);
  stmt.BindInt64(2, camera.model_id);
  stmt.BindInt64(3, static_cast<int64_t>(camera.width));
  stmt.BindInt64(4, static_cast<int64_t>(camera.height));
  stmt.BindBlob(5, camera.params.data(), camera.params.size() * sizeof(double));
  stmt.BindInt64(6, camera.prior_focal_length ? 1 : 0);
  stmt.Step();
  HDDNET_CHECK(sqlite3_changes(db_) == 1, "Database ", path_, ": no camera ", camera.camera_id,
               " to update");
}

std::optional<Camera> Database::ReadCamera(camera_t camera_id) const {
  Statement stmt(db_, path_, Msg("SELECT ", kCameraColumns, " FROM cameras WHERE camera_id = ?1"));
  stmt.BindInt64(1, camera_id);
  if (!stmt.Step()) return std::nullopt;
  return ReadCameraRow(stmt);
}

std::vector<Camera> Database::ReadAllCameras() const {
  Statement stmt(db_, path_, Msg("SELECT ", kCameraColumns, " FROM cameras ORDER BY camera_id"));
  std::vector<Camera> cameras;
  while (stmt.Step()) cameras.push_back(ReadCameraRow(stmt));
  return cameras;
}

bool Database::ExistsCamera(camera_t camera_id) const {
  return ExistsRow("cameras", "camera_id", camera_id);
}

// --- Images --------------------------------------------------------------------------

namespace {

constexpr const char* kImageColumns =
    "image_id, name, camera_id, prior_qw, prior_qx, prior_qy, prior_qz, prior_tx, prior_ty, "
    "prior_tz";

// The columns to read: 3.10+ images have no priors (they stay NaN).
std::string ImageColumns(const ColmapSchema& schema) {
  return schema.images_have_priors ? kImageColumns : "image_id, name, camera_id";
}

ImageRecord ReadImageRow(const Statement& stmt, const ColmapSchema& schema) {
  ImageRecord image;
  image.image_id = static_cast<image_t>(stmt.Int64(0));
  image.name = stmt.Text(1);
  image.camera_id = static_cast<camera_t>(stmt.Int64(2));
  if (schema.images_have_priors) {
    for (int i = 0; i < 4; ++i) image.prior_q[i] = stmt.Double(3 + i);
    for (int i = 0; i < 3; ++i) image.prior_t[i] = stmt.Double(7 + i);
  }
  return image;
}

}  // namespace

image_t Database::WriteImage(const ImageRecord& image, bool use_image_id) {
  HDDNET_CHECK(!image.name.empty(), "Database ", path_, ": image name is empty");
  HDDNET_CHECK(ExistsCamera(image.camera_id), "Database ", path_, ": image '", image.name,
               "' refers to camera ", image.camera_id, ", which does not exist");
  HDDNET_CHECK(!ExistsImageWithName(image.name), "Database ", path_, ": an image named '",
               image.name, "' already exists");
  if (use_image_id) {
    HDDNET_CHECK(image.image_id > 0 && image.image_id < kMaxNumImages, "Database ", path_,
                 ": image id ", image.image_id, " is outside [1, ", kMaxNumImages, ")");
    HDDNET_CHECK(!ExistsImage(image.image_id), "Database ", path_, ": image id ",
                 image.image_id, " already exists");
  }
  const bool priors = schema_.images_have_priors;
  if (!priors) {
    bool any = false;
    for (double v : image.prior_q) any |= !std::isnan(v);
    for (double v : image.prior_t) any |= !std::isnan(v);
    HDDNET_CHECK(!any, "Database ", path_, ": image '", image.name, "' has a pose prior, but ",
                 schema_.version, " keeps priors in pose_priors, which hddnet does not write");
  }
  // Written before the image: an image whose frame is missing would fail COLMAP's checks,
  // and both land in the caller's transaction or in neither.
  auto any_rows = [&](const char* table) {
    return Statement(db_, path_, Msg("SELECT 1 FROM ", table, " LIMIT 1")).Step();
  };
  const bool frame = schema_.has_frames && (any_rows("frames") || !any_rows("images"));
  std::optional<Transaction> transaction;
  if (frame) transaction.emplace(this);
  Statement stmt(db_, path_,
                 priors ? Msg("INSERT INTO images(", kImageColumns,
                              ") VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)")
                        : std::string("INSERT INTO images(image_id, name, camera_id) "
                                      "VALUES(?1, ?2, ?3)"));
  if (use_image_id) {
    stmt.BindInt64(1, image.image_id);
  } else {
    stmt.BindNull(1);
  }
  stmt.BindText(2, image.name);
  stmt.BindInt64(3, image.camera_id);
  if (priors) {
    for (int i = 0; i < 4; ++i) stmt.BindDouble(4 + i, image.prior_q[i]);
    for (int i = 0; i < 3; ++i) stmt.BindDouble(8 + i, image.prior_t[i]);
  }
  stmt.Step();
  const image_t image_id = static_cast<image_t>(sqlite3_last_insert_rowid(db_));
  if (frame) {
    WriteFrameForImage(image_id, image.camera_id);
    transaction->Commit();
  }
  return image_id;
}

void Database::WriteFrameForImage(image_t image_id, camera_t camera_id) {
  // COLMAP's SensorType::CAMERA; a camera's rig has it as reference sensor (or as one of
  // its rig_sensors, when a user grouped cameras with rig_configurator).
  constexpr int kCameraSensor = 0;
  int64_t rig_id = -1;
  {
    Statement stmt(db_, path_,
                   "SELECT rig_id FROM rigs WHERE ref_sensor_id = ?1 AND ref_sensor_type = ?2 "
                   "UNION ALL SELECT rig_id FROM rig_sensors WHERE sensor_id = ?1 AND "
                   "sensor_type = ?2 LIMIT 1");
    stmt.BindInt64(1, camera_id);
    stmt.BindInt64(2, kCameraSensor);
    if (stmt.Step()) rig_id = stmt.Int64(0);
  }
  if (rig_id < 0) {
    Statement stmt(db_, path_, "INSERT INTO rigs(ref_sensor_id, ref_sensor_type) VALUES(?1, ?2)");
    stmt.BindInt64(1, camera_id);
    stmt.BindInt64(2, kCameraSensor);
    stmt.Step();
    rig_id = sqlite3_last_insert_rowid(db_);
  }
  {
    Statement stmt(db_, path_, "INSERT INTO frames(rig_id) VALUES(?1)");
    stmt.BindInt64(1, rig_id);
    stmt.Step();
  }
  const int64_t frame_id = sqlite3_last_insert_rowid(db_);
  Statement stmt(db_, path_,
                 "INSERT INTO frame_data(frame_id, data_id, sensor_id, sensor_type) "
                 "VALUES(?1, ?2, ?3, ?4)");
  stmt.BindInt64(1, frame_id);
  stmt.BindInt64(2, image_id);
  stmt.BindInt64(3, camera_id);
  stmt.BindInt64(4, kCameraSensor);
  stmt.Step();
}

std::optional<ImageRecord> Database::ReadImage(image_t image_id) const {
  Statement stmt(db_, path_, Msg("SELECT ", ImageColumns(schema_), " FROM images WHERE image_id = ?1"));
  stmt.BindInt64(1, image_id);
  if (!stmt.Step()) return std::nullopt;
  return ReadImageRow(stmt, schema_);
}

std::optional<ImageRecord> Database::ReadImageWithName(const std::string& name) const {
  Statement stmt(db_, path_, Msg("SELECT ", ImageColumns(schema_), " FROM images WHERE name = ?1"));
  stmt.BindText(1, name);
  if (!stmt.Step()) return std::nullopt;
  return ReadImageRow(stmt, schema_);
}

std::vector<ImageRecord> Database::ReadAllImages() const {
  Statement stmt(db_, path_, Msg("SELECT ", ImageColumns(schema_), " FROM images ORDER BY image_id"));
  std::vector<ImageRecord> images;
  while (stmt.Step()) images.push_back(ReadImageRow(stmt, schema_));
  return images;
}

bool Database::ExistsImage(image_t image_id) const {
  return ExistsRow("images", "image_id", image_id);
}

bool Database::ExistsImageWithName(const std::string& name) const {
  Statement stmt(db_, path_, "SELECT 1 FROM images WHERE name = ?1");
  stmt.BindText(1, name);
  return stmt.Step();
}

}  // namespace hddnet
