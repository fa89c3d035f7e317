#pragma once
// The DDL of newer COLMAP versions, for tests of schema detection and writing: their
// database code (colmap/colmap src/colmap/scene/database_sqlite.cc) trimmed to the tables
// and columns that tell versions apart.
#include <string>

namespace hddnet::testing {

namespace ddl {
inline constexpr const char* kCameras =
    "CREATE TABLE cameras (camera_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, model "
    "INTEGER NOT NULL, width INTEGER NOT NULL, height INTEGER NOT NULL, params BLOB, "
    "prior_focal_length INTEGER NOT NULL);";
inline constexpr const char* kImagesNoPriors =
    "CREATE TABLE images (image_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, name TEXT NOT "
    "NULL UNIQUE, camera_id INTEGER NOT NULL, FOREIGN KEY(camera_id) REFERENCES "
    "cameras(camera_id)); CREATE UNIQUE INDEX index_name ON images(name);";
inline constexpr const char* kRest =
    "CREATE TABLE keypoints (image_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, "
    "cols INTEGER NOT NULL, data BLOB);"
    "CREATE TABLE matches (pair_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, cols "
    "INTEGER NOT NULL, data BLOB);"
    "CREATE TABLE two_view_geometries (pair_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT "
    "NULL, cols INTEGER NOT NULL, data BLOB, config INTEGER NOT NULL, F BLOB, E BLOB, H BLOB, "
    "qvec BLOB, tvec BLOB);";
inline constexpr const char* kDescriptors38 =
    "CREATE TABLE descriptors (image_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, "
    "cols INTEGER NOT NULL, data BLOB);";
inline constexpr const char* kPosePriors310 =
    "CREATE TABLE pose_priors (image_id INTEGER PRIMARY KEY NOT NULL, position BLOB, "
    "coordinate_system INTEGER NOT NULL, position_covariance BLOB);";
inline constexpr const char* kRigsFrames =
    "CREATE TABLE rigs (rig_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, ref_sensor_id "
    "INTEGER NOT NULL, ref_sensor_type INTEGER NOT NULL);"
    "CREATE TABLE rig_sensors (rig_id INTEGER NOT NULL, sensor_id INTEGER NOT NULL, "
    "sensor_type INTEGER NOT NULL, sensor_from_rig BLOB);"
    "CREATE TABLE frames (frame_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, rig_id INTEGER "
    "NOT NULL);"
    "CREATE TABLE frame_data (frame_id INTEGER NOT NULL, data_id INTEGER NOT NULL, sensor_id "
    "INTEGER NOT NULL, sensor_type INTEGER NOT NULL);";
inline constexpr const char* kDescriptors40 =
    "CREATE TABLE descriptors (image_id INTEGER PRIMARY KEY NOT NULL, type INTEGER NOT NULL, "
    "rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB);";
inline constexpr const char* kPosePriors40 =
    "CREATE TABLE pose_priors (pose_prior_id INTEGER PRIMARY KEY NOT NULL, corr_data_id "
    "INTEGER NOT NULL, corr_sensor_id INTEGER NOT NULL, corr_sensor_type INTEGER NOT NULL, "
    "position BLOB, position_covariance BLOB, gravity BLOB, coordinate_system INTEGER NOT "
    "NULL);";
}  // namespace ddl

// COLMAP 3.10 / 3.11: images without priors, pose_priors keyed by image.
inline std::string ColmapDdl310() {
  using namespace ddl;
  return std::string(kCameras) + kImagesNoPriors + kRest + kDescriptors38 + kPosePriors310 +
         "PRAGMA user_version = 3900;";
}
// COLMAP 4.x as created fresh (rigs, frames, pose_priors by sensor, descriptors.type).
inline std::string ColmapDdl40() {
  using namespace ddl;
  return std::string(kRigsFrames) + kCameras + kImagesNoPriors + kPosePriors40 + kRest +
         kDescriptors40 + "PRAGMA user_version = 4030000;";
}

}  // namespace hddnet::testing
