#include <iostream>

#include "colmap_plugin/commands.h"
#include "colmap_plugin/option_manager.h"

namespace hddnet {

int RunFeatureExtractor(int argc, char** argv) {
  std::cerr << "feature_extractor: being implemented\n";
  return 1;
}

}  // namespace hddnet
