#include "localization/localizer.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include "database/database.h"
#include "image/camera_models.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {

void LocalizerOptions::Check() const {
  pose.Check();
  HDDNET_CHECK(match_source == "auto" || match_source == "raw" || match_source == "verified",
               "Localizer.match_source must be auto, raw or verified, got '", match_source, "'");
  HDDNET_CHECK(num_threads == -1 || num_threads >= 1,
               "Localizer.num_threads must be -1 (all cores) or >= 1, got ", num_threads);
}

namespace {

struct ReferenceEntry {
  image_t database_id = 0;
  const ModelImage* model = nullptr;
};

// The reference images the pairs name, checked against the database once (before the
// threads start), so that a model triangulated from another database is an error, not
// correspondences to the wrong points. An image without 2D points in the model is partial
// data, not a mismatch: it goes to `skipped` and gives no correspondences.
std::map<std::string, ReferenceEntry> CheckReferenceImages(
    const Database& database, const std::map<std::string, const ModelImage*>& model_images,
    const std::vector<std::pair<std::string, std::string>>& pairs,
    std::vector<SkippedReference>* skipped) {
  std::map<std::string, ReferenceEntry> out;
  std::set<std::string> seen;
  for (const auto& p : pairs) {
    if (!seen.insert(p.second).second) continue;
    const auto it = model_images.find(p.second);
    HDDNET_CHECK(it != model_images.end(), "reference image '", p.second,
                 "' is not in the reference model");
    const ModelImage* image = it->second;
    const auto record = database.ReadImageWithName(p.second);
    HDDNET_CHECK(record, "reference image '", p.second, "' is not in the database ",
                 database.path());
    const bool has_keypoints = database.ExistsKeypoints(record->image_id);
    const size_t num_keypoints = has_keypoints ? database.NumKeypoints(record->image_id) : 0;
    if (image->points2D.empty()) {
      skipped->push_back({p.second, num_keypoints == 0
                                        ? std::string("no keypoints in the database")
                                        : Msg("no 2D points in the reference model (", num_keypoints,
                                              " keypoints in the database; not triangulated: no "
                                              "verified pair)")});
      continue;
    }
    HDDNET_CHECK(has_keypoints, "reference image '", p.second,
                 "' has no keypoints in the database ", database.path());
    HDDNET_CHECK(num_keypoints == image->points2D.size(), "reference image '", p.second,
                 "' has ", image->points2D.size(), " 2D points in the reference model but ",
                 num_keypoints, " keypoints in the database ", database.path(),
                 ": the model was not triangulated from this database's features");
    out[p.second] = {record->image_id, image};
  }
  return out;
}

QueryResult LocalizeOne(const Database& database, const Reconstruction& reference,
                        const LocalizationQuery& query,
                        const std::vector<const std::string*>& reference_names,
                        const std::map<std::string, ReferenceEntry>& references,
                        int num_skipped_references, const LocalizerOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  QueryResult r;
  r.name = query.name;
  const auto record = database.ReadImageWithName(query.name);
  HDDNET_CHECK(record, "query '", query.name, "' is not in the database ", database.path());
  // A query without keypoints (a blank photo, a failed extraction) falls back like any other.
  const FeatureKeypoints keypoints = database.ExistsKeypoints(record->image_id)
                                         ? database.ReadKeypoints(record->image_id)
                                         : FeatureKeypoints();

  // (query keypoint, 3D point) once each, in first-seen order (deterministic).
  std::vector<Eigen::Vector2d> points2D;
  std::vector<Eigen::Vector3d> points3D;
  std::set<std::pair<uint32_t, point3D_t>> seen;
  const std::string* best_reference = nullptr;
  int best_matches = -1;
  for (const std::string* name : reference_names) {
    const ReferenceEntry& ref = references.at(*name);
    FeatureMatches matches;
    const bool want_verified = options.match_source != "raw";
    std::optional<TwoViewGeometry> geometry;
    if (want_verified) geometry = database.ReadTwoViewGeometry(record->image_id, ref.database_id);
    if (geometry) {
      matches = std::move(geometry->inlier_matches);
    } else if (options.match_source != "verified") {
      matches = database.ReadMatches(record->image_id, ref.database_id);
    }
    if (static_cast<int>(matches.size()) > best_matches) {
      best_matches = static_cast<int>(matches.size());
      best_reference = name;
    }
    if (matches.empty()) continue;
    ++r.num_pairs;
    r.num_matches += static_cast<int>(matches.size());
    for (const FeatureMatch& m : matches) {
      HDDNET_CHECK(m.first < keypoints.size() && m.second < ref.model->point3D_ids.size(),
                   "a match of the pair '", query.name, "' - '", *name, "' in ", database.path(),
                   " indexes past the keypoints");
      const point3D_t id = ref.model->point3D_ids[m.second];
      if (id == kInvalidPoint3DId || !seen.insert({m.first, id}).second) continue;
      points2D.emplace_back(keypoints[m.first].x, keypoints[m.first].y);
      points3D.push_back(reference.points3D.at(id).xyz);
    }
  }
  r.num_correspondences = static_cast<int>(points2D.size());

  if (r.num_correspondences >= 4) {
    const AbsolutePoseResult pose = EstimateAbsolutePose(
        query.camera_model_id, query.camera_params, points2D, points3D, options.pose);
    r.num_inliers = pose.num_inliers;
    r.num_trials = pose.num_trials;
    r.mean_inlier_error = pose.mean_inlier_error;
    if (pose.success) {
      r.localized = true;
      r.pose = pose.pose;
    } else {
      r.failure = Msg("too few inliers (", pose.num_inliers, " of ", r.num_correspondences,
                      " correspondences; need ", options.pose.min_num_inliers, " and ratio ",
                      options.pose.min_inlier_ratio, ")");
    }
  } else if (keypoints.empty()) {
    r.failure = "no keypoints in the database";
  } else if (reference_names.empty()) {
    r.failure = num_skipped_references > 0
                    ? Msg("no usable reference image (", num_skipped_references,
                          " paired ones have no 2D points)")
                    : std::string("no query-reference pairs");
  } else {
    r.failure = Msg("too few 2D-3D correspondences (", r.num_correspondences, ")");
  }
  if (!r.localized) {
    // hloc's fallback: the pose of the best-matching reference image (or, with no pairs,
    // of the model's first image), so the submission still has a line for this query.
    const ModelImage* fallback =
        best_reference ? references.at(*best_reference).model : &reference.images.begin()->second;
    r.fallback_image = fallback->name;
    r.pose = fallback->pose;
  }
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return r;
}

}  // namespace

std::vector<QueryResult> LocalizeQueries(
    const std::string& database_path, const Reconstruction& reference,
    const std::vector<LocalizationQuery>& queries,
    const std::vector<std::pair<std::string, std::string>>& pairs,
    const LocalizerOptions& options, std::vector<SkippedReference>* skipped) {
  options.Check();
  HDDNET_CHECK(!reference.images.empty(), "the reference model has no images");
  HDDNET_CHECK(!reference.points3D.empty(),
               "the reference model has no 3D points: triangulate it first "
               "(hddnet_colmap point_triangulator)");
  std::map<std::string, const ModelImage*> model_images;  // by name, looked up per pair
  for (const auto& [id, image] : reference.images) model_images[image.name] = &image;
  std::map<std::string, size_t> query_index;
  for (size_t i = 0; i < queries.size(); ++i) {
    HDDNET_CHECK(query_index.emplace(queries[i].name, i).second, "query '", queries[i].name,
                 "' is listed twice");
    HDDNET_CHECK(CameraModelSupportsProjection(queries[i].camera_model_id), "query '",
                 queries[i].name, "': camera model ", CameraModelIdToName(queries[i].camera_model_id),
                 " is not supported by the localiser");
    HDDNET_CHECK(!model_images.count(queries[i].name), "query '", queries[i].name,
                 "' is also a reference image of the model");
  }
  // Reference names per query, in pair order, each once.
  std::vector<std::vector<const std::string*>> reference_names(queries.size());
  std::vector<std::pair<std::string, std::string>> query_pairs;
  {
    std::set<std::pair<std::string, std::string>> seen;
    for (const auto& p : pairs) {
      if (!query_index.count(p.first) && model_images.count(p.first) &&
          model_images.count(p.second))
        continue;  // a reference-reference pair: triangulation's, not localisation's
      HDDNET_CHECK(query_index.count(p.first), "pair '", p.first, "' - '", p.second,
                   "': '", p.first, "' is not a query");
      if (seen.insert(p).second) query_pairs.push_back(p);
    }
  }
  std::unique_ptr<Database> database = Database::Open(database_path);
  std::vector<SkippedReference> skipped_here;
  const std::map<std::string, ReferenceEntry> references =
      CheckReferenceImages(*database, model_images, query_pairs, &skipped_here);
  std::vector<int> num_skipped(queries.size(), 0);  // per query: its skipped references
  for (const auto& p : query_pairs) {
    const auto it = references.find(p.second);
    if (it == references.end()) ++num_skipped[query_index.at(p.first)];
    else reference_names[query_index.at(p.first)].push_back(&it->first);
  }
  if (skipped) *skipped = skipped_here;

  std::vector<QueryResult> results(queries.size());
  const int num_threads = ResolveNumThreads(options.num_threads, static_cast<int>(queries.size()));
  std::atomic<size_t> next{0};
  std::vector<std::string> errors(num_threads);
  auto work = [&](int thread, const Database& db) {
    try {
      for (size_t i = next++; i < queries.size(); i = next++)
        results[i] = LocalizeOne(db, reference, queries[i], reference_names[i], references,
                                 num_skipped[i], options);
    } catch (const std::exception& e) {
      errors[thread] = e.what();
      next = queries.size();  // stop the others
    }
  };
  if (num_threads == 1) {
    work(0, *database);
  } else {
    // One connection per thread: a Database is not thread-safe, SQLite readers are.
    std::vector<std::thread> threads;
    for (int t = 0; t < num_threads; ++t) {
      threads.emplace_back([&, t] {
        try {
          const std::unique_ptr<Database> db = Database::Open(database_path);
          work(t, *db);
        } catch (const std::exception& e) {
          errors[t] = e.what();
          next = queries.size();
        }
      });
    }
    for (auto& t : threads) t.join();
  }
  for (const std::string& e : errors) HDDNET_CHECK(e.empty(), e);
  return results;
}

std::vector<std::pair<std::string, std::string>> ReadQueryPairs(
    const std::string& path, const std::vector<LocalizationQuery>& queries,
    const Reconstruction& reference) {
  std::set<std::string> query_names, reference_names;  // looked up twice per line
  for (const auto& q : queries) query_names.insert(q.name);
  for (const auto& [id, image] : reference.images) reference_names.insert(image.name);
  std::vector<std::pair<std::string, std::string>> pairs;
  ForEachDataLine(path, [&](const std::string& line, int line_number) {
    std::istringstream ls(line);
    std::string a, b;
    HDDNET_CHECK(static_cast<bool>(ls >> a >> b), path, ":", line_number,
                 ": expected two image names, got '", line, "'");
    const bool a_query = query_names.count(a) > 0, b_query = query_names.count(b) > 0;
    const bool a_reference = reference_names.count(a) > 0, b_reference = reference_names.count(b) > 0;
    for (const auto& [name, known] : {std::make_pair(&a, a_query || a_reference),
                                      std::make_pair(&b, b_query || b_reference)}) {
      HDDNET_CHECK(known, path, ":", line_number, ": '", *name,
                   "' is neither a query (of the query list) nor an image of the reference model");
    }
    if (a_reference && b_reference) return;  // a reference-reference pair: triangulation's
    HDDNET_CHECK(!(a_query && b_query), path, ":", line_number, ": '", a, "' and '", b,
                 "' are both queries; a query is localised against reference images only");
    pairs.emplace_back(a_query ? a : b, a_query ? b : a);
  });
  return pairs;
}

void WriteLocalizationResults(const std::vector<QueryResult>& results,
                              const std::string& poses_path, const std::string& report_path,
                              const std::vector<SkippedReference>& skipped) {
  PoseList poses;
  std::ostringstream report;
  report.precision(6);
  report << "# name\tstatus\tfallback_image\tpairs\tmatches\tcorrespondences\tinliers\t"
            "mean_inlier_error_px\ttrials\tseconds\tfailure\n";
  for (const SkippedReference& s : skipped)
    report << "# skipped_reference\t" << s.name << '\t' << s.reason << '\n';
  for (const QueryResult& r : results) {
    poses.emplace_back(r.name, r.pose);
    report << r.name << '\t' << (r.localized ? "localized" : "fallback") << '\t'
           << (r.localized ? "-" : r.fallback_image) << '\t' << r.num_pairs << '\t'
           << r.num_matches << '\t' << r.num_correspondences << '\t' << r.num_inliers << '\t'
           << r.mean_inlier_error << '\t' << r.num_trials << '\t' << r.seconds << '\t'
           << (r.failure.empty() ? "-" : r.failure) << '\n';
  }
  WritePoseFile(poses_path, poses);
  if (!report_path.empty()) WriteFileAtomic(report_path, report.str());
}

}  // namespace hddnet
