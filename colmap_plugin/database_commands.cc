// database_merger: COLMAP's command of that name (--database_path1, --database_path2,
// --merged_database_path), for any number of inputs (--database_list_path) and keeping
// hddnet's float descriptors and hddnet_features rows. feature_cutter: COLMAP SIFT's
// features cut to the top N by scale (equal keypoint counts, the paper's protocol).
#include <iostream>

#include "colmap_plugin/commands.h"
#include "colmap_plugin/option_manager.h"
#include "database/database.h"
#include "database/merge.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {

int RunDatabaseMerger(int argc, char** argv) {
  DatabaseMergeOptions o;
  std::string path1, path2, list_path;
  OptionManager opts("database_merger");
  opts.Add("database_path1", &path1, "first input database");
  opts.Add("database_path2", &path2, "second input database");
  opts.Add("database_list_path", &list_path,
           "file of input databases, one path per line (after database_path1/2 if given)");
  opts.AddRequired("merged_database_path", &o.output_path,
                   "database to create (must not exist)");
  opts.AddBool("merge_identical_cameras", &o.merge_identical_cameras,
               "one camera for cameras equal in model, size and parameters (single_camera "
               "runs); 0 keeps each input's cameras apart");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  return ReportErrors([&] {
    for (const std::string& p : {path1, path2})
      if (!p.empty()) o.input_paths.push_back(p);
    if (!list_path.empty())
      ForEachDataLine(list_path, [&](const std::string& line, int) { o.input_paths.push_back(line); });
    const DatabaseMergeSummary s = MergeDatabases(o, std::cout);
    std::cout << "Merged: " << s.num_images << " images (" << s.num_shared_images
              << " found in several inputs), " << s.num_cameras << " cameras, "
              << s.num_features << " with features, " << s.num_matches_rows << " matches rows, "
              << s.num_two_view_rows << " two-view geometries (" << s.num_shared_pairs
              << " rows found in several inputs) into " << o.output_path << "\n";
    return 0;
  });
}

int RunFeatureCutter(int argc, char** argv) {
  std::string path;
  int max_num_features = 0;
  OptionManager opts("feature_cutter");
  opts.AddRequired("database_path", &path,
                   "database whose features (e.g. colmap feature_extractor's SIFT) are cut, "
                   "before matching");
  opts.AddRequired("max_num_features", &max_num_features,
                   "keypoints kept per image: those of largest scale");
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  return ReportErrors([&] {
    HDDNET_CHECK(max_num_features >= 1, "--max_num_features must be >= 1, got ", max_num_features);
    const size_t cut = CutFeaturesToLargestScale(path, static_cast<size_t>(max_num_features));
    std::cout << "Cut " << cut << " images to their " << max_num_features
              << " keypoints of largest scale in " << path << "\n";
    return 0;
  });
}

}  // namespace hddnet
