#pragma once
// hloc's feature and match files (cvg/Hierarchical-Localization), HDF5:
//   features.h5  one group per image name ('/' in a name nests groups, as h5py does):
//                keypoints  N x 2 float, 0-based pixel centres (COLMAP's x - 0.5)
//                descriptors D x N float   scores N float   image_size [w, h] int64
//   matches.h5   one group per pair, named names_to_pair(a, b) = a'/'b with '/' in the
//                names replaced by '-' (older files: a'_'b); matches0 N_a int32 (index
//                into b or -1), matching_scores0 N_a float
// hloc stores floats as float16 by default (as_half); HDF5 converts on reading.
// Exports write float32. The database keeps no keypoint scores: exported scores are
// the keypoints' rank (HDD-Net stores them by decreasing score), 1 down to 1/N.
#include <string>

namespace hddnet {

struct HlocExportOptions {
  std::string database_path;
  std::string features_path;  // features.h5 to write
  std::string matches_path;   // matches.h5 to write ("" = none): every `matches` row
  void Check() const;
};

struct HlocImportOptions {
  std::string database_path;
  std::string features_path;   // features.h5 to read
  std::string matches_path;    // matches.h5 to read ("" = none)
  std::string pairs_path;      // hloc's pairs file ("name1 name2" lines) for the matches
  std::string camera_model = "SIMPLE_RADIAL";  // for images new to the database
  double default_focal_length_factor = 1.2;    // focal = factor * max(w, h), no prior
  double min_match_score = 0;  // matches below it are dropped
  void Check() const;
};

struct HlocSummary {
  int num_images = 0, num_pairs = 0;
  int num_skipped = 0;  // images that already had features (left as they were)
};

HlocSummary ExportHlocFiles(const HlocExportOptions& options);
// Images new to the database get a camera and an image row; images that already have
// keypoints are skipped. Pairs already in `matches` are skipped. One transaction per file.
HlocSummary ImportHlocFiles(const HlocImportOptions& options);

// hloc's pair key: names_to_pair and names_to_pair_old.
std::string HlocPairKey(const std::string& name1, const std::string& name2);
std::string HlocPairKeyOld(const std::string& name1, const std::string& name2);

}  // namespace hddnet
