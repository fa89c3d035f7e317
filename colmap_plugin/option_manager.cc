#include "colmap_plugin/option_manager.h"

#include <algorithm>
#include <iostream>

#include "util/misc.h"

namespace po = boost::program_options;

namespace hddnet {

OptionManager::OptionManager(const std::string& command, const std::string& program)
    : command_(command), program_(program), desc_("Options of '" + program + " " + command + "'") {
  desc_.add_options()("help,h", "print the options with their defaults");
}

void SplitPassThroughOptions(int argc, char** argv, const std::string& prefix,
                             const std::vector<std::string>& keep,
                             std::vector<std::string>* pass_through, std::vector<char*>* own) {
  own->assign(argv, argv + 1);
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool kept = std::any_of(keep.begin(), keep.end(),
                                  [&](const std::string& k) { return a.rfind(k, 0) == 0; });
    if (a.rfind(prefix, 0) == 0 && !kept) {
      pass_through->push_back(a);
      if (a.find('=') == std::string::npos && i + 1 < argc) pass_through->push_back(argv[++i]);
    } else {
      own->push_back(argv[i]);
    }
  }
}

void OptionManager::AddBool(const std::string& name, bool* value, const std::string& help) {
  // COLMAP spells booleans 0/1; "true"/"false" are accepted too.
  desc_.add_options()(name.c_str(),
                      po::value<std::string>()->default_value(*value ? "1" : "0")->notifier(
                          [value, name](const std::string& s) {
                            if (s == "1" || s == "true") {
                              *value = true;
                            } else if (s == "0" || s == "false") {
                              *value = false;
                            } else {
                              throw po::error("--" + name + " expects 0 or 1, got '" + s + "'");
                            }
                          }),
                      help.c_str());
}

void OptionManager::PrintHelp() const { std::cout << desc_ << std::endl; }

void OptionManager::AddRetrievalOptions(RetrievalOptions* r) {
  Add("RetrievalMatching.num_neighbors", &r->num_neighbors, "top-k similar images per image");
  Add("RetrievalMatching.num_words", &r->num_words, "VLAD codebook size");
  Add("RetrievalMatching.num_iterations", &r->num_iterations, "k-means iterations");
  Add("RetrievalMatching.max_training_descriptors", &r->max_training_descriptors,
      "descriptors sampled for the codebook");
}

bool OptionManager::Parse(int argc, char** argv, int* exit_code) {
  try {
    po::variables_map vm;
    po::store(po::parse_command_line(argc, argv, desc_), vm);
    if (vm.count("help")) {
      PrintHelp();
      *exit_code = 0;
      return false;
    }
    po::notify(vm);
  } catch (const std::exception& e) {
    std::cerr << "ERROR: " << command_ << ": " << e.what() << "\n"
              << "(run '" << program_ << " " << command_ << " -h' for the options)\n";
    *exit_code = 2;
    return false;
  }
  return true;
}

void OptionManager::AddExtractionOptions(int argc, char** argv, HDDNetExtractionOptions* e) {
  // The preset sets the defaults of the scheme options, so it is read before the parse;
  // options given explicitly override it, and -h shows the values it sets.
  extraction_preset_ = FindOptionValue(argc, argv, "HDDNetExtraction.preset", "default");
  e->ApplyPreset(extraction_preset_);
  Add("HDDNetExtraction.preset", &extraction_preset_,
      "default | release (the authors' pyramid, 1 level up, fp32, and their selection: "
      "a fixed NMS window, no contrast, edge or frame test) | fast (the default at "
      "max_image_size 896) | sfm (the default with cross_level_radius 2, for "
      "reconstruction): sets max_image_size, the pyramid, describe_each_level, precision, "
      "cross_level_radius and the selection's tests");
  Add("HDDNetExtraction.max_num_features", &e->max_num_features, "keypoints per image");
  Add("HDDNetExtraction.max_image_size", &e->max_image_size,
      "longer side for the networks; larger images are downscaled");
  Add("HDDNetExtraction.model_path", &e->model_path,
      "model file (default: models/hddnet_default.hddnet of the build or install tree)");
  Add("HDDNetExtraction.num_threads", &e->num_threads, "threads (-1: all cores)");
  AddBool("HDDNetExtraction.use_gpu", &e->use_gpu, "CUDA (LibTorch built with CUDA only)");
  Add("HDDNetExtraction.pyramid_factor", &e->pyramid_factor, "scale factor between levels");
  Add("HDDNetExtraction.num_levels_down", &e->num_levels_down, "pyramid levels below the image");
  Add("HDDNetExtraction.num_levels_up", &e->num_levels_up, "pyramid levels above the image");
  Add("HDDNetExtraction.upsample_below", &e->upsample_below,
      "images whose longer side is below this are also detected up to twice their size, "
      "as SIFT's first octave (0: num_levels_up at every size)");
  AddBool("HDDNetExtraction.single_scale", &e->single_scale,
          "the image alone, no pyramid (Key.Net-TI style)");
  AddBool("HDDNetExtraction.describe_each_level", &e->describe_each_level,
          "describe keypoints on their own level (1, the release) or all on the input "
          "image's map (0: one descriptor pass, ~4x cheaper)");
  AddBool("HDDNetExtraction.subpixel_refinement", &e->subpixel_refinement,
          "sub-pixel keypoints from a quadratic fit of the score map (0: integer "
          "pixels of each level, the release)");
  Add("HDDNetExtraction.subpixel_method", &e->subpixel_method,
      "quadratic (3x3 fit) or soft_argmax (M-SIP's soft-argmax over subpixel_window px)");
  Add("HDDNetExtraction.subpixel_window", &e->subpixel_window,
      "soft_argmax's window (odd, level pixels)");
  Add("HDDNetExtraction.precision", &e->precision,
      "auto (bf16 where the CPU has AVX512-BF16 or AMX, else fp32), fp32, or bf16: "
      "the networks' convolutions in bfloat16");
  Add("HDDNetExtraction.descriptor_int8", &e->descriptor_int8,
      "the descriptor's convolutions in int8, all but its last (which follows precision): "
      "1, 0, or auto (int8 where precision auto runs fp32 on the CPU: no AVX512-BF16 or AMX, "
      "e.g. AVX2 CPUs, 1.6x faster there); 1.4x faster and 0.7x the memory on AVX512-VNNI");
  Add("HDDNetExtraction.int8_clip", &e->int8_clip,
      "descriptor_int8: activations are quantized in [0, int8_clip]");
  Add("HDDNetExtraction.nms_size", &e->nms_size, "non-maximum suppression window (odd, px)");
  Add("HDDNetExtraction.nms_reference_size", &e->nms_reference_size,
      "size-aware NMS: the window is nms_size where the image (as the networks see it) has "
      "a longer side of at least this many pixels and shrinks in proportion below it "
      "(odd, at least 5; 0: nms_size at every size)");
  Add("HDDNetExtraction.level_quota_exponent", &e->level_quota_exponent,
      "each pyramid level's share of the keypoints grows with its area^exponent "
      "(1: the release, half on the finest level; 0: equal shares)");
  Add("HDDNetExtraction.cross_level_radius", &e->cross_level_radius,
      "skip a keypoint within this many pixels (of the network input) of one kept on "
      "another pyramid level, and take the level's next (0: keep all, the release)");
  Add("HDDNetExtraction.border_size", &e->border_size, "border without keypoints (px)");
  Add("HDDNetExtraction.min_contrast", &e->min_contrast,
      "keep a peak only where the image's standard deviation over the nms_size window "
      "reaches this (image in [0, 1] divided by its maximum; 0: off). max_num_features is "
      "then an upper bound: a flat or black background gives no keypoints, a blank image none");
  Add("HDDNetExtraction.min_contrast_noise_ratio", &e->min_contrast_noise_ratio,
      "...and at least this many times the level's estimated noise sigma (0: off)");
  Add("HDDNetExtraction.edge_ratio", &e->edge_ratio,
      "SIFT's edge test on the detector score's Hessian: drop peaks on ridges (edges, "
      "frames, the networks' padding band) with principal-curvature ratio above this (0: off)");
  AddBool("HDDNetExtraction.frame_border", &e->frame_border,
          "dark bands along the image's edges (letterboxes, black frames) count as outside "
          "the image: border_size applies from their inner edge (0: the release)");
  Add("HDDNetExtraction.min_score_ratio", &e->min_score_ratio,
      "drop peaks scoring below this fraction of the image's best peak (0: off)");
  Add("HDDNetExtraction.strip_pixels", &e->strip_pixels,
      "the descriptor runs on strips of about this many pixels: less bounds memory, "
      "below ~262144 at some cost in time; same features (0: whole levels)");
  AddBool("HDDNetExtraction.allow_untrained_model", &e->allow_untrained_model,
          "accept a model with random weights (smoke tests only)");
}

int ReportErrors(const std::function<int()>& run) {
  try {
    return run();
  } catch (const std::exception& e) {
    std::cerr << "ERROR: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace hddnet
