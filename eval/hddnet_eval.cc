// hddnet_eval: evaluation of local features on homography sequences.
//
//   hddnet_eval homography --dataset DIR --methods hddnet,colmap_sift,opencv_sift
//       --num_features 100,500,1000 --output DIR [--HDDNetExtraction.model_path M]
//       [--HDDNetExtraction.preset fast] [--max_ratio 1.0] ...
//
// All the work is in src/evaluation; this only parses options and writes the reports.
#include <boost/program_options.hpp>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "colmap_plugin/option_manager.h"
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
  ColmapSiftOptions colmap_options;
  colmap_options.colmap_executable = "colmap";
  OpenCvSiftOptions opencv_options;
  DatasetEvalOptions options;
  options.eval.repeatability_threshold = 3.0;
  options.dataset.num_images = 6;
  PlotOptions plot_options;
  plot_options.gnuplot_executable = "gnuplot";
  bool cross_check = options.eval.matching.cross_check;
  double max_ratio = options.eval.matching.max_ratio;
  double max_distance = options.eval.matching.max_distance;
  int num_threads = -1;
  bool skip_large = options.dataset.skip_large_images;

  OptionManager opts("homography", "hddnet_eval");
  opts.AddRequired("dataset", &dataset, "HPatches-layout folder: <sequence>/1..6.<ext>, H_1_2..H_1_6");
  opts.AddRequired("output", &output,
                   "output folder for results.json, results.md, mma.png, paper_mma.png");
  opts.Add("methods", &methods_text, "comma-separated: hddnet, colmap_sift, opencv_sift");
  opts.Add("num_features", &budgets_text, "keypoint budgets N (top N by score)");
  opts.Add("thresholds", &thresholds_text, "pixel thresholds for a correct match");
  opts.Add("repeatability_threshold", &options.eval.repeatability_threshold, "pixels");
  opts.AddBool("cross_check", &cross_check, "mutual nearest neighbours only");
  opts.Add("max_ratio", &max_ratio, "ratio test nearest/second nearest (1 = off, the D2-Net protocol)");
  opts.Add("max_distance", &max_distance, "maximum descriptor distance (negative = off)");
  opts.AddBool("skip_large", &skip_large,
               "skip sequences with an image larger than 1600x1200 (D2-Net rule)");
  opts.Add("num_images", &options.dataset.num_images, "images per sequence");
  // The hddnet method's extraction: feature_extractor's own --HDDNetExtraction.* options
  // (one definition; its preset and defaults).
  opts.AddExtractionOptions(argc, argv, &hddnet_options.extraction);
  opts.Add("colmap", &colmap_options.colmap_executable, "COLMAP executable");
  opts.AddBool("root_sift", &opencv_options.root_sift, "RootSIFT descriptors for opencv_sift");
  opts.Add("num_threads", &num_threads,
           "threads of every method and the matcher (-1 = all cores); "
           "--HDDNetExtraction.num_threads, when given, for HDD-Net's extraction");
  opts.Add("gnuplot", &plot_options.gnuplot_executable, "gnuplot executable for the plots");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  HDDNetExtractionOptions& hx = hddnet_options.extraction;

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
  if (hx.num_threads == -1) hx.num_threads = num_threads;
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
