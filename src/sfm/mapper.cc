#include "sfm/mapper.h"

#include <algorithm>
#include <filesystem>

#include "sfm/colmap_runner.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {

namespace fs = std::filesystem;

void MapperOptions::Check() const {
  HDDNET_CHECK(!database_path.empty(), "MapperOptions.database_path is empty");
  HDDNET_CHECK(fs::is_regular_file(database_path), "database_path ", database_path,
               " is not a file");
  HDDNET_CHECK(!image_path.empty() && fs::is_directory(image_path), "image_path '", image_path,
               "' is not a folder");
  HDDNET_CHECK(!output_path.empty(), "MapperOptions.output_path is empty");
  HDDNET_CHECK(num_threads == -1 || num_threads >= 1,
               "Mapper.num_threads must be -1 (all cores) or >= 1, got ", num_threads);
  HDDNET_CHECK(random_seed >= 0, "random_seed must be >= 0, got ", random_seed);
}

namespace {
bool IsModelFolder(const fs::path& p) {
  const std::string n = p.filename().string();
  return fs::is_directory(p) && !n.empty() &&
         std::all_of(n.begin(), n.end(), [](char c) { return c >= '0' && c <= '9'; });
}
}  // namespace

MapperResult RunMapper(const MapperOptions& options) {
  options.Check();
  std::error_code ec;
  fs::create_directories(options.output_path, ec);
  HDDNET_CHECK(!ec, "cannot create output_path ", options.output_path, ": ", ec.message());
  for (const auto& e : fs::directory_iterator(options.output_path)) {
    HDDNET_CHECK(!IsModelFolder(e.path()), "output_path ", options.output_path,
                 " already holds model ", e.path().filename().string(),
                 ": use an empty folder (COLMAP would mix old and new models)");
  }
  const std::string exe = ColmapExecutable(options.colmap_executable);
  const std::string log =
      options.log_path.empty() ? (fs::path(options.output_path) / "mapper.log").string()
                               : options.log_path;
  const int threads = ResolveNumThreads(options.num_threads);
  std::vector<std::string> args = {"mapper", "--database_path", options.database_path,
                                   "--image_path", options.image_path, "--output_path",
                                   options.output_path, "--Mapper.num_threads",
                                   std::to_string(threads), "--random_seed",
                                   std::to_string(options.random_seed)};
  args.insert(args.end(), options.extra_args.begin(), options.extra_args.end());
  // The log is appended to: this run's part starts at its size now.
  std::error_code size_ec;
  const auto log_start = fs::exists(log) ? fs::file_size(log, size_ec) : 0;
  const auto this_run = [&] { return ReadFileToString(log).substr(size_ec ? 0 : log_start); };
  const char* const way_out =
      ": no good initial image pair, also after COLMAP's own relaxations (try fewer "
      "--Mapper.init_min_num_inliers, default 100, or a smaller --Mapper.init_min_tri_angle, "
      "default 16; or more keypoints)";
  try {
    RunColmap(exe, args, log);
  } catch (const Error& e) {
    // COLMAP 3.8 exits 1 ("failed to create sparse model") when no model was started.
    if (this_run().find(kNoInitialPairMessage) == std::string::npos) throw;
    throw Error(Msg("colmap mapper reconstructed no model from ", options.database_path, way_out,
                    "\n", e.what()));
  }

  std::vector<fs::path> folders;
  for (const auto& e : fs::directory_iterator(options.output_path)) {
    if (IsModelFolder(e.path())) folders.push_back(e.path());
  }
  std::sort(folders.begin(), folders.end(), [](const fs::path& a, const fs::path& b) {
    return std::stoll(a.filename().string()) < std::stoll(b.filename().string());
  });
  MapperResult result;
  {
    // The last search's verdict: a message before COLMAP's last relaxation was answered by it.
    const std::string text = this_run();
    const size_t last = text.rfind(kNoInitialPairMessage);
    const size_t relaxed = text.rfind("Relaxing the initialization constraints");
    result.no_initial_pair =
        last != std::string::npos && (relaxed == std::string::npos || last > relaxed);
  }
  HDDNET_CHECK(!folders.empty(), "colmap mapper reconstructed no model from ",
               options.database_path,
               result.no_initial_pair ? way_out : "",
               " (command: ", FormatCommandLine(exe, args), "; log: ", log, ")\n",
               TailOfFile(log));
  for (const auto& f : folders) {
    result.models.push_back(AnalyzeModel(
        exe, f.string(), (fs::path(options.output_path) / ("model_analyzer_" + f.filename().string() + ".log")).string()));
    const int i = static_cast<int>(result.models.size()) - 1;
    if (result.best < 0 ||
        result.models[i].registered_images > result.models[result.best].registered_images) {
      result.best = i;
    }
  }
  return result;
}

}  // namespace hddnet
