#pragma once
// The reference model of a localisation benchmark: the reference images' known poses and
// intrinsics (an NVM file plus an intrinsics list, as Aachen ships them, or a COLMAP
// model) become an empty COLMAP model with the database's image and camera ids, and
// `colmap point_triangulator` triangulates the database's verified matches into it
// without moving a camera (COLMAP 3.8 keeps poses and intrinsics fixed in that command's
// bundle adjustment whatever the flags; the --Mapper.ba_refine_* 0 flags of the
// workshop's pipeline are passed as well, for newer versions).
#include <string>
#include <vector>

#include "localization/reconstruction.h"
#include "sfm/model_analyzer.h"

namespace hddnet {

class Database;

// A reference image: its name (as in the database), pose and intrinsics.
struct ReferenceImage {
  ImageIntrinsics intrinsics;  // intrinsics.name is the image name
  CameraPose pose;
};

// The reference images of `reference_path`: an .nvm file (intrinsics from
// `intrinsics_path`, required: NVM's focal length and radial term are VisualSfM's, not a
// COLMAP camera) or a COLMAP model folder, text or binary (intrinsics from the model,
// or from `intrinsics_path` where given). An NVM image missing from the intrinsics list is
// an error naming both files. Sorted by name.
std::vector<ReferenceImage> ReadReferenceImages(const std::string& reference_path,
                                                const std::string& intrinsics_path);

// The empty model point_triangulator starts from: one camera per database camera used,
// with the given intrinsics (they override the database's, as COLMAP does with a model's
// cameras), the reference images with their database ids and poses and no 2D points.
// `other_cameras` add cameras only (WriteKnownIntrinsics checks its list this way; a text
// model cannot mark a focal length as known, so it does not help image_registrator). Throws Error
// for an image missing from the database, a size that differs from the database camera's,
// and two images of one database camera with different intrinsics.
Reconstruction BuildEmptyReferenceModel(const Database& database,
                                        const std::vector<ReferenceImage>& references,
                                        const std::vector<ImageIntrinsics>& other_cameras);

// Writes the intrinsics into the database cameras of the listed images, marked as known
// (prior_focal_length 1), in one transaction: `colmap image_registrator` then uses the
// queries' true intrinsics instead of estimating a focal length. (Cameras in a text model
// cannot carry that mark.) Same errors as BuildEmptyReferenceModel; returns the count of
// cameras written.
int WriteKnownIntrinsics(Database* database, const std::vector<ImageIntrinsics>& intrinsics);

struct PointTriangulatorOptions {
  std::string database_path;     // features, matches and two_view_geometries
  std::string image_path;        // for the points' colours
  std::string reference_path;    // .nvm file or COLMAP model folder
  std::string intrinsics_path;   // `name MODEL W H params...` of the reference images
  std::string output_path;       // created; gets empty/ (the input) and the model itself
  std::string colmap_executable; // "" = ColmapExecutable()
  // Passed to colmap point_triangulator verbatim, e.g. {"--Mapper.tri_min_angle", "1"}.
  std::vector<std::string> extra_args;
  void Check() const;  // throws Error naming the bad option
};

struct PointTriangulatorResult {
  std::string model_path;  // output_path (binary, as COLMAP writes it)
  ModelStatistics statistics;
  int num_reference_images = 0;
};

// Builds the empty model into output_path/empty, runs `colmap point_triangulator` into
// output_path (its log: output_path/point_triangulator.log) and analyses the result. The
// database is only read (COLMAP's point_triangulator does not write it). Throws Error with
// the failed command and the end of COLMAP's log.
PointTriangulatorResult TriangulateReferenceModel(const PointTriangulatorOptions& options);

}  // namespace hddnet
