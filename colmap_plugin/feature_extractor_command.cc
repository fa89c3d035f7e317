#include <atomic>
#include <csignal>
#include <iostream>

#include "colmap_plugin/commands.h"
#include "colmap_plugin/option_manager.h"
#include "controllers/feature_extraction.h"
#include "util/allocator.h"
#include "util/error.h"

namespace hddnet {

namespace {
std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop = true; }
}  // namespace

int RunFeatureExtractor(int argc, char** argv) {
  FeatureExtractionOptions o;
  auto& r = o.reader;
  auto& e = o.extraction;
  OptionManager opts("feature_extractor");
  opts.AddRequired("database_path", &o.database_path, "COLMAP database (created if missing)");
  opts.AddRequired("image_path", &o.image_path, "root folder of the images");
  opts.Add("image_list_path", &o.image_list_path,
           "file with one image name (relative to image_path) per line; default: all images");
  opts.Add("ImageReader.camera_model", &r.camera_model, "COLMAP camera model name");
  opts.AddBool("ImageReader.single_camera", &r.single_camera, "one camera for all images");
  opts.AddBool("ImageReader.single_camera_per_folder", &r.single_camera_per_folder,
               "one camera per folder");
  opts.Add("ImageReader.existing_camera_id", &r.existing_camera_id,
           "use this camera of the database for all images (-1: off)");
  opts.Add("ImageReader.camera_params", &r.camera_params,
           "comma-separated camera parameters (makes the focal length a prior)");
  opts.Add("ImageReader.default_focal_length_factor", &r.default_focal_length_factor,
           "focal = factor * max(width, height) when EXIF has no focal length");
  opts.Add("ImageReader.mask_path", &r.mask_path,
           "folder of masks <mask_path>/<image name>.png; 0 = no keypoints");
  opts.AddBool("ImageReader.apply_exif_orientation", &r.apply_exif_orientation,
               "rotate images by their EXIF orientation (COLMAP 3.8 does not)");
  try {
    opts.AddExtractionOptions(argc, argv, &e);
  } catch (const Error& ex) {
    std::cerr << "ERROR: " << ex.what() << "\n";
    return 2;
  }
  opts.Add("batch_size", &o.batch_size, "images per database transaction");
  opts.AddBool("overwrite", &o.overwrite,
               "re-extract images that already have features (of other settings or kinds)");
  opts.AddBool("wait_for_lock", &o.wait_for_lock,
               "another run writing the database: wait for it (1) or refuse (0)");
  opts.Add("shard", &o.shard,
           "K/N: only part K (0-based) of N of the images, by a hash of the name (join the "
           "parts' databases with database_merger)");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;

  ConfigureAllocatorForLargeTensors();
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  try {
    const FeatureExtractionSummary s = RunFeatureExtraction(o, std::cout, &g_stop);
    std::cout << "Done: " << s.num_extracted << " extracted, " << s.num_already_done
              << " already done, " << s.num_other_features << " with other features, "
              << s.failures.size() << " failed, of " << s.num_images << " images\n";
    if (s.interrupted) {
      std::cerr << "Interrupted: everything finished so far is in the database; rerun the "
                   "same command to resume\n";
      return 130;
    }
    for (const auto& f : s.failures) std::cerr << "FAILED: " << f << "\n";
    return s.Complete() ? 0 : 1;
  } catch (const std::exception& ex) {
    std::cerr << "ERROR: " << ex.what() << "\n";
    return 1;
  }
}

}  // namespace hddnet
