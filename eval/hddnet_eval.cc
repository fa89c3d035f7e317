// hddnet_eval: evaluation of local features on homography sequences.
//
//   hddnet_eval homography --dataset DIR --methods hddnet,colmap_sift,opencv_sift
//       --num_features 100,500,1000 --output DIR [--model_path M] [--max_ratio 1.0] ...
//
// All the work is in src/evaluation; this only parses options and writes the reports.
#include <boost/program_options.hpp>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "evaluation/homography_eval.h"
#include "evaluation/methods.h"
#include "evaluation/report.h"
#include "util/cpu_isa.h"
#include "util/error.h"
#include "util/misc.h"
#include "util/timer.h"

namespace po = boost::program_options;

namespace hddnet {
namespace {

// The command as typed, quoted where a shell would need it, for the reports.
std::string CommandLine(int argc, char** argv) {
  std::string out = "hddnet_eval homography";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool plain = !a.empty() && a.find_first_not_of(
                                         "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                                         "0123456789_-+=.,/:@%") == std::string::npos;
    if (plain) {
      out += " " + a;
    } else {
      std::string q = "'";
      for (char c : a) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
      out += " " + q + "'";
    }
  }
  return out;
}

int RunHomography(int argc, char** argv) {
  std::string dataset, output, methods_text = "hddnet,colmap_sift,opencv_sift";
  std::string budgets_text = "100,500,1000", thresholds_text = "1,2,3,4,5,6,7,8,9,10";
  HDDNetMethodOptions hddnet_options;
  HDDNetExtractionOptions& hx = hddnet_options.extraction;
  // Read before the parse: the preset sets the scheme options' defaults.
  std::string preset = FindOptionValue(argc, argv, "preset", "default");
  ApplyHDDNetPreset(preset, &hddnet_options);
  ColmapSiftOptions colmap_options;
  OpenCvSiftOptions opencv_options;
  DatasetEvalOptions options;
  PlotOptions plot_options;
  bool cross_check = options.eval.matching.cross_check;
  double max_ratio = options.eval.matching.max_ratio;
  double max_distance = options.eval.matching.max_distance;
  int num_threads = -1;
  bool skip_large = options.dataset.skip_large_images;

  po::options_description desc(
      "hddnet_eval homography: MMA (D2-Net and HDD-Net paper definitions), repeatability and\n"
      "match counts on HPatches-layout homography sequences. Options");
  // clang-format off
  desc.add_options()
      ("help,h", "show this help")
      ("dataset", po::value(&dataset)->required(),
       "HPatches-layout folder: <sequence>/1..6.<ext>, H_1_2..H_1_6")
      ("output", po::value(&output)->required(),
       "output folder for results.json, results.md, mma.png, paper_mma.png")
      ("methods", po::value(&methods_text)->default_value(methods_text),
       "comma-separated: hddnet, colmap_sift, opencv_sift")
      ("num_features", po::value(&budgets_text)->default_value(budgets_text),
       "keypoint budgets N (top N by score)")
      ("thresholds", po::value(&thresholds_text)->default_value(thresholds_text),
       "pixel thresholds for a correct match")
      ("repeatability_threshold",
       po::value(&options.eval.repeatability_threshold)->default_value(3.0), "pixels")
      ("cross_check", po::value(&cross_check)->default_value(cross_check),
       "mutual nearest neighbours only")
      ("max_ratio", po::value(&max_ratio)->default_value(max_ratio),
       "ratio test nearest/second nearest (1 = off, the D2-Net protocol)")
      ("max_distance", po::value(&max_distance)->default_value(max_distance),
       "maximum descriptor distance (negative = off)")
      ("skip_large", po::value(&skip_large)->default_value(skip_large),
       "skip sequences with an image larger than 1600x1200 (D2-Net rule)")
      ("num_images", po::value(&options.dataset.num_images)->default_value(6),
       "images per sequence")
      ("preset", po::value(&preset)->default_value(preset),
       "HDD-Net extraction preset (default, release, fast, sfm); the scheme options below "
       "override it")
      ("model_path", po::value(&hx.model_path)->default_value(""),
       "HDD-Net model file (empty = the default model)")
      ("allow_untrained_model", po::value(&hx.allow_untrained_model)->default_value(false),
       "accept a model with random weights (its results are labelled hddnet-UNTRAINED)")
      ("max_image_size", po::value(&hx.max_image_size)->default_value(hx.max_image_size),
       "HDD-Net: longer image side for the networks (larger images are downscaled)")
      ("single_scale", po::value(&hx.single_scale)->default_value(hx.single_scale),
       "HDD-Net on the input scale only")
      ("num_levels_up", po::value(&hx.num_levels_up)->default_value(hx.num_levels_up),
       "HDD-Net pyramid levels above the image")
      ("num_levels_down", po::value(&hx.num_levels_down)->default_value(hx.num_levels_down),
       "HDD-Net pyramid levels below the image")
      ("describe_each_level",
       po::value(&hx.describe_each_level)->default_value(hx.describe_each_level),
       "HDD-Net descriptor on every level (1) or once on the input image (0)")
      ("precision", po::value(&hx.precision)->default_value(hx.precision),
       "HDD-Net convolutions: auto, fp32 or bf16")
      ("subpixel_refinement",
       po::value(&hx.subpixel_refinement)->default_value(hx.subpixel_refinement),
       "HDD-Net keypoints refined to sub-pixel positions on the score map (0: integer "
       "pixels of each pyramid level, the release)")
      ("subpixel_method", po::value(&hx.subpixel_method)->default_value(hx.subpixel_method),
       "HDD-Net sub-pixel refinement: quadratic or soft_argmax")
      ("subpixel_window", po::value(&hx.subpixel_window)->default_value(hx.subpixel_window),
       "HDD-Net soft_argmax window (odd, level pixels)")
      ("level_quota_exponent",
       po::value(&hx.level_quota_exponent)->default_value(hx.level_quota_exponent),
       "HDD-Net keypoints per level grow with level area^exponent (1: the release)")
      ("cross_level_radius",
       po::value(&hx.cross_level_radius)->default_value(hx.cross_level_radius),
       "HDD-Net: skip keypoints within this many input pixels of one on another level")
      ("nms_size", po::value(&hx.nms_size)->default_value(hx.nms_size),
       "HDD-Net non-maximum suppression window (odd, level pixels)")
      ("nms_reference_size",
       po::value(&hx.nms_reference_size)->default_value(hx.nms_reference_size),
       "HDD-Net: the window shrinks in proportion below this longer side (0: fixed)")
      ("min_contrast", po::value(&hx.min_contrast)->default_value(hx.min_contrast),
       "HDD-Net: keep peaks whose image window's standard deviation reaches this (0: off)")
      ("min_contrast_noise_ratio",
       po::value(&hx.min_contrast_noise_ratio)->default_value(hx.min_contrast_noise_ratio),
       "HDD-Net: ...and this many times the level's noise sigma (0: off)")
      ("edge_ratio", po::value(&hx.edge_ratio)->default_value(hx.edge_ratio),
       "HDD-Net: SIFT's edge test on the score's Hessian (0: off)")
      ("frame_border", po::value(&hx.frame_border)->default_value(hx.frame_border),
       "HDD-Net: border_size from the inner edge of dark edge bands (letterboxes)")
      ("min_score_ratio", po::value(&hx.min_score_ratio)->default_value(hx.min_score_ratio),
       "HDD-Net: drop peaks below this fraction of the image's best score (0: off)")
      ("colmap", po::value(&colmap_options.colmap_executable)->default_value("colmap"),
       "COLMAP executable")
      ("root_sift", po::value(&opencv_options.root_sift)->default_value(false),
       "RootSIFT descriptors for opencv_sift")
      ("num_threads", po::value(&num_threads)->default_value(-1), "threads (-1 = all cores)")
      ("gnuplot", po::value(&plot_options.gnuplot_executable)->default_value("gnuplot"),
       "gnuplot executable for the plots");
  // clang-format on
  po::variables_map vm;
  po::store(po::parse_command_line(argc, argv, desc), vm);
  if (vm.count("help")) {
    std::cout << desc << std::endl;
    return 0;
  }
  po::notify(vm);

  options.eval.thresholds = ParseDoubleList(thresholds_text, "--thresholds");
  options.eval.matching.cross_check = cross_check;
  options.eval.matching.max_ratio = max_ratio;
  options.eval.matching.max_distance = max_distance;
  options.eval.matching.num_threads = num_threads;
  options.dataset.skip_large_images = skip_large;
  options.eval.Check();
  options.dataset.Check();
  const std::vector<int> budgets = ParseIntList(budgets_text, "--num_features");
  HDDNET_CHECK(!budgets.empty(), "--num_features is empty");
  hx.num_threads = num_threads;
  hddnet_options.budgets = budgets;
  colmap_options.num_threads = num_threads;

  std::vector<std::unique_ptr<LocalFeatureMethod>> methods;
  for (const std::string& part : Split(methods_text, ',')) {
    const std::string name = Trim(part);
    if (name == "hddnet") {
      methods.push_back(CreateHDDNetMethod(hddnet_options));
    } else if (name == "colmap_sift") {
      methods.push_back(CreateColmapSiftMethod(colmap_options));
    } else if (name == "opencv_sift") {
      methods.push_back(CreateOpenCvSiftMethod(opencv_options));
    } else {
      throw Error(Msg("--methods: unknown method '", name,
                      "' (known: hddnet, colmap_sift, opencv_sift)"));
    }
  }
  HDDNET_CHECK(!methods.empty(), "--methods is empty");
  std::vector<LocalFeatureMethod*> method_ptrs;
  for (auto& m : methods) {
    std::cout << "Method " << m->name() << ": " << m->description() << std::endl;
    method_ptrs.push_back(m.get());
  }

  Timer timer;
  options.progress = &std::cout;
  const HomographyEvalResult result = EvaluateDataset(dataset, method_ptrs, budgets, options);
  WriteReports(result, output, CommandLine(argc, argv), plot_options, &std::cout);
  std::cout << "Done in " << FormatDuration(timer.ElapsedSeconds()) << std::endl;
  return 0;
}

int Usage() {
  std::cerr << "Usage: hddnet_eval homography --dataset DIR --output DIR [options]\n"
               "       hddnet_eval homography --help\n";
  return 2;
}

}  // namespace
}  // namespace hddnet

int main(int argc, char** argv) {
  if (argc < 2) return hddnet::Usage();
  const std::string command = argv[1];
  try {
    hddnet::ApplyIsaCapToLibraries();  // before LibTorch's first use (util/cpu_isa.h)
    if (command == "homography") return hddnet::RunHomography(argc - 1, argv + 1);
    if (command == "-h" || command == "--help") {
      hddnet::Usage();
      return 0;
    }
    std::cerr << "ERROR: unknown command '" << command << "'\n";
    return hddnet::Usage();
  } catch (const hddnet::Error& e) {
    std::cerr << "ERROR: " << e.what() << std::endl;
    return 1;
  } catch (const po::error& e) {
    std::cerr << "ERROR: " << e.what() << " (see hddnet_eval homography --help)" << std::endl;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "ERROR: " << e.what() << std::endl;
    return 1;
  }
}
