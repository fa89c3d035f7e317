// hddnet_colmap: COLMAP-style commands over the hddnet library.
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
