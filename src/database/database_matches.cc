#include "database/database.h"

#include "database/statement.h"

#include <Eigen/Geometry>
#include <Eigen/LU>

#include <array>
#include <cstring>

namespace hddnet {

using database_internal::HasColumn;
using database_internal::HasTable;
using database_internal::SqliteMessage;
using database_internal::Statement;

namespace {

std::string PairName(image_t id1, image_t id2) { return Msg("(", id1, ", ", id2, ")"); }

// Matches blob in COLMAP's (smaller id, larger id) column order.
std::vector<uint32_t> MatchesToBlob(const FeatureMatches& matches, bool swap) {
  std::vector<uint32_t> blob(2 * matches.size());
  for (size_t i = 0; i < matches.size(); ++i) {
    blob[2 * i + 0] = swap ? matches[i].second : matches[i].first;
    blob[2 * i + 1] = swap ? matches[i].first : matches[i].second;
  }
  return blob;
}

FeatureMatches MatchesFromBlob(const std::string& path, const std::string& what, int64_t rows,
                               int64_t cols, const std::pair<const void*, size_t>& blob,
                               bool swap) {
  if (rows == 0 && blob.second == 0) return {};
  HDDNET_CHECK(rows >= 0 && cols == 2 &&
                   blob.second == static_cast<size_t>(rows) * 2 * sizeof(uint32_t),
               "Database ", path, ": ", what, " is not a uint32 N x 2 blob (rows ", rows,
               ", cols ", cols, ", ", blob.second, " bytes)");
  const uint32_t* data = static_cast<const uint32_t*>(blob.first);
  FeatureMatches matches(static_cast<size_t>(rows));
  for (size_t i = 0; i < matches.size(); ++i) {
    std::memcpy(&matches[i].first, &data[2 * i + (swap ? 1 : 0)], sizeof(uint32_t));
    std::memcpy(&matches[i].second, &data[2 * i + (swap ? 0 : 1)], sizeof(uint32_t));
  }
  return matches;
}

std::array<double, 9> MatrixToRowMajor(const Eigen::Matrix3d& m) {
  std::array<double, 9> a;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) a[3 * r + c] = m(r, c);
  return a;
}

Eigen::Matrix3d MatrixFromBlob(const std::pair<const void*, size_t>& blob) {
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
  if (blob.second != 9 * sizeof(double)) return m;
  double a[9];
  std::memcpy(a, blob.first, sizeof(a));
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = a[3 * r + c];
  return m;
}

// (q, t) maps image 1's camera frame to image 2's: x2 = R(q) x1 + t. The other order is
// x1 = R^T x2 - R^T t. An all-zero quaternion (none stored) stays as it is.
void InvertRelativePose(Eigen::Vector4d* qvec, Eigen::Vector3d* tvec) {
  if (qvec->squaredNorm() == 0) return;
  const Eigen::Quaterniond q((*qvec)(0), (*qvec)(1), (*qvec)(2), (*qvec)(3));
  *tvec = -(q.normalized().conjugate() * *tvec);
  *qvec = Eigen::Vector4d(q.w(), -q.x(), -q.y(), -q.z());
}

// H maps image 1 to image 2; the other order needs its inverse. A zero (absent) or
// singular H is left as it is.
Eigen::Matrix3d InvertHomography(const Eigen::Matrix3d& H) {
  const double det = H.determinant();
  if (det == 0 || !std::isfinite(det)) return H;
  return H.inverse();
}

}  // namespace

// --- Matches and two-view geometries -------------------------------------------------

namespace {

void CheckPair(const std::string& path, image_t id1, image_t id2) {
  HDDNET_CHECK(id1 != id2, "Database ", path, ": image pair ", PairName(id1, id2),
               " has the same image twice");
  HDDNET_CHECK(id1 > 0 && id2 > 0 && id1 < kMaxNumImages && id2 < kMaxNumImages, "Database ",
               path, ": image pair ", PairName(id1, id2), " has an invalid id");
}

}  // namespace

void Database::WriteMatches(image_t image_id1, image_t image_id2, const FeatureMatches& matches) {
  CheckPair(path_, image_id1, image_id2);
  HDDNET_CHECK(!ExistsMatches(image_id1, image_id2), "Database ", path_, ": image pair ",
               PairName(image_id1, image_id2), " already has matches");
  // Out-of-range indices would make COLMAP read past the keypoints, so check them here.
  int64_t num_keypoints[2] = {0, 0};
  const image_t ids[2] = {image_id1, image_id2};
  for (int k = 0; k < 2; ++k) {
    Statement stmt(db_, path_, "SELECT rows FROM keypoints WHERE image_id = ?1");
    stmt.BindInt64(1, ids[k]);
    HDDNET_CHECK(stmt.Step(), "Database ", path_, ": cannot write matches of pair ",
                 PairName(image_id1, image_id2), ": image ", ids[k], " has no keypoints");
    num_keypoints[k] = stmt.Int64(0);
  }
  for (size_t i = 0; i < matches.size(); ++i) {
    HDDNET_CHECK(matches[i].first < num_keypoints[0] && matches[i].second < num_keypoints[1],
                 "Database ", path_, ": match ", i, " (", matches[i].first, ", ",
                 matches[i].second, ") of pair ", PairName(image_id1, image_id2),
                 " is out of range (", num_keypoints[0], " and ", num_keypoints[1],
                 " keypoints)");
  }
  const std::vector<uint32_t> blob = MatchesToBlob(matches, image_id1 > image_id2);
  Statement stmt(db_, path_,
                 "INSERT INTO matches(pair_id, rows, cols, data) VALUES(?1, ?2, ?3, ?4)");
  stmt.BindInt64(1, static_cast<int64_t>(ImagePairToPairId(image_id1, image_id2)));
  stmt.BindInt64(2, static_cast<int64_t>(matches.size()));
  stmt.BindInt64(3, 2);
  stmt.BindBlob(4, blob.data(), blob.size() * sizeof(uint32_t));
  stmt.Step();
}

FeatureMatches Database::ReadMatches(image_t image_id1, image_t image_id2) const {
  CheckPair(path_, image_id1, image_id2);
  Statement stmt(db_, path_, "SELECT rows, cols, data FROM matches WHERE pair_id = ?1");
  stmt.BindInt64(1, static_cast<int64_t>(ImagePairToPairId(image_id1, image_id2)));
  if (!stmt.Step()) return {};
  return MatchesFromBlob(path_, Msg("matches of pair ", PairName(image_id1, image_id2)),
                         stmt.Int64(0), stmt.Int64(1), stmt.Blob(2), image_id1 > image_id2);
}

bool Database::ExistsMatches(image_t image_id1, image_t image_id2) const {
  return ExistsRow("matches", "pair_id",
                   static_cast<int64_t>(ImagePairToPairId(image_id1, image_id2)));
}

void Database::WriteTwoViewGeometry(image_t image_id1, image_t image_id2,
                                    const TwoViewGeometry& geometry) {
  CheckPair(path_, image_id1, image_id2);
  HDDNET_CHECK(!ExistsTwoViewGeometry(image_id1, image_id2), "Database ", path_,
               ": image pair ", PairName(image_id1, image_id2),
               " already has a two-view geometry");
  const bool swap = image_id1 > image_id2;
  const std::vector<uint32_t> blob = MatchesToBlob(geometry.inlier_matches, swap);
  // Stored in COLMAP's (smaller id, larger id) order, row-major.
  const auto F = MatrixToRowMajor(swap ? Eigen::Matrix3d(geometry.F.transpose()) : geometry.F);
  const auto E = MatrixToRowMajor(swap ? Eigen::Matrix3d(geometry.E.transpose()) : geometry.E);
  const auto H = MatrixToRowMajor(swap ? InvertHomography(geometry.H) : geometry.H);
  Eigen::Vector4d qvec = geometry.qvec;
  Eigen::Vector3d tvec = geometry.tvec;
  if (swap) InvertRelativePose(&qvec, &tvec);
  Statement stmt(db_, path_,
                 "INSERT INTO two_view_geometries(pair_id, rows, cols, data, config, F, E, H, "
                 "qvec, tvec) VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)");
  stmt.BindInt64(1, static_cast<int64_t>(ImagePairToPairId(image_id1, image_id2)));
  stmt.BindInt64(2, static_cast<int64_t>(geometry.inlier_matches.size()));
  stmt.BindInt64(3, 2);
  stmt.BindBlob(4, blob.data(), blob.size() * sizeof(uint32_t));
  stmt.BindInt64(5, geometry.config);
  stmt.BindBlob(6, F.data(), sizeof(F));
  stmt.BindBlob(7, E.data(), sizeof(E));
  stmt.BindBlob(8, H.data(), sizeof(H));
  stmt.BindBlob(9, qvec.data(), 4 * sizeof(double));
  stmt.BindBlob(10, tvec.data(), 3 * sizeof(double));
  stmt.Step();
}

std::optional<TwoViewGeometry> Database::ReadTwoViewGeometry(image_t image_id1,
                                                             image_t image_id2) const {
  CheckPair(path_, image_id1, image_id2);
  Statement stmt(db_, path_,
                 "SELECT rows, cols, data, config, F, E, H, qvec, tvec FROM "
                 "two_view_geometries WHERE pair_id = ?1");
  stmt.BindInt64(1, static_cast<int64_t>(ImagePairToPairId(image_id1, image_id2)));
  if (!stmt.Step()) return std::nullopt;
  const bool swap = image_id1 > image_id2;
  TwoViewGeometry geometry;
  geometry.inlier_matches =
      MatchesFromBlob(path_, Msg("two-view geometry of pair ", PairName(image_id1, image_id2)),
                      stmt.Int64(0), stmt.Int64(1), stmt.Blob(2), swap);
  geometry.config = static_cast<int>(stmt.Int64(3));
  geometry.F = MatrixFromBlob(stmt.Blob(4));
  geometry.E = MatrixFromBlob(stmt.Blob(5));
  geometry.H = MatrixFromBlob(stmt.Blob(6));
  const auto q = stmt.Blob(7), t = stmt.Blob(8);
  if (q.second == 4 * sizeof(double) && t.second == 3 * sizeof(double)) {
    std::memcpy(geometry.qvec.data(), q.first, q.second);
    std::memcpy(geometry.tvec.data(), t.first, t.second);
  }
  if (swap) {
    geometry.F.transposeInPlace();
    geometry.E.transposeInPlace();
    geometry.H = InvertHomography(geometry.H);
    InvertRelativePose(&geometry.qvec, &geometry.tvec);
  }
  return geometry;
}

std::vector<std::pair<image_t, image_t>> Database::ReadPairIds(const char* table) const {
  Statement stmt(db_, path_, Msg("SELECT pair_id FROM ", table, " ORDER BY pair_id"));
  std::vector<std::pair<image_t, image_t>> pairs;
  while (stmt.Step()) {
    image_t a = 0, b = 0;
    PairIdToImagePair(static_cast<pair_t>(stmt.Int64(0)), &a, &b);
    pairs.emplace_back(a, b);
  }
  return pairs;
}

std::vector<std::pair<image_t, image_t>> Database::ReadMatchedPairs() const {
  return ReadPairIds("matches");
}

std::vector<std::pair<image_t, image_t>> Database::ReadTwoViewGeometryPairs() const {
  return ReadPairIds("two_view_geometries");
}

bool Database::HasFeatureRecordsTable() const { return HasTable(db_, path_, "hddnet_features"); }

bool Database::ExistsTwoViewGeometry(image_t image_id1, image_t image_id2) const {
  return ExistsRow("two_view_geometries", "pair_id",
                   static_cast<int64_t>(ImagePairToPairId(image_id1, image_id2)));
}

void Database::ClearMatches() { Exec("DELETE FROM matches"); }
void Database::ClearTwoViewGeometries() { Exec("DELETE FROM two_view_geometries"); }

}  // namespace hddnet
