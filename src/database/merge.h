#pragma once
// Joins databases written by runs on parts of a set (`--shard K/N`, or several folders)
// into one, by image name: the database a single run over everything would write, up to
// the order of ids. Images and cameras get new ids (images in name order); keypoint
// indices are kept, so matches stay valid. An image found in several inputs (e.g. each
// matcher shard ran on its own copy of the features database) must have the same camera
// and features in each; a pair in several inputs, the same matches. Conflicts stop the
// merge naming the files, the image or pair and what differs.
//
// The inputs are opened read-only. The output must not exist: it is written under a
// temporary name and appears only when complete, so an interrupted merge leaves nothing
// behind to mistake for a result. The output has COLMAP 3.8's schema (COLMAP 4 upgrades it).
#include <ostream>
#include <string>
#include <vector>

namespace hddnet {

struct DatabaseMergeOptions {
  std::vector<std::string> input_paths;
  std::string output_path;
  // Cameras equal in model, size, parameters and prior flag become one (inputs of
  // ImageReader.single_camera runs); otherwise each input camera stays its own.
  bool merge_identical_cameras = false;
  void Check() const;  // throws Error naming the bad option
};

struct DatabaseMergeSummary {
  int num_cameras = 0, num_images = 0;
  int num_shared_images = 0;  // found in more than one input (identical there)
  int num_features = 0;       // images with keypoints
  int num_matches_rows = 0, num_two_view_rows = 0;
  int num_shared_pairs = 0;   // rows found in more than one input (identical there)
};

DatabaseMergeSummary MergeDatabases(const DatabaseMergeOptions& options, std::ostream& log);

}  // namespace hddnet
