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
  opts.Add("HDDNetExtraction.max_num_features", &e.max_num_features, "keypoints per image");
  opts.Add("HDDNetExtraction.max_image_size", &e.max_image_size,
           "longer side for the networks; larger images are downscaled");
  opts.Add("HDDNetExtraction.model_path", &e.model_path,
           "model file (default: models/hddnet_default.hddnet of the build or install tree)");
  opts.Add("HDDNetExtraction.num_threads", &e.num_threads, "threads (-1: all cores)");
  opts.AddBool("HDDNetExtraction.use_gpu", &e.use_gpu, "CUDA (LibTorch built with CUDA only)");
  opts.Add("HDDNetExtraction.pyramid_factor", &e.pyramid_factor, "scale factor between levels");
  opts.Add("HDDNetExtraction.num_levels_down", &e.num_levels_down, "pyramid levels below the image");
  opts.Add("HDDNetExtraction.num_levels_up", &e.num_levels_up, "pyramid levels above the image");
  opts.AddBool("HDDNetExtraction.single_scale", &e.single_scale,
               "the image alone, no pyramid (Key.Net-TI style)");
  opts.AddBool("HDDNetExtraction.describe_each_level", &e.describe_each_level,
               "describe keypoints on their own level (1, the release) or all on the input "
               "image's map (0: one descriptor pass, ~4x cheaper)");
  opts.AddBool("HDDNetExtraction.subpixel_refinement", &e.subpixel_refinement,
               "sub-pixel keypoints from a quadratic fit of the score map (0: integer "
               "pixels of each level, the release)");
  opts.Add("HDDNetExtraction.nms_size", &e.nms_size, "non-maximum suppression window (odd, px)");
  opts.Add("HDDNetExtraction.border_size", &e.border_size, "border without keypoints (px)");
  opts.AddBool("HDDNetExtraction.allow_untrained_model", &e.allow_untrained_model,
               "accept a model with random weights (smoke tests only)");
  opts.Add("batch_size", &o.batch_size, "images per database transaction");
  opts.AddBool("overwrite", &o.overwrite,
               "re-extract images that already have features (of other settings or kinds)");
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
