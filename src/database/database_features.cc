#include "database/database.h"

#include "database/statement.h"

#include "database/write_lock.h"

#include <algorithm>
#include <cstring>
#include <numeric>
#include <sstream>

namespace hddnet {

using database_internal::HasColumn;
using database_internal::HasTable;
using database_internal::SqliteMessage;
using database_internal::Statement;

// --- Keypoints -----------------------------------------------------------------------

void Database::WriteKeypoints(image_t image_id, const FeatureKeypoints& keypoints) {
  HDDNET_CHECK(ExistsImage(image_id), "Database ", path_, ": cannot write keypoints of image ",
               image_id, ", which does not exist");
  HDDNET_CHECK(!ExistsKeypoints(image_id), "Database ", path_, ": image ", image_id,
               " already has keypoints (delete its features first)");
  std::vector<float> blob(4 * keypoints.size());
  for (size_t i = 0; i < keypoints.size(); ++i) {
    const FeatureKeypoint& kp = keypoints[i];
    // COLMAP CHECK-aborts on a negative scale when it reads 4-column keypoints.
    HDDNET_CHECK(std::isfinite(kp.x) && std::isfinite(kp.y) && std::isfinite(kp.scale) &&
                     std::isfinite(kp.orientation) && kp.scale >= 0,
                 "Database ", path_, ": keypoint ", i, " of image ", image_id,
                 " is invalid (x ", kp.x, ", y ", kp.y, ", scale ", kp.scale, ", orientation ",
                 kp.orientation, ")");
    blob[4 * i + 0] = kp.x;
    blob[4 * i + 1] = kp.y;
    blob[4 * i + 2] = kp.scale;
    blob[4 * i + 3] = kp.orientation;
  }
  Statement stmt(db_, path_,
                 "INSERT INTO keypoints(image_id, rows, cols, data) VALUES(?1, ?2, ?3, ?4)");
  stmt.BindInt64(1, image_id);
  stmt.BindInt64(2, static_cast<int64_t>(keypoints.size()));
  stmt.BindInt64(3, 4);
  stmt.BindBlob(4, blob.data(), blob.size() * sizeof(float));
  stmt.Step();
}

FeatureKeypoints Database::ReadKeypoints(image_t image_id) const {
  Statement stmt(db_, path_, "SELECT rows, cols, data FROM keypoints WHERE image_id = ?1");
  stmt.BindInt64(1, image_id);
  HDDNET_CHECK(stmt.Step(), "Database ", path_, ": image ", image_id, " has no keypoints");
  const int64_t rows = stmt.Int64(0);
  const int64_t cols = stmt.Int64(1);
  const auto blob = stmt.Blob(2);
  if (rows == 0 && blob.second == 0) return {};
  HDDNET_CHECK(rows >= 0 && (cols == 2 || cols == 4 || cols == 6) &&
                   blob.second == static_cast<size_t>(rows * cols) * sizeof(float),
               "Database ", path_, ": keypoints of image ", image_id,
               " are not a float32 N x {2,4,6} blob (rows ", rows, ", cols ", cols, ", ",
               blob.second, " bytes)");
  std::vector<float> data(static_cast<size_t>(rows * cols));
  std::memcpy(data.data(), blob.first, blob.second);
  FeatureKeypoints keypoints(static_cast<size_t>(rows));
  for (size_t i = 0; i < keypoints.size(); ++i) {
    const float* r = &data[i * static_cast<size_t>(cols)];
    FeatureKeypoint& kp = keypoints[i];
    kp.x = r[0];
    kp.y = r[1];
    if (cols == 4) {
      kp.scale = r[2];
      kp.orientation = r[3];
    } else if (cols == 6) {
      // (a11, a12, a21, a22): COLMAP's FeatureKeypoint::ComputeScale / ComputeOrientation.
      const float a11 = r[2], a12 = r[3], a21 = r[4], a22 = r[5];
      kp.scale = 0.5f * (std::sqrt(a11 * a11 + a21 * a21) + std::sqrt(a12 * a12 + a22 * a22));
      kp.orientation = std::atan2(a21, a11);
    }
  }
  return keypoints;
}

bool Database::KeepLargestScaleFeatures(image_t image_id, size_t max_num_features) {
  HDDNET_CHECK(!HasFeatureRecordsTable() || !ReadFeatureRecord(image_id).has_value(), "Database ",
               path_, ": image ", image_id,
               " has HDD-Net features; extract them with --HDDNetExtraction.max_num_features "
               "instead of cutting them");
  const FeatureKeypoints keypoints = ReadKeypoints(image_id);  // checks the blob
  if (keypoints.size() <= max_num_features) return false;
  Statement kq(db_, path_, "SELECT cols, data FROM keypoints WHERE image_id = ?1");
  kq.BindInt64(1, image_id);
  HDDNET_CHECK(kq.Step(), "Database ", path_, ": image ", image_id, " has no keypoints");
  const int64_t kcols = kq.Int64(0);
  const auto kblob = kq.Blob(1);
  Statement dq(db_, path_, "SELECT rows, data FROM descriptors WHERE image_id = ?1");
  dq.BindInt64(1, image_id);
  HDDNET_CHECK(dq.Step(), "Database ", path_, ": image ", image_id,
               " has keypoints but no descriptors");
  const auto dblob = dq.Blob(1);
  HDDNET_CHECK(dq.Int64(0) == static_cast<int64_t>(keypoints.size()) &&
                   dblob.second % keypoints.size() == 0,
               "Database ", path_, ": image ", image_id, " has ", keypoints.size(),
               " keypoints but ", dq.Int64(0), " descriptor rows (", dblob.second, " bytes)");
  std::vector<size_t> order(keypoints.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return keypoints[a].scale > keypoints[b].scale; });
  order.resize(max_num_features);
  std::sort(order.begin(), order.end());
  const size_t krow = static_cast<size_t>(kcols) * sizeof(float);
  const size_t drow = dblob.second / keypoints.size();
  std::vector<uint8_t> k(order.size() * krow), d(order.size() * drow);
  for (size_t i = 0; i < order.size(); ++i) {
    std::memcpy(&k[i * krow], static_cast<const uint8_t*>(kblob.first) + order[i] * krow, krow);
    std::memcpy(&d[i * drow], static_cast<const uint8_t*>(dblob.first) + order[i] * drow, drow);
  }
  for (const auto& [table, blob] : {std::pair<const char*, const std::vector<uint8_t>*>{"keypoints", &k},
                                    {"descriptors", &d}}) {
    Statement u(db_, path_, Msg("UPDATE ", table, " SET rows = ?1, data = ?2 WHERE image_id = ?3"));
    u.BindInt64(1, static_cast<int64_t>(order.size()));
    u.BindBlob(2, blob->data(), blob->size());
    u.BindInt64(3, image_id);
    u.Step();
  }
  return true;
}

bool Database::ExistsKeypoints(image_t image_id) const {
  return ExistsRow("keypoints", "image_id", image_id);
}

size_t Database::NumKeypoints(image_t image_id) const {
  Statement stmt(db_, path_, "SELECT rows FROM keypoints WHERE image_id = ?1");
  stmt.BindInt64(1, image_id);
  HDDNET_CHECK(stmt.Step(), "Database ", path_, ": image ", image_id, " has no keypoints");
  const int64_t rows = stmt.Int64(0);
  HDDNET_CHECK(rows >= 0, "Database ", path_, ": keypoints of image ", image_id, " have ", rows,
               " rows");
  return static_cast<size_t>(rows);
}

// --- Descriptors ---------------------------------------------------------------------

void Database::WriteDescriptors(image_t image_id, const FeatureDescriptors& descriptors) {
  HDDNET_CHECK(ExistsImage(image_id), "Database ", path_,
               ": cannot write descriptors of image ", image_id, ", which does not exist");
  HDDNET_CHECK(!ExistsDescriptors(image_id), "Database ", path_, ": image ", image_id,
               " already has descriptors (delete its features first)");
  const bool typed = schema_.descriptors_have_type;
  Statement stmt(db_, path_,
                 typed ? "INSERT INTO descriptors(image_id, rows, cols, data, type) "
                         "VALUES(?1, ?2, ?3, ?4, ?5)"
                       : "INSERT INTO descriptors(image_id, rows, cols, data) VALUES(?1, ?2, ?3, ?4)");
  stmt.BindInt64(1, image_id);
  stmt.BindInt64(2, descriptors.rows());
  // COLMAP 4 counts a float descriptor's columns in bytes (FeatureDescriptorsFloat).
  stmt.BindInt64(3, descriptors.cols() * (typed ? int64_t{sizeof(float)} : 1));
  // Row-major storage is exactly COLMAP's blob layout.
  stmt.BindBlob(4, descriptors.data(), static_cast<size_t>(descriptors.size()) * sizeof(float));
  if (typed) stmt.BindInt64(5, kColmap4UndefinedDescriptorType);
  stmt.Step();
}

FeatureDescriptors Database::ReadDescriptorsFloat(image_t image_id) const {
  const bool typed = schema_.descriptors_have_type;
  Statement stmt(db_, path_,
                 typed ? "SELECT rows, cols, data, type FROM descriptors WHERE image_id = ?1"
                       : "SELECT rows, cols, data FROM descriptors WHERE image_id = ?1");
  stmt.BindInt64(1, image_id);
  HDDNET_CHECK(stmt.Step(), "Database ", path_, ": image ", image_id, " has no descriptors");
  const int64_t rows = stmt.Int64(0);
  int64_t cols = stmt.Int64(1);
  const auto blob = stmt.Blob(2);
  // A row written as 3.8 before COLMAP 4 upgraded the database got the new column's
  // default (0, SIFT) but kept cols = D and 4 bytes per value: still ours (the
  // hddnet_features check below decides), where a real SIFT row has 1 byte per value.
  const bool pre_upgrade_row =
      typed && stmt.Int64(3) == 0 && rows >= 0 && cols >= 0 &&
      blob.second == static_cast<size_t>(rows) * static_cast<size_t>(cols) * sizeof(float) &&
      rows * cols > 0;
  if (typed && !pre_upgrade_row) {
    HDDNET_CHECK(stmt.Int64(3) == kColmap4UndefinedDescriptorType, "Database ", path_,
                 ": descriptors of image ", image_id, " are of COLMAP descriptor type ",
                 stmt.Int64(3), " (0 = SIFT, 1-2 = ALIKED), not hddnet's (",
                 kColmap4UndefinedDescriptorType, ")");
    HDDNET_CHECK(cols % sizeof(float) == 0, "Database ", path_, ": descriptors of image ",
                 image_id, " have ", cols, " byte columns, not a whole number of floats");
    cols /= sizeof(float);
  }
  HDDNET_CHECK(rows >= 0 && cols >= 0, "Database ", path_, ": descriptors of image ", image_id,
               " have a negative size");
  const size_t num_values = static_cast<size_t>(rows) * static_cast<size_t>(cols);
  if (blob.second != num_values * sizeof(float)) {
    HDDNET_CHECK(blob.second != num_values, "Database ", path_, ": descriptors of image ",
                 image_id, " are uint8 (", rows, " x ", cols,
                 ", e.g. COLMAP SIFT), not float32: they were not written by hddnet");
    throw Error(Msg("Database ", path_, ": descriptors of image ", image_id,
                    " are not a float32 N x D blob (rows ", rows, ", cols ", cols, ", ",
                    blob.second, " bytes)"));
  }
  // Sizes alone cannot prove the element type; our own record of the image must agree.
  const std::optional<FeatureRecord> record = ReadFeatureRecord(image_id);
  HDDNET_CHECK(record.has_value(), "Database ", path_, ": image ", image_id,
               " has descriptors but no hddnet_features row: they were not written by hddnet");
  HDDNET_CHECK(record->descriptor_type == kDescriptorTypeFloat32, "Database ", path_,
               ": hddnet_features says the descriptors of image ", image_id, " are '",
               record->descriptor_type, "', not '", kDescriptorTypeFloat32, "'");
  HDDNET_CHECK(record->num_keypoints == rows && (rows == 0 || record->descriptor_dim == cols),
               "Database ", path_, ": descriptors of image ", image_id, " (", rows, " x ", cols,
               ") disagree with its hddnet_features row (", record->num_keypoints, " x ",
               record->descriptor_dim, ")");
  FeatureDescriptors descriptors(rows, cols);
  if (blob.second > 0) std::memcpy(descriptors.data(), blob.first, blob.second);
  return descriptors;
}

bool Database::ExistsDescriptors(image_t image_id) const {
  return ExistsRow("descriptors", "image_id", image_id);
}

// --- Feature records -----------------------------------------------------------------

namespace {

constexpr const char* kFeatureColumns =
    "image_id, descriptor_type, descriptor_dim, model_hash, options_text, num_keypoints, "
    "created_utc";

FeatureRecord ReadFeatureRow(const Statement& stmt) {
  FeatureRecord r;
  r.image_id = static_cast<image_t>(stmt.Int64(0));
  r.descriptor_type = stmt.Text(1);
  r.descriptor_dim = static_cast<int>(stmt.Int64(2));
  r.model_hash = stmt.Text(3);
  r.options_text = stmt.Text(4);
  r.num_keypoints = static_cast<int>(stmt.Int64(5));
  r.created_utc = stmt.Text(6);
  return r;
}

}  // namespace

void Database::WriteFeatureRecord(const FeatureRecord& record) {
  HDDNET_CHECK(ExistsImage(record.image_id), "Database ", path_,
               ": cannot write the feature record of image ", record.image_id,
               ", which does not exist");
  HDDNET_CHECK(!record.descriptor_type.empty() && record.descriptor_dim >= 0 &&
                   record.num_keypoints >= 0,
               "Database ", path_, ": invalid feature record for image ", record.image_id);
  Statement stmt(db_, path_,
                 Msg("INSERT OR REPLACE INTO hddnet_features(", kFeatureColumns,
                     ") VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7)"));
  stmt.BindInt64(1, record.image_id);
  stmt.BindText(2, record.descriptor_type);
  stmt.BindInt64(3, record.descriptor_dim);
  stmt.BindText(4, record.model_hash);
  stmt.BindText(5, record.options_text);
  stmt.BindInt64(6, record.num_keypoints);
  stmt.BindText(7, record.created_utc);
  stmt.Step();
}

std::optional<FeatureRecord> Database::ReadFeatureRecord(image_t image_id) const {
  Statement stmt(db_, path_,
                 Msg("SELECT ", kFeatureColumns, " FROM hddnet_features WHERE image_id = ?1"));
  stmt.BindInt64(1, image_id);
  if (!stmt.Step()) return std::nullopt;
  return ReadFeatureRow(stmt);
}

std::vector<FeatureRecord> Database::ReadAllFeatureRecords() const {
  Statement stmt(db_, path_,
                 Msg("SELECT ", kFeatureColumns, " FROM hddnet_features ORDER BY image_id"));
  std::vector<FeatureRecord> records;
  while (stmt.Step()) records.push_back(ReadFeatureRow(stmt));
  return records;
}

void Database::DeleteFeatures(image_t image_id) {
  Transaction transaction(this);
  for (const char* table : {"keypoints", "descriptors", "hddnet_features"}) {
    Statement stmt(db_, path_, Msg("DELETE FROM ", table, " WHERE image_id = ?1"));
    stmt.BindInt64(1, image_id);
    stmt.Step();
  }
  // pair_id = min * K + max with max < K, so pair_id / K = min and pair_id % K = max.
  for (const char* table : {"matches", "two_view_geometries"}) {
    Statement stmt(db_, path_,
                   Msg("DELETE FROM ", table, " WHERE pair_id / ", kMaxNumImages,
                       " = ?1 OR pair_id % ", kMaxNumImages, " = ?1"));
    stmt.BindInt64(1, image_id);
    stmt.Step();
  }
  transaction.Commit();
}

size_t CutFeaturesToLargestScale(const std::string& path, size_t max_num_features) {
  HDDNET_CHECK(max_num_features >= 1, "max_num_features must be >= 1");
  std::ostringstream quiet;
  const auto lock = DatabaseWriteLock::Acquire(path, "feature_cutter", /*wait=*/false, quiet);
  const auto db = Database::Open(path);
  HDDNET_CHECK(db->NumMatchesRows() == 0 && db->NumTwoViewGeometryRows() == 0, "Database ", path,
               " has matches: cutting features would change their indices (cut before matching)");
  Database::Transaction transaction(db.get());
  size_t cut = 0;
  for (const ImageRecord& image : db->ReadAllImages())
    if (db->ExistsKeypoints(image.image_id) &&
        db->KeepLargestScaleFeatures(image.image_id, max_num_features))
      ++cut;
  transaction.Commit();
  return cut;
}

}  // namespace hddnet
