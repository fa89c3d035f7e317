// hddnet_colmap: COLMAP-style commands over the hddnet library.
#include <csignal>
#include <cstring>
#include <functional>
#include <iostream>
#include <string>
#include <vector>

#include "colmap_plugin/commands.h"

namespace {

struct Command {
  const char* name;
  int (*run)(int, char**);
  const char* help;
};

const std::vector<Command>& Commands() {
  static const std::vector<Command> commands = {
      {"feature_extractor", hddnet::RunFeatureExtractor,
       "extract HDD-Net features from images into a COLMAP database"},
      {"model_info", hddnet::RunModelInfo, "show and validate a model file"},
      {"model_init", hddnet::RunModelInit,
       "write a randomly initialised (untrained) model, for benchmarks and smoke tests"},
#ifdef HDDNET_HAVE_GENERATE_SCENE_COMMAND
      {"generate_scene", hddnet::RunGenerateScene,
       "render a synthetic scene (images + ground-truth cameras) for demos and tests"},
#endif
#ifdef HDDNET_HAVE_MATCHER_COMMANDS
      {"exhaustive_matcher", hddnet::RunExhaustiveMatcher,
       "match HDD-Net descriptors of all image pairs, then verify them with colmap"},
      {"matches_importer", hddnet::RunMatchesImporter,
       "match the image pairs of a list file (name1 name2), then verify them with colmap"},
      {"sequential_matcher", hddnet::RunSequentialMatcher,
       "match each image with its neighbours in name order (video), then verify"},
      {"retrieval_matcher", hddnet::RunRetrievalMatcher,
       "match each image with its top-k images by a global (VLAD) descriptor, then verify"},
#endif
#ifdef HDDNET_HAVE_SFM_COMMANDS
      {"mapper", hddnet::RunMapperCommand,
       "run colmap mapper and report the model with the most registered images"},
      {"model_analyzer", hddnet::RunModelAnalyzerCommand,
       "statistics of a model (ETH benchmark columns), as text and JSON; pose errors vs ground truth"},
#endif
#ifdef HDDNET_HAVE_LOCALIZATION_COMMANDS
      {"localization_split", hddnet::RunLocalizationSplit,
       "make a localisation benchmark (Aachen layout) from ground-truth cameras: every k-th view a query"},
      {"point_triangulator", hddnet::RunPointTriangulatorCommand,
       "triangulate a reference model of known poses (NVM or COLMAP) with colmap point_triangulator"},
      {"set_intrinsics", hddnet::RunSetIntrinsics,
       "write known intrinsics (e.g. the queries') into a database's cameras, marked as known"},
      {"pairs_from_retrieval", hddnet::RunPairsFromRetrieval,
       "query-to-reference pairs: top-k reference images per query by VLAD"},
      {"pairs_from_covisibility", hddnet::RunPairsFromCovisibility,
       "reference pairs: the images sharing the most 3D points in a model"},
      {"localizer", hddnet::RunLocalizer,
       "localise queries against a triangulated reference model (P3P LO-RANSAC + Ceres), one pose per query"},
      {"localization_evaluator", hddnet::RunLocalizationEvaluator,
       "position and rotation errors of localised queries, percentages within thresholds"},
#endif
#ifdef HDDNET_HAVE_DRAW_COMMANDS
      {"draw_keypoints", hddnet::RunDrawKeypoints,
       "PNG per image: its keypoints from a database, scaled by scale, coloured by score rank"},
      {"draw_matches", hddnet::RunDrawMatches,
       "PNG of an image pair side by side: verified inlier matches and the other raw matches"},
#endif
#ifdef HDDNET_HAVE_INTEROP_COMMANDS
      {"export_eth", hddnet::RunExportEth,
       "keypoints, descriptors and matches as the ETH local-feature benchmark's .bin files"},
      {"export_features", hddnet::RunExportFeatures, "features of a database as hloc's features.h5"},
      {"export_matches", hddnet::RunExportMatches, "raw matches of a database as hloc's matches.h5"},
      {"import_features", hddnet::RunImportFeatures,
       "hloc features.h5 (SuperPoint, DISK, ALIKED, ...) into a COLMAP database"},
      {"import_matches", hddnet::RunImportMatches,
       "hloc matches.h5 of a pairs file into a database, then verify with colmap"},
#endif
#ifdef HDDNET_HAVE_DATABASE_COMMANDS
      {"database_merger", hddnet::RunDatabaseMerger,
       "join databases of --shard runs (or any parts) into a new one, by image name"},
#endif
  };
  return commands;
}

int PrintHelp() {
  std::cout << "hddnet_colmap " << HDDNET_VERSION
            << " -- HDD-Net features for COLMAP (CPU)\n\n"
            << "Usage:\n  hddnet_colmap <command> [options]\n  hddnet_colmap <command> -h\n\n"
            << "Commands:\n  help\n";
  for (const auto& c : Commands()) std::cout << "  " << c.name << "  -- " << c.help << "\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  // Past a file-size limit (ulimit -f) the kernel would kill us with SIGXFSZ in the middle
  // of a write; ignored, the write fails with EFBIG, SQLite rolls the transaction back and
  // the user gets an error naming the database.
  std::signal(SIGXFSZ, SIG_IGN);
  if (argc < 2 || !std::strcmp(argv[1], "help") || !std::strcmp(argv[1], "-h") ||
      !std::strcmp(argv[1], "--help")) {
    return PrintHelp();
  }
  for (const auto& c : Commands()) {
    if (c.name == std::string(argv[1])) return c.run(argc - 1, argv + 1);
  }
  std::cerr << "ERROR: unknown command '" << argv[1] << "' (see 'hddnet_colmap help')\n";
  return 2;
}
