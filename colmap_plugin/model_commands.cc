// model_info: what a model file holds; model_init: a randomly initialised model file
// (untrained, flagged as such) for benchmarks and smoke tests.
#include <iostream>

#include "colmap_plugin/commands.h"
#include "colmap_plugin/option_manager.h"
#include "nets/model_file.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {

int RunModelInfo(int argc, char** argv) {
  std::string path;
  OptionManager opts("model_info");
  opts.Add("model_path", &path, "model file (default: the default model)");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  try {
    if (path.empty()) path = FindDefaultModelFile(nets::kDefaultModelFileName);
    HDDNET_CHECK(!path.empty(), "no default model installed; pass --model_path");
    const auto info = nets::ReadModelFileInfo(path);
    std::cout << "path: " << info.path << "\nhash: " << info.hash
              << "\nformat_version: " << info.format_version
              << "\ntrained: "
              << (info.IsTrained() ? "yes" : "NO (random weights for " + info.UntrainedParts() + ")")
              << "\n";
    for (const auto& [k, v] : info.metadata) std::cout << "metadata." << k << ": " << v << "\n";
    std::cout << info.config.ToText();
    nets::LoadModelFile(path);  // full validation of the tensors
    std::cout << "tensors: OK\n";
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "ERROR: " << e.what() << "\n";
    return 1;
  }
}

int RunModelInit(int argc, char** argv) {
  std::string path, variant = "release";
  int seed = 0;
  OptionManager opts("model_init");
  opts.AddRequired("output_path", &path, "model file to write");
  opts.Add("variant", &variant, "descriptor variant: release (128-d) or paper (256-d)");
  opts.Add("seed", &seed, "random seed of the initialisation");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  try {
    torch::manual_seed(seed);
    const auto config = nets::DescriptorVariantFromName(variant) == nets::DescriptorVariant::kPaper
                            ? nets::ModelConfig::Paper()
                            : nets::ModelConfig::Release();
    nets::HDDNet model(config);
    nets::SaveModelFile(path, model,
                        {{"name", "random initialisation (untrained)"},
                         {"training_steps", "0"},
                         {"seed", std::to_string(seed)}});
    std::cout << "Wrote an UNTRAINED " << variant << " model to " << path
              << " (for benchmarks and smoke tests only: its features are meaningless)\n";
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "ERROR: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace hddnet
