#pragma once
// The native localiser: each query's 2D-3D correspondences come through its matches to
// the reference images' triangulated points (the query keypoint, the 3D point its
// matched reference keypoint observes; duplicates removed, as hloc's localize_sfm does),
// then P3P LO-RANSAC and a robust refinement (geometry/absolute_pose.h), the query's
// intrinsics fixed. Every query gets a pose: one that cannot be localised gets the pose
// of its best-matching reference image (the most matches), flagged, as hloc does, so a
// submission always has a line per query. The reference model is never modified.
#include <string>
#include <utility>
#include <vector>

#include "geometry/absolute_pose.h"
#include "localization/reconstruction.h"

namespace hddnet {

struct LocalizerOptions {
  AbsolutePoseOptions pose;
  // Which matches of a query-reference pair give correspondences: "raw" (the matches
  // table, as hloc), "verified" (two_view_geometries inliers, as colmap image_registrator)
  // or "auto" (verified where the pair has a geometry row, raw otherwise).
  std::string match_source = "auto";
  int num_threads = -1;  // over queries; -1 = all cores
  void Check() const;    // throws Error naming the bad option
};

// A query: its name in the database and its intrinsics (from the query list).
struct LocalizationQuery {
  std::string name;
  int camera_model_id = 0;
  std::vector<double> camera_params;
};

struct QueryResult {
  std::string name;
  bool localized = false;
  CameraPose pose;             // world-to-camera; the fallback's when !localized
  std::string fallback_image;  // reference image whose pose was given, when !localized
  std::string failure;         // why it was not localised ("" when localized)
  int num_pairs = 0;           // query-reference pairs with matches
  int num_matches = 0;         // matches over those pairs
  int num_correspondences = 0; // distinct 2D-3D correspondences
  int num_inliers = 0;
  double mean_inlier_error = 0;  // pixels
  int num_trials = 0;
  double seconds = 0;            // gathering + estimation
};

// A reference image the pairs name that cannot give correspondences, and why.
struct SkippedReference {
  std::string name;
  std::string reason;
};

// Localises every query against `reference` (a triangulated model whose image ids and 2D
// points are the database's: the output of point_triangulator on this database).
// `pairs` are (query name, reference name) pairs; pairs of two reference images are
// ignored. Results are in query order.
// Partial data is not an error: a reference image with no 2D points in the model (COLMAP's
// point_triangulator leaves an image without a verified pair out of its cache, so it keeps
// its pose and gets no points) is skipped and listed in `skipped` (when given); a query
// without keypoints gets the fallback pose and a failure reason.
// Throws Error when a query or reference image is not in the database, a reference image
// has 2D points in the model but a different keypoint count in the database (the model was
// triangulated from other features), or the model has no 3D points.
std::vector<QueryResult> LocalizeQueries(
    const std::string& database_path, const Reconstruction& reference,
    const std::vector<LocalizationQuery>& queries,
    const std::vector<std::pair<std::string, std::string>>& pairs,
    const LocalizerOptions& options, std::vector<SkippedReference>* skipped = nullptr);

// Query-reference pairs from a list file (`name1 name2` per line, either order, '#'
// comments): each line must name a query and a reference image (or two reference images,
// which are skipped). Throws Error naming the file and line for an image that is neither,
// a query without a reference image, or a line with fewer than two names.
std::vector<std::pair<std::string, std::string>> ReadQueryPairs(
    const std::string& path, const std::vector<LocalizationQuery>& queries,
    const Reconstruction& reference);

// `name qw qx qy qz tx ty tz` per query (the benchmark's format) and a side report: one
// tab-separated line per query with its status, fallback image and counts, after
// '# skipped_reference<TAB>name<TAB>reason' comment lines for the skipped references.
void WriteLocalizationResults(const std::vector<QueryResult>& results,
                              const std::string& poses_path, const std::string& report_path,
                              const std::vector<SkippedReference>& skipped = {});

}  // namespace hddnet
