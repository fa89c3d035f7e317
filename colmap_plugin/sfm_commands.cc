// hddnet_colmap mapper / model_analyzer: drive COLMAP's mapper and report models as the ETH
// local-feature benchmark does (plus pose errors against ground truth when given).
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <string>
#include <vector>


#include "colmap_plugin/commands.h"
#include "colmap_plugin/option_manager.h"
#include "geometry/alignment.h"
#include "localization/model_errors.h"
#include "localization/reconstruction.h"
#include "sfm/colmap_runner.h"
#include "sfm/mapper.h"
#include "sfm/model_analyzer.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {

namespace {
void PrintStatistics(const ModelStatistics& s) {
  std::cout << "Model: " << s.path << "\n"
            << "Cameras: " << s.cameras << "\n"
            << "Images: " << s.images << "\n"
            << "Registered images: " << s.registered_images << "\n"
            << "Points: " << s.points << "\n"
            << "Observations: " << s.observations << "\n"
            << "Mean track length: " << s.mean_track_length << "\n"
            << "Mean observations per image: " << s.mean_observations_per_image << "\n"
            << "Mean reprojection error: " << s.mean_reprojection_error << "px\n";
}
}  // namespace

int RunMapperCommand(int argc, char** argv) {
  MapperOptions o;
  // Every --Mapper.* option but num_threads goes to colmap mapper verbatim (COLMAP checks
  // them); the rest is parsed here.
  std::vector<char*> own_args;
  SplitPassThroughOptions(argc, argv, "--Mapper.", {"--Mapper.num_threads"}, &o.extra_args,
                          &own_args);
  OptionManager opts("mapper");
  opts.AddRequired("database_path", &o.database_path, "COLMAP database with two_view_geometries");
  opts.AddRequired("image_path", &o.image_path, "root folder of the images");
  opts.AddRequired("output_path", &o.output_path, "folder for the models (created; must hold none)");
  opts.Add("colmap_executable", &o.colmap_executable,
           "colmap executable (default: $HDDNET_COLMAP_EXECUTABLE, else colmap on PATH)");
  opts.Add("Mapper.num_threads", &o.num_threads, "threads (-1: all cores)");
  opts.Add("random_seed", &o.random_seed,
           "COLMAP's random seed for the mapper's own draws");
  opts.Add("log_path", &o.log_path, "COLMAP's output (default: output_path/mapper.log)");
  int code = 0;
  if (!opts.Parse(static_cast<int>(own_args.size()), own_args.data(), &code)) {
    if (code == 0) std::cout << "Any other --Mapper.* option of `colmap mapper -h` is passed through.\n";
    return code;
  }
  try {
    const MapperResult r = RunMapper(o);
    for (size_t i = 0; i < r.models.size(); ++i)
      std::cout << "Model " << r.models[i].path << ": " << r.models[i].registered_images
                << " registered images, " << r.models[i].points << " points\n";
    if (r.no_initial_pair)
      std::cout << "COLMAP's mapper found no good initial image pair among the images outside "
                   "these models\n";
    std::cout << "Largest model: " << r.Best()->path << "\n";
    PrintStatistics(*r.Best());
    return 0;
  } catch (const std::exception& ex) {
    std::cerr << "ERROR: " << ex.what() << "\n";
    return 1;
  }
}

int RunModelAnalyzerCommand(int argc, char** argv) {
  std::string path, json_path, ground_truth_path, database_path, colmap_exe;
  OptionManager opts("model_analyzer");
  opts.AddRequired("path", &path, "COLMAP model folder (binary or text)");
  opts.Add("output_json", &json_path, "also write the statistics as JSON to this file");
  opts.Add("ground_truth_path", &ground_truth_path,
           "ground-truth cameras (folder of Strecha *.camera files, a Middlebury *_par.txt, a "
           "NeRF transforms.json, or a COLMAP text model / images.txt): adds pose errors after "
           "a similarity alignment");
  opts.Add("database_path", &database_path,
           "the database the model was built from: adds the reprojection error by keypoint "
           "scale (half-octave bins; HDD-Net's pyramid levels)");
  opts.Add("colmap_executable", &colmap_exe,
           "colmap executable (default: $HDDNET_COLMAP_EXECUTABLE, else colmap on PATH)");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  try {
    namespace fs = std::filesystem;
    const std::string exe = ColmapExecutable(colmap_exe);
    const ScratchFolder scratch("model_analyzer");
    const fs::path work(scratch.path());
    const ModelStatistics s = AnalyzeModel(exe, path, (work / "model_analyzer.log").string());
    PrintStatistics(s);
    std::string json = "{\n  \"statistics\": " + ModelStatisticsToJson(s, 4);
    // Read once: both reports need the model (binary models of large scenes are big).
    std::optional<Reconstruction> model;
    if (!ground_truth_path.empty() || !database_path.empty()) model = ReadColmapModel(path);
    if (!ground_truth_path.empty()) {
      const PoseErrors e = ComputePoseErrors(PosesOf(*model),
                                             ReadGroundTruthPoses(ground_truth_path));
      std::cout << "Images with ground truth: " << e.num_compared << " of " << e.num_ground_truth
                << "\n"
                << "Median position error: " << e.median_position_error << " ("
                << 100 * e.median_relative_position_error << " % of the scene size "
                << e.scene_size << ")\n"
                << "Median rotation error: " << e.median_rotation_error_deg << " deg\n";
      if (!e.turned_in_image_plane.empty()) {
        std::cout << "Ground truth that matches its image only turned by 180 deg in the image "
                     "plane, compared turned (" << e.turned_in_image_plane.size() << "):";
        for (const std::string& n : e.turned_in_image_plane) std::cout << " " << n;
        std::cout << "\n";
      }
      json += ",\n  \"pose_errors\": " + PoseErrorsToJson(e, 4);
      // Image by image: the self-calibrated camera beside the pose errors.
      const std::vector<ImageCameraErrors> cams = PerImageCameras(*model, &e);
      std::cout << "Per image (camera model params; observations; position error, rotation "
                   "error deg):\n";
      for (const ImageCameraErrors& c : cams) {
        std::cout << "  " << c.name << ": " << c.camera_model;
        for (const double p : c.params) std::cout << " " << p;
        std::cout << "; " << c.observations;
        if (c.has_errors) std::cout << "; " << c.position_error << ", " << c.rotation_error_deg;
        std::cout << "\n";
      }
      json += ",\n  \"per_image_cameras\": " + ImageCameraErrorsToJson(cams, 4);
    }
    if (!database_path.empty()) {
      const std::vector<ScaleBinErrors> bins =
          ReprojectionErrorsByScale(*model, ReadKeypointScales(database_path));
      std::cout << "Reprojection error by keypoint scale (observations, mean / median px):\n";
      for (const ScaleBinErrors& b : bins)
        std::cout << "  [" << b.scale_min << ", " << b.scale_max << "): " << b.observations
                  << ", " << b.mean_px << " / " << b.median_px << "\n";
      json += ",\n  \"reprojection_error_by_keypoint_scale\": " + ScaleBinErrorsToJson(bins, 4);
    }
    json += "\n}\n";
    if (!json_path.empty()) WriteFileAtomic(json_path, json);
    return 0;
  } catch (const std::exception& ex) {
    std::cerr << "ERROR: " << ex.what() << "\n";
    return 1;
  }
}

}  // namespace hddnet
