// hddnet_colmap localization_split / point_triangulator / pairs_from_retrieval /
// pairs_from_covisibility / localizer / localization_evaluator: the visual-localisation
// pipeline of the paper's Aachen Day-Night experiment (pipelines/localisation.sh runs them).
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "colmap_plugin/commands.h"
#include "colmap_plugin/option_manager.h"
#include "localization/benchmark_split.h"
#include "localization/evaluation.h"
#include "localization/localizer.h"
#include "localization/pairs.h"
#include "database/database.h"
#include "localization/triangulation.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {


namespace {

int Fail(const std::exception& e) {
  std::cerr << "ERROR: " << e.what() << "\n";
  return 1;
}

void AddPoseOptions(OptionManager* opts, AbsolutePoseOptions* p) {
  opts->Add("Localizer.max_error", &p->max_error, "RANSAC inlier threshold: reprojection error (px)");
  opts->Add("Localizer.confidence", &p->confidence, "RANSAC confidence");
  opts->Add("Localizer.min_num_trials", &p->min_num_trials, "RANSAC minimum trials");
  opts->Add("Localizer.max_num_trials", &p->max_num_trials, "RANSAC maximum trials");
  opts->Add("Localizer.min_num_inliers", &p->min_num_inliers, "fewer inliers: not localised");
  opts->Add("Localizer.min_inlier_ratio", &p->min_inlier_ratio, "lower inlier ratio: not localised");
  opts->AddBool("Localizer.local_optimization", &p->local_optimization, "LO-RANSAC");
  opts->Add("Localizer.seed", &p->seed, "RANSAC seed (same seed, same poses)");
  opts->AddBool("Localizer.refine", &p->refine, "refine the pose on the inliers (Ceres)");
  opts->Add("Localizer.loss", &p->loss, "refinement loss: cauchy, huber or trivial");
  opts->Add("Localizer.loss_scale", &p->loss_scale, "refinement loss scale (px)");
  opts->Add("Localizer.max_refinement_iterations", &p->max_refinement_iterations,
            "refinement iterations");
}

}  // namespace

int RunLocalizationSplit(int argc, char** argv) {
  std::string ground_truth, image_path, output_path;
  LocalizationSplitOptions o;
  OptionManager opts("localization_split");
  opts.AddRequired("ground_truth_path", &ground_truth,
                   "cameras: a folder of Strecha *.camera files, a Middlebury *_par.txt file, a "
                   "NeRF transforms.json or a COLMAP model folder");
  opts.Add("image_path", &image_path,
           "the images (Middlebury, and NeRF without w and h: for their sizes)");
  opts.AddRequired("output_path", &output_path,
                   "writes reference.nvm, database_intrinsics.txt, queries_with_intrinsics.txt, "
                   "queries_ground_truth.txt");
  opts.Add("query_every", &o.query_every, "every k-th view (name order) is a query");
  opts.Add("query_offset", &o.query_offset, "index of the first query (0-based)");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  try {
    const LocalizationSplit split = SplitCameras(ReadGroundTruthCameras(ground_truth, image_path), o);
    WriteLocalizationSplit(split, output_path);
    std::cout << split.references.size() << " reference images, " << split.queries.size()
              << " queries written to " << output_path << "\n";
    return 0;
  } catch (const std::exception& e) {
    return Fail(e);
  }
}

int RunPointTriangulatorCommand(int argc, char** argv) {
  PointTriangulatorOptions o;
  // --Mapper.* options go to colmap point_triangulator verbatim (COLMAP checks them).
  std::vector<char*> own_args;
  SplitPassThroughOptions(argc, argv, "--Mapper.", {}, &o.extra_args, &own_args);
  OptionManager opts("point_triangulator");
  opts.AddRequired("database_path", &o.database_path,
                   "database with features, matches and two_view_geometries (only read)");
  opts.AddRequired("image_path", &o.image_path, "root folder of the images");
  opts.AddRequired("reference_path", &o.reference_path,
                   "the reference poses: an .nvm file (Aachen's aachen_cvpr2018_db.nvm) or a "
                   "COLMAP model folder (text or binary)");
  opts.Add("intrinsics_path", &o.intrinsics_path,
           "intrinsics of the reference images, 'name MODEL W H params...' (required with NVM)");
  opts.AddRequired("output_path", &o.output_path, "folder for the triangulated model (created)");
  opts.Add("colmap_executable", &o.colmap_executable,
           "colmap executable (default: $HDDNET_COLMAP_EXECUTABLE, else colmap on PATH)");
  int code = 0;
  if (!opts.Parse(static_cast<int>(own_args.size()), own_args.data(), &code)) {
    if (code == 0)
      std::cout << "Any other --Mapper.* option of `colmap point_triangulator -h` is passed through.\n";
    return code;
  }
  try {
    const PointTriangulatorResult r = TriangulateReferenceModel(o);
    const ModelStatistics& s = r.statistics;
    std::cout << "Reference model " << r.model_path << ": " << s.registered_images << " of "
              << r.num_reference_images << " reference images, " << s.points << " points, "
              << s.observations << " observations, mean track length " << s.mean_track_length
              << ", mean reprojection error " << s.mean_reprojection_error << " px\n";
    return 0;
  } catch (const std::exception& e) {
    return Fail(e);
  }
}

int RunSetIntrinsics(int argc, char** argv) {
  std::string database_path, intrinsics_path, ground_truth_path, image_path;
  OptionManager opts("set_intrinsics");
  opts.AddRequired("database_path", &database_path, "database whose cameras are updated");
  opts.Add("intrinsics_path", &intrinsics_path,
           "known intrinsics 'name MODEL W H params...' (e.g. the queries' list)");
  opts.Add("ground_truth_path", &ground_truth_path,
           "or the intrinsics of ground-truth cameras: a folder of Strecha *.camera files, a "
           "Middlebury *_par.txt file, a NeRF transforms.json or a COLMAP model folder");
  opts.Add("image_path", &image_path,
           "the images (Middlebury, and NeRF without w and h: for their sizes)");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  try {
    HDDNET_CHECK(intrinsics_path.empty() != ground_truth_path.empty(),
                 "set_intrinsics: give exactly one of --intrinsics_path and --ground_truth_path");
    std::vector<ImageIntrinsics> list;
    if (!intrinsics_path.empty()) {
      list = ReadIntrinsicsList(intrinsics_path);
    } else {
      for (const ReferenceImage& r : ReadGroundTruthCameras(ground_truth_path, image_path))
        list.push_back(r.intrinsics);
    }
    const std::unique_ptr<Database> database = Database::Open(database_path);
    const int n = WriteKnownIntrinsics(database.get(), list);
    std::cout << n << " cameras of " << list.size() << " images set (prior_focal_length 1) in "
              << database_path << "\n";
    return 0;
  } catch (const std::exception& e) {
    return Fail(e);
  }
}

int RunPairsFromRetrieval(int argc, char** argv) {
  std::string database_path, query_list, reference_list, output_path;
  RetrievalOptions r;
  OptionManager opts("pairs_from_retrieval");
  opts.AddRequired("database_path", &database_path, "database with HDD-Net features");
  opts.AddRequired("query_list_path", &query_list,
                   "the queries: names in the first column (a query list with intrinsics works)");
  opts.AddRequired("reference_list_path", &reference_list,
                   "the reference images: names in the first column (database_intrinsics.txt works)");
  opts.AddRequired("output_path", &output_path, "pair list 'query reference' per line");
  opts.AddRetrievalOptions(&r);
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  try {
    const NamePairs pairs = RetrievalNamePairs(database_path, ReadNameColumn(query_list),
                                               ReadNameColumn(reference_list), r);
    WriteNamePairs(output_path, pairs);
    std::cout << pairs.size() << " pairs written to " << output_path << "\n";
    return 0;
  } catch (const std::exception& e) {
    return Fail(e);
  }
}

int RunPairsFromCovisibility(int argc, char** argv) {
  std::string model_path, output_path;
  int num_matched = 20;
  OptionManager opts("pairs_from_covisibility");
  opts.AddRequired("model_path", &model_path,
                   "triangulated COLMAP model (text or binary folder) or an NVM_V3 file with "
                   "points (e.g. Aachen's aachen_cvpr2018_db.nvm)");
  opts.AddRequired("output_path", &output_path, "pair list 'name1 name2' per line");
  opts.Add("num_matched", &num_matched, "images sharing the most 3D points, per image");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  try {
    const bool nvm = std::filesystem::is_regular_file(model_path);
    const NamePairs pairs = CovisibilityNamePairs(
        nvm ? ReadNvmModel(model_path) : ReadColmapModel(model_path), num_matched);
    WriteNamePairs(output_path, pairs);
    std::cout << pairs.size() << " pairs written to " << output_path << "\n";
    return 0;
  } catch (const std::exception& e) {
    return Fail(e);
  }
}

int RunLocalizer(int argc, char** argv) {
  std::string database_path, reference_path, query_list, pairs_path, output_path, report_path;
  LocalizerOptions o;
  OptionManager opts("localizer");
  opts.AddRequired("database_path", &database_path, "database with the queries' and references' "
                   "features and their matches");
  opts.AddRequired("reference_path", &reference_path,
                   "triangulated reference model (hddnet_colmap point_triangulator; not modified)");
  opts.AddRequired("query_list_path", &query_list, "queries with intrinsics: 'name MODEL W H params...'");
  opts.AddRequired("pairs_path", &pairs_path, "pairs 'query reference' (reference pairs are skipped)");
  opts.AddRequired("output_path", &output_path, "poses 'name qw qx qy qz tx ty tz', one per query");
  opts.Add("report_path", &report_path,
           "per-query report (status, fallback, counts, time); default: <output_path>.report.tsv");
  opts.Add("Localizer.match_source", &o.match_source,
           "matches used: auto (verified where verified, else raw), raw or verified");
  opts.Add("Localizer.num_threads", &o.num_threads, "threads over queries (-1: all cores)");
  AddPoseOptions(&opts, &o.pose);
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  try {
    o.Check();
    if (report_path.empty()) report_path = output_path + ".report.tsv";
    const Reconstruction reference = ReadColmapModel(reference_path);
    std::vector<LocalizationQuery> queries;
    for (const ImageIntrinsics& i : ReadIntrinsicsList(query_list))
      queries.push_back({i.name, i.model_id, i.params});
    const auto pairs = ReadQueryPairs(pairs_path, queries, reference);
    std::vector<SkippedReference> skipped;
    const std::vector<QueryResult> results =
        LocalizeQueries(database_path, reference, queries, pairs, o, &skipped);
    WriteLocalizationResults(results, output_path, report_path, skipped);
    for (const SkippedReference& s : skipped)
      std::cout << "WARNING: reference image '" << s.name << "' skipped: " << s.reason << "\n";
    if (!skipped.empty())
      std::cout << "Skipped " << skipped.size() << " reference image(s) without 2D points\n";
    int localized = 0;
    double seconds = 0;
    for (const QueryResult& r : results) {
      localized += r.localized;
      seconds += r.seconds;
      if (!r.localized)
        std::cout << "NOT LOCALISED: " << r.name << " (" << r.failure << "); pose of "
                  << r.fallback_image << " given\n";
    }
    std::cout << "Localised " << localized << " of " << results.size() << " queries ("
              << (results.empty() ? 0 : 1000 * seconds / results.size())
              << " ms per query); poses: " << output_path << ", report: " << report_path << "\n";
    return 0;
  } catch (const std::exception& e) {
    return Fail(e);
  }
}

int RunLocalizationEvaluator(int argc, char** argv) {
  std::string poses_path, ground_truth_path, reference_path, thresholds_text, json_path;
  OptionManager opts("localization_evaluator");
  opts.AddRequired("poses_path", &poses_path, "estimated poses 'name qw qx qy qz tx ty tz'");
  opts.AddRequired("ground_truth_path", &ground_truth_path,
                   "true poses: a pose file, a COLMAP text model / images.txt, or a folder of "
                   "Strecha *.camera files");
  opts.Add("reference_path", &reference_path,
           "triangulated reference model: scales the scene thresholds (median camera-to-point distance)");
  opts.Add("thresholds", &thresholds_text,
           "position,degrees;... in ground-truth units (default: the paper's 0.5,2;1,5;5,10)");
  opts.Add("output_json", &json_path, "also write the evaluation as JSON");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  try {
    const std::vector<PoseThreshold> thresholds =
        thresholds_text.empty() ? BenchmarkThresholds() : ParseThresholds(thresholds_text, "--thresholds");
    const NamedPoses truth = ReadNamedPoses(ground_truth_path);
    NamedPoses estimated;
    for (const auto& [name, pose] : ReadPoseFile(poses_path)) estimated[name] = pose;
    double scene_distance = 0;
    if (!reference_path.empty()) scene_distance = MedianSceneDistance(ReadColmapModel(reference_path));
    const LocalizationEvaluation e =
        EvaluateLocalization(estimated, truth, thresholds, scene_distance, SceneScaledThresholds());
    std::cout << "Queries: " << e.num_queries << " (" << e.num_estimated << " with a pose)\n";
    for (size_t i = 0; i < e.thresholds.size(); ++i)
      std::cout << "Within (" << e.thresholds[i].position << ", " << e.thresholds[i].rotation_deg
                << " deg): " << e.percent_within[i] << " %\n";
    for (size_t i = 0; i < e.scaled_thresholds.size(); ++i)
      std::cout << "Within (" << 100 * e.scaled_thresholds[i].position << " % of "
                << e.scene_distance << ", " << e.scaled_thresholds[i].rotation_deg
                << " deg): " << e.percent_within_scaled[i] << " %\n";
    std::cout << "Median position error: " << e.median_position_error << "\n"
              << "Median rotation error: " << e.median_rotation_error_deg << " deg\n";
    if (!json_path.empty()) WriteFileAtomic(json_path, LocalizationEvaluationToJson(e) + "\n");
    return 0;
  } catch (const std::exception& e) {
    return Fail(e);
  }
}

}  // namespace hddnet
