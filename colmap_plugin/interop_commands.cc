// Other tools' files: export_eth (the ETH local-feature benchmark's .bin files);
// export_features / export_matches / import_features / import_matches (hloc's HDF5 files).
#include <functional>
#include <iostream>
#include <sstream>

#include "colmap_plugin/commands.h"
#include "colmap_plugin/option_manager.h"
#include "database/database.h"
#include "geometry/verification.h"
#include "interop/eth_format.h"
#include "interop/hloc_format.h"
#include "util/misc.h"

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
  return ReportErrors([&] {
    const EthExportSummary s = ExportEthBenchmarkFiles(o);
    std::cout << "Wrote " << s.num_images << " images and " << s.num_pairs << " pairs to "
              << o.output_path << "\n";
    return 0;
  });
}

namespace {

int Report(const std::function<HlocSummary()>& run) {
  return ReportErrors([&] {
    const HlocSummary s = run();
    std::cout << "Done: " << s.num_images << " images, " << s.num_pairs << " pairs";
    if (s.num_skipped) std::cout << ", " << s.num_skipped << " images that already had features skipped";
    std::cout << "\n";
    return 0;
  });
}

}  // namespace

int RunExportFeatures(int argc, char** argv) {
  HlocExportOptions o;
  OptionManager opts("export_features");
  opts.AddRequired("database_path", &o.database_path, "COLMAP database with features");
  opts.AddRequired("output_path", &o.features_path, "hloc features.h5 to write");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  return Report([&] { return ExportHlocFiles(o); });
}

int RunExportMatches(int argc, char** argv) {
  HlocExportOptions o;
  OptionManager opts("export_matches");
  opts.AddRequired("database_path", &o.database_path, "COLMAP database with matches");
  opts.AddRequired("output_path", &o.matches_path, "hloc matches.h5 to write (raw matches)");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  return Report([&] { return ExportHlocFiles(o); });
}

int RunImportFeatures(int argc, char** argv) {
  HlocImportOptions o;
  OptionManager opts("import_features");
  opts.AddRequired("database_path", &o.database_path, "COLMAP database (created if missing)");
  opts.AddRequired("features_path", &o.features_path, "hloc features.h5 (any extractor)");
  opts.Add("ImageReader.camera_model", &o.camera_model, "camera model of new images");
  opts.Add("ImageReader.default_focal_length_factor", &o.default_focal_length_factor,
           "focal = factor * max(width, height) for new images");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  return Report([&] { return ImportHlocFiles(o); });
}

int RunImportMatches(int argc, char** argv) {
  HlocImportOptions o;
  VerificationOptions v;
  bool skip_verification = false;
  OptionManager opts("import_matches");
  opts.AddRequired("database_path", &o.database_path, "COLMAP database with the features");
  opts.AddRequired("matches_path", &o.matches_path, "hloc matches.h5");
  opts.AddRequired("pairs_path", &o.pairs_path, "hloc pairs file (name1 name2 per line)");
  opts.Add("min_match_score", &o.min_match_score, "drop matches scored below this");
  opts.AddBool("skip_geometric_verification", &skip_verification,
               "only write raw matches (no colmap matches_importer)");
  opts.Add("colmap_executable", &v.colmap_executable,
           "colmap executable (default: $HDDNET_COLMAP_EXECUTABLE, else colmap on PATH)");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  return Report([&] {
    const HlocSummary s = ImportHlocFiles(o);
    if (!skip_verification) {
      std::vector<std::pair<std::string, std::string>> pairs;
      ForEachDataLine(o.pairs_path, [&](const std::string& line, int) {
        std::istringstream words(line);
        std::string a, b;
        words >> a >> b;
        if (!b.empty() && a != b) pairs.emplace_back(a, b);
      });
      std::cout << "Geometric verification by colmap matches_importer (log: "
                << VerificationLogPath(o.database_path, v) << ")" << std::endl;
      VerifyWithColmap(o.database_path, pairs, v);
    }
    return s;
  });
}

}  // namespace hddnet
