// hddnet_colmap: COLMAP-style commands over the hddnet library.
//
// Built twice from this file. hddnet_colmap runs every command that needs no network and
// does not link LibTorch, whose loading alone costs 0.65 s per process (a localiser run, a
// matcher run); for the commands that run the networks it executes its helper,
// hddnet_colmap_nets (HDDNET_NETS_HELPER), in the same process (execv keeps the pid,
// signals and exit code), which holds just those commands.
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstring>
#include <functional>
#include <iostream>
#include <string>
#include <vector>

#include "colmap_plugin/commands.h"
#include "nets/model_format.h"
#include "util/cpu_isa.h"
#include "util/hash.h"
#include "util/misc.h"

#ifdef HDDNET_NETS_HELPER
#define NETS_COMMAND(fn) fn
#define COMMAND(fn) nullptr
#else
#define NETS_COMMAND(fn) nullptr
#define COMMAND(fn) fn
#endif

namespace {

struct Command {
  const char* name;
  int (*run)(int, char**);  // null: the command lives in the other executable
  const char* help;
};

const std::vector<Command>& Commands() {
  static const std::vector<Command> commands = {
      {"feature_extractor", NETS_COMMAND(hddnet::RunFeatureExtractor),
       "extract HDD-Net features from images into a COLMAP database"},
      {"model_info", NETS_COMMAND(hddnet::RunModelInfo), "show and validate a model file"},
      {"model_init", NETS_COMMAND(hddnet::RunModelInit),
       "write a randomly initialised (untrained) model, for benchmarks and smoke tests"},
#ifdef HDDNET_HAVE_GENERATE_SCENE_COMMAND
      {"generate_scene", COMMAND(hddnet::RunGenerateScene),
       "render a synthetic scene (images + ground-truth cameras) for demos and tests"},
#endif
#ifdef HDDNET_HAVE_MATCHER_COMMANDS
      {"exhaustive_matcher", COMMAND(hddnet::RunExhaustiveMatcher),
       "match HDD-Net descriptors of all image pairs, then verify them with colmap"},
      {"matches_importer", COMMAND(hddnet::RunMatchesImporter),
       "match the image pairs of a list file (name1 name2), then verify them with colmap"},
      {"sequential_matcher", COMMAND(hddnet::RunSequentialMatcher),
       "match each image with its neighbours in name order (video), then verify"},
      {"retrieval_matcher", COMMAND(hddnet::RunRetrievalMatcher),
       "match each image with its top-k images by a global (VLAD) descriptor, then verify"},
#endif
#ifdef HDDNET_HAVE_SFM_COMMANDS
      {"mapper", COMMAND(hddnet::RunMapperCommand),
       "run colmap mapper and report the model with the most registered images"},
      {"model_analyzer", COMMAND(hddnet::RunModelAnalyzerCommand),
       "statistics of a model (ETH benchmark columns), as text and JSON; pose errors vs ground truth"},
#endif
#ifdef HDDNET_HAVE_LOCALIZATION_COMMANDS
      {"localization_split", COMMAND(hddnet::RunLocalizationSplit),
       "make a localisation benchmark (Aachen layout) from ground-truth cameras: every k-th view a query"},
      {"point_triangulator", COMMAND(hddnet::RunPointTriangulatorCommand),
       "triangulate a reference model of known poses (NVM or COLMAP) with colmap point_triangulator"},
      {"set_intrinsics", COMMAND(hddnet::RunSetIntrinsics),
       "write known intrinsics (a list, or ground-truth cameras') into a database's cameras, marked as known"},
      {"pairs_from_retrieval", COMMAND(hddnet::RunPairsFromRetrieval),
       "query-to-reference pairs: top-k reference images per query by VLAD"},
      {"pairs_from_covisibility", COMMAND(hddnet::RunPairsFromCovisibility),
       "reference pairs: the images sharing the most 3D points in a model"},
      {"localizer", COMMAND(hddnet::RunLocalizer),
       "localise queries against a triangulated reference model (P3P LO-RANSAC + Ceres), one pose per query"},
      {"localization_evaluator", COMMAND(hddnet::RunLocalizationEvaluator),
       "position and rotation errors of localised queries, percentages within thresholds"},
#endif
#ifdef HDDNET_HAVE_DRAW_COMMANDS
      {"draw_keypoints", COMMAND(hddnet::RunDrawKeypoints),
       "PNG per image: its keypoints from a database, scaled by scale, coloured by score rank"},
      {"draw_matches", COMMAND(hddnet::RunDrawMatches),
       "PNG of an image pair side by side: verified inlier matches and the other raw matches"},
#endif
#ifdef HDDNET_HAVE_INTEROP_COMMANDS
      {"export_eth", COMMAND(hddnet::RunExportEth),
       "keypoints, descriptors and matches as the ETH local-feature benchmark's .bin files"},
      {"export_features", COMMAND(hddnet::RunExportFeatures), "features of a database as hloc's features.h5"},
      {"export_matches", COMMAND(hddnet::RunExportMatches), "raw matches of a database as hloc's matches.h5"},
      {"import_features", COMMAND(hddnet::RunImportFeatures),
       "hloc features.h5 (SuperPoint, DISK, ALIKED, ...) into a COLMAP database"},
      {"import_matches", COMMAND(hddnet::RunImportMatches),
       "hloc matches.h5 of a pairs file into a database, then verify with colmap"},
#endif
#ifdef HDDNET_HAVE_DATABASE_COMMANDS
      {"database_merger", COMMAND(hddnet::RunDatabaseMerger),
       "join databases of --shard runs (or any parts) into a new one, by image name"},
      {"feature_cutter", COMMAND(hddnet::RunFeatureCutter),
       "keep each image's N keypoints of largest scale (COLMAP SIFT at equal counts), before matching"},
#endif
  };
  return commands;
}

// --version: the project's version and the default model a run would load, by its hash
// (the model card's and the databases' identifier of a model).
int PrintVersion() {
  std::cout << "hddnet_colmap " << HDDNET_VERSION << "\n";
  const std::string model = hddnet::FindDefaultModelFile(hddnet::nets::kDefaultModelFileName);
  if (model.empty()) {
    std::cout << "default model: none found (models/" << hddnet::nets::kDefaultModelFileName
              << " of the build or install tree)\n";
    return 0;
  }
  try {
    std::cout << "default model: " << model << " (hash " << hddnet::HashFile(model) << ")\n";
  } catch (const std::exception& e) {
    std::cout << "default model: " << model << " (unreadable: " << e.what() << ")\n";
  }
  return 0;
}

int PrintHelp() {
  std::cout << "hddnet_colmap " << HDDNET_VERSION
            << " -- HDD-Net features for COLMAP (CPU)\n\n"
            << "Usage:\n  hddnet_colmap <command> [options]\n  hddnet_colmap <command> -h\n\n"
            << "Commands:\n  help\n  version  -- this version and the default model's hash\n";
  for (const auto& c : Commands()) std::cout << "  " << c.name << "  -- " << c.help << "\n";
  return 0;
}

#ifndef HDDNET_NETS_HELPER
// The directory of this executable (symbolic links resolved), with a trailing '/'.
std::string ExecutableDir() {
  std::vector<char> buf(4096);
  const ssize_t n = readlink("/proc/self/exe", buf.data(), buf.size() - 1);
  if (n <= 0) return "";
  const std::string path(buf.data(), static_cast<size_t>(n));
  return path.substr(0, path.rfind('/') + 1);
}

// Runs argv[0] (a network command) in hddnet_colmap_nets: beside this executable in the
// build tree, in libexec once installed.
int RunInNetsHelper(char** argv) {
  const std::string dir = ExecutableDir();
  std::vector<std::string> tried;
  for (const std::string& candidate :
       {dir + "hddnet_colmap_nets", dir + HDDNET_NETS_HELPER_FROM_BINDIR "/hddnet_colmap_nets"}) {
    tried.push_back(candidate);
    if (access(candidate.c_str(), X_OK) != 0) continue;
    std::vector<char*> args = {const_cast<char*>("hddnet_colmap")};
    for (char** a = argv; *a; ++a) args.push_back(*a);
    args.push_back(nullptr);
    execv(candidate.c_str(), args.data());
    std::cerr << "ERROR: cannot run '" << candidate << "' for '" << argv[0]
              << "': " << std::strerror(errno) << "\n";
    return 1;
  }
  std::cerr << "ERROR: '" << argv[0] << "' runs in hddnet_colmap_nets, found neither at '"
            << tried[0] << "' nor at '" << tried[1] << "' (reinstall hddnet_colmap)\n";
  return 1;
}
#endif

}  // namespace

int main(int argc, char** argv) {
  // Past a file-size limit (ulimit -f) the kernel would kill us with SIGXFSZ in the middle
  // of a write; ignored, the write fails with EFBIG, SQLite rolls the transaction back and
  // the user gets an error naming the database.
  std::signal(SIGXFSZ, SIG_IGN);
  // HDDNET_MAX_ISA: our kernels read it themselves; LibTorch and oneDNN need their own
  // variables before their first use (the nets helper inherits them).
  try {
    hddnet::ApplyIsaCapToLibraries();
  } catch (const std::exception& e) {
    std::cerr << "ERROR: " << e.what() << "\n";
    return 2;
  }
  if (argc < 2 || !std::strcmp(argv[1], "help") || !std::strcmp(argv[1], "-h") ||
      !std::strcmp(argv[1], "--help")) {
    return PrintHelp();
  }
  if (!std::strcmp(argv[1], "--version") || !std::strcmp(argv[1], "version")) return PrintVersion();
  for (const auto& c : Commands()) {
    if (c.name != std::string(argv[1])) continue;
    if (c.run) return c.run(argc - 1, argv + 1);
#ifdef HDDNET_NETS_HELPER
    std::cerr << "ERROR: '" << argv[1] << "' is a command of hddnet_colmap, not of its "
              << "network helper hddnet_colmap_nets\n";
    return 2;
#else
    return RunInNetsHelper(argv + 1);
#endif
  }
  std::cerr << "ERROR: unknown command '" << argv[1] << "' (see 'hddnet_colmap help')\n";
  return 2;
}
