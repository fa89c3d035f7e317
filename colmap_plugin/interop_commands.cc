// export_eth: the ETH local-feature benchmark's .bin files from a database.
#include <iostream>

#include "colmap_plugin/commands.h"
#include "colmap_plugin/option_manager.h"
#include "interop/eth_format.h"

namespace hddnet {

int RunExportEth(int argc, char** argv) {
  EthExportOptions o;
  OptionManager opts("export_eth");
  opts.AddRequired("database_path", &o.database_path, "COLMAP database with features");
  opts.AddRequired("output_path", &o.output_path,
                   "folder for keypoints/, descriptors/ and matches/ (<IMG1>---<IMG2>.bin)");
  opts.AddBool("export_descriptors", &o.export_descriptors, "write descriptors/*.bin");
  opts.AddBool("export_matches", &o.export_matches, "write matches/*.bin (the raw matches)");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  try {
    const EthExportSummary s = ExportEthBenchmarkFiles(o);
    std::cout << "Wrote " << s.num_images << " images and " << s.num_pairs << " pairs to "
              << o.output_path << "\n";
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "ERROR: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace hddnet
