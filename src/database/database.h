#pragma once
// A COLMAP database (SQLite) reader/writer that needs no COLMAP headers: the Debian
// colmap package ships only the executable, so the schema is reimplemented. New files get
// COLMAP 3.8's schema; 3.10 to 4.x databases are written in their own layout (ColmapSchema).
//
// Conventions (they are COLMAP 3.8's; breaking one silently corrupts a reconstruction):
// - Pixels: the centre of the upper-left pixel is (0.5, 0.5), i.e. OpenCV/array
//   coordinates + kColmapPixelOffset. Keypoints are stored exactly as given: the caller
//   has already applied the offset (features/types.h).
// - Keypoints: float32 blob, rows = N, cols = 4: (x, y, scale, orientation). COLMAP
//   aborts on negative scales, so WriteKeypoints rejects them. Reading also accepts
//   COLMAP's 2-column (x, y) and 6-column (x, y, a11, a12, a21, a22) layouts.
// - Image pairs: pair_id = min(id1, id2) * 2147483647 + max(id1, id2). Column 0 of a
//   matches / two_view_geometries blob holds keypoint indices of the SMALLER image id,
//   so WriteMatches swaps the columns when id1 > id2, and the readers swap back so the
//   caller always sees indices in the order it asked for.
// - Descriptors: HDD-Net's are float32, stored losslessly as rows = N, cols = D,
//   data = N*D float32 row-major. COLMAP 3.8 reads descriptors as uint8
//   (rows * cols bytes) and CHECK-aborts on the size mismatch, so any stock COLMAP
//   command that reads descriptors (exhaustive/sequential/vocab-tree matcher,
//   matches_importer on pairs without matches) stops loudly instead of matching garbage.
//   Commands that never read them (matches_importer --match_type pairs on pairs that
//   already have matches, mapper, point_triangulator, image_registrator) work.
// - hddnet_features: a table of our own, one row per image whose features this library
//   wrote (descriptor type and dimension, model hash, options). Resume/overwrite logic
//   decides from it, never from blob sizes. COLMAP ignores unknown tables.
// - Opening never damages a file: a non-SQLite file or an SQLite database whose
//   COLMAP-named tables have incompatible columns is rejected before anything is written.
//
// Not thread-safe: use one Database per thread (SQLite serialises writers anyway).
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "features/types.h"
#include "image/camera_models.h"

struct sqlite3;

namespace hddnet {

using camera_t = uint32_t;
using image_t = uint32_t;
using pair_t = uint64_t;

// COLMAP 3.8's bound on image ids (INT32_MAX); also the pair-id multiplier.
constexpr uint64_t kMaxNumImages = 2147483647;

// COLMAP 3.8's formula: the smaller id first.
// The COLMAP version whose schema a database has, told from its tables and columns
// (newest first: 4.x descriptors.type; 3.12+ rigs / frames; 3.10+ pose_priors or images
// without prior_*), never from blob sizes, and the layout differences writes follow:
// - images.prior_* (3.8 and older) or none (3.10+: pose priors cannot be written there);
// - rigs / frames (3.12+): each new image gets a frame (frame_data links it) in a
//   one-camera rig, as COLMAP 4's extractor writes them, unless the database has images
//   but no frames at all (a 3.8 database COLMAP 4 upgraded): COLMAP then makes them in
//   memory for every image, and a partial set would fail its check;
// - descriptors.type (4.x): our float32 N x D rows are stored as COLMAP 4 stores float
//   descriptors, cols = 4 D bytes, with type kColmap4UndefinedDescriptorType (-1), so a
//   COLMAP command that needs SIFT or ALIKED descriptors refuses them instead of
//   misreading them.
struct ColmapSchema {
  std::string version;   // e.g. "COLMAP 3.8", "COLMAP 4.x"
  std::string evidence;  // what told it, e.g. "column descriptors.type; user_version 4030000"
  int64_t user_version = 0;
  bool images_have_priors = true;
  bool has_frames = false;
  bool descriptors_have_type = false;
  bool Is38Layout() const;  // what COLMAP 3.8 itself reads and writes
};
ColmapSchema DetectColmapSchema(sqlite3* handle, const std::string& path);
// Before running a COLMAP 3.8 executable (`command`, e.g. "matches_importer") on a database:
// throws Error naming the schema found unless it is 3.8's. 3.8 would rewrite a newer
// database's user_version and read its images with columns that are not there.
void CheckDatabaseForColmap38(const std::string& path, const std::string& command);
// COLMAP 4's FeatureExtractorType::UNDEFINED: HDD-Net is none of its types (SIFT = 0,
// ALIKED_N16ROT = 1, ...).
constexpr int kColmap4UndefinedDescriptorType = -1;

pair_t ImagePairToPairId(image_t image_id1, image_t image_id2);
// Inverse of ImagePairToPairId: *image_id1 < *image_id2.
void PairIdToImagePair(pair_t pair_id, image_t* image_id1, image_t* image_id2);


// COLMAP 3.8 TwoViewGeometry::ConfigurationType values.
constexpr int kTwoViewUndefined = 0;
constexpr int kTwoViewDegenerate = 1;
constexpr int kTwoViewCalibrated = 2;
constexpr int kTwoViewUncalibrated = 3;
constexpr int kTwoViewPlanar = 4;
constexpr int kTwoViewPanoramic = 5;
constexpr int kTwoViewPlanarOrPanoramic = 6;
constexpr int kTwoViewWatermark = 7;
constexpr int kTwoViewMultiple = 8;

// Element type recorded in FeatureRecord::descriptor_type for the float32 descriptors
// WriteDescriptors stores.
constexpr const char* kDescriptorTypeFloat32 = "float32";

struct Camera {
  camera_t camera_id = 0;
  int model_id = kPinhole;
  uint64_t width = 0, height = 0;
  std::vector<double> params;  // stored as a float64 blob
  bool prior_focal_length = false;
};

struct ImageRecord {
  image_t image_id = 0;
  std::string name;  // relative to the image folder, '/'-separated; unique
  camera_t camera_id = 0;
  // Pose prior (qw, qx, qy, qz) and (tx, ty, tz); NaN is stored as NULL and NULL read
  // back as NaN, as COLMAP does.
  std::array<double, 4> prior_q{std::nan(""), std::nan(""), std::nan(""), std::nan("")};
  std::array<double, 3> prior_t{std::nan(""), std::nan(""), std::nan("")};
};

// One row of hddnet_features: what produced the features of an image.
struct FeatureRecord {
  image_t image_id = 0;
  std::string descriptor_type = kDescriptorTypeFloat32;
  int descriptor_dim = 0;
  std::string model_hash;    // e.g. HashFile() of the model file
  std::string options_text;  // canonical text of the extraction options
  int num_keypoints = 0;
  std::string created_utc;   // ISO 8601, e.g. "2024-01-31T12:00:00Z"
};

using FeatureMatch = std::pair<uint32_t, uint32_t>;  // (index in image 1, index in image 2)
using FeatureMatches = std::vector<FeatureMatch>;

struct TwoViewGeometry {
  int config = kTwoViewUndefined;
  FeatureMatches inlier_matches;  // in the requested (id1, id2) order
  // Matrices in the requested order (F/E transposed, H inverted when swapped); zero
  // when COLMAP stored none (it writes empty blobs for pairs without inliers).
  Eigen::Matrix3d F = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d E = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  // COLMAP's relative pose of image 2 from image 1 (quaternion w, x, y, z), inverted when
  // swapped; identity when none is stored.
  Eigen::Vector4d qvec{1, 0, 0, 0};
  Eigen::Vector3d tvec = Eigen::Vector3d::Zero();
};

class Database {
 public:
  // Opens `path`, creating it with COLMAP 3.8's schema (plus hddnet_features) if it is
  // missing or empty. Throws Error naming the path, without modifying the file, when it
  // is not an SQLite database or its COLMAP tables have incompatible columns.
  static std::unique_ptr<Database> Open(const std::string& path);
  // Reading only (SQLITE_OPEN_READONLY): the same checks, nothing created or upgraded; the
  // file must exist. Writes through it fail.
  static std::unique_ptr<Database> OpenReadOnly(const std::string& path);
  ~Database();
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  const std::string& path() const { return path_; }

  // RAII scope: begins a transaction (a savepoint when nested), rolls back unless
  // Commit() was called. Must not outlive the Database.
  class Transaction {
   public:
    explicit Transaction(Database* database);
    ~Transaction();
    Transaction(const Transaction&) = delete;
    Transaction& operator=(const Transaction&) = delete;
    void Commit();

   private:
    Database* database_;
    int depth_;
    bool done_ = false;
  };

  // Cameras. With use_camera_id the given id is used (it must be > 0), else SQLite picks.
  camera_t WriteCamera(const Camera& camera, bool use_camera_id = false);
  void UpdateCamera(const Camera& camera);
  std::optional<Camera> ReadCamera(camera_t camera_id) const;
  std::vector<Camera> ReadAllCameras() const;
  bool ExistsCamera(camera_t camera_id) const;

  // Images. The camera must exist (COLMAP's foreign key).
  image_t WriteImage(const ImageRecord& image, bool use_image_id = false);
  std::optional<ImageRecord> ReadImage(image_t image_id) const;
  std::optional<ImageRecord> ReadImageWithName(const std::string& name) const;
  std::vector<ImageRecord> ReadAllImages() const;
  bool ExistsImage(image_t image_id) const;
  bool ExistsImageWithName(const std::string& name) const;

  // Keypoints: written as float32 N x 4; throws if the image already has keypoints
  // (use DeleteFeatures first). Read from 2, 4 or 6 columns; score and level are 0.
  // ReadKeypoints throws if the image has no keypoints row (see ExistsKeypoints).
  void WriteKeypoints(image_t image_id, const FeatureKeypoints& keypoints);
  FeatureKeypoints ReadKeypoints(image_t image_id) const;
  bool ExistsKeypoints(image_t image_id) const;
  // The image's keypoint count (the row's `rows`) without reading the blob; throws as
  // ReadKeypoints does when the image has no keypoints row.
  size_t NumKeypoints(image_t image_id) const;

  // Descriptors: written as float32 N x D. ReadDescriptorsFloat throws unless the blob
  // is float32 N x D and matches the image's hddnet_features row (type kDescriptorTypeFloat32,
  // dimension and count), or if the image has no descriptors row.
  // Keeps the `max_num_features` keypoints of largest scale of an image that has more
  // (COLMAP's own ranking of its SIFT features; ties and the kept rows keep their order),
  // with their descriptor rows, whatever the descriptors' type: the paper's protocol of
  // equal keypoint counts against COLMAP's max_num_features, which returns up to ~1.6x as
  // many through extra orientations. Returns whether the image was cut. Refuses images
  // with HDD-Net feature records (extract those with the budget instead); the caller
  // refuses databases with matches, whose indices would change.
  bool KeepLargestScaleFeatures(image_t image_id, size_t max_num_features);
  void WriteDescriptors(image_t image_id, const FeatureDescriptors& descriptors);
  FeatureDescriptors ReadDescriptorsFloat(image_t image_id) const;
  bool ExistsDescriptors(image_t image_id) const;

  // hddnet_features rows. WriteFeatureRecord replaces an existing row of the image.
  void WriteFeatureRecord(const FeatureRecord& record);
  std::optional<FeatureRecord> ReadFeatureRecord(image_t image_id) const;
  std::vector<FeatureRecord> ReadAllFeatureRecords() const;

  // Deletes the image's keypoints, descriptors, hddnet_features row and every matches /
  // two_view_geometries row of a pair that involves it (they would be stale).
  void DeleteFeatures(image_t image_id);

  // Matches, uint32 N x 2, columns swapped when image_id1 > image_id2. Throws if the pair
  // already has matches, or unless both images have keypoints and every index is in range
  // (COLMAP would read past the keypoints). ReadMatches returns an empty list for a pair without a row.
  void WriteMatches(image_t image_id1, image_t image_id2, const FeatureMatches& matches);
  FeatureMatches ReadMatches(image_t image_id1, image_t image_id2) const;
  bool ExistsMatches(image_t image_id1, image_t image_id2) const;

  // Two-view geometries as COLMAP 3.8 stores them (F, E, H as row-major float64 3x3,
  // qvec (1,0,0,0), tvec 0). `geometry` is given in the (id1, id2) order.
  void WriteTwoViewGeometry(image_t image_id1, image_t image_id2,
                            const TwoViewGeometry& geometry);
  std::optional<TwoViewGeometry> ReadTwoViewGeometry(image_t image_id1,
                                                     image_t image_id2) const;
  bool ExistsTwoViewGeometry(image_t image_id1, image_t image_id2) const;
  // Every pair with a matches / two_view_geometries row, (smaller id, larger id), in
  // pair-id order: one query, where ExistsMatches over all pairs would be N^2 queries.
  std::vector<std::pair<image_t, image_t>> ReadMatchedPairs() const;
  std::vector<std::pair<image_t, image_t>> ReadTwoViewGeometryPairs() const;
  bool HasFeatureRecordsTable() const;  // false for a database hddnet never wrote

  void ClearMatches();
  void ClearTwoViewGeometries();

  const ColmapSchema& schema() const { return schema_; }

  size_t NumCameras() const;
  size_t NumImages() const;
  size_t NumKeypointsRows() const;
  size_t NumDescriptorsRows() const;
  size_t NumMatchesRows() const;
  size_t NumTwoViewGeometryRows() const;
  size_t NumFeatureRecords() const;

 private:
  Database(const std::string& path, sqlite3* db);
  static std::unique_ptr<Database> OpenImpl(const std::string& path, bool read_only);
  std::vector<std::pair<image_t, image_t>> ReadPairIds(const char* table) const;
  void Exec(const std::string& sql) const;
  // Open's writing part: COLMAP's pragmas, the tables, the column upgrades.
  void InitializeSchema(const std::vector<std::string>& alters, bool set_user_version);
  size_t CountRows(const char* table) const;
  bool ExistsRow(const char* table, const char* key_column, int64_t key) const;

  // Frame and rig rows for a new image (3.12+ layouts), see ColmapSchema.
  void WriteFrameForImage(image_t image_id, camera_t camera_id);

  std::string path_;
  sqlite3* db_ = nullptr;
  int transaction_depth_ = 0;
  ColmapSchema schema_;
};

// Database::KeepLargestScaleFeatures on every image of the database at `path`, in one
// transaction under the write lock (DatabaseWriteLock, not waiting). Refuses a database
// with matches or two-view geometries. Returns the number of images cut.
size_t CutFeaturesToLargestScale(const std::string& path, size_t max_num_features);

}  // namespace hddnet
