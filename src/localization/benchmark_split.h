#pragma once
// A localisation benchmark made from a multi-view dataset with ground-truth cameras
// (Strecha's fountain-P11 and Herz-Jesu-P8, Middlebury's templeRing, a COLMAP model):
// every k-th view becomes a query, the rest the reference, written in the layout of
// Aachen Day-Night so that the same pipeline runs on both -- reference.nvm (known poses),
// database_intrinsics.txt, queries_with_intrinsics.txt -- plus the queries' true poses
// (queries_ground_truth.txt, `name qw qx qy qz tx ty tz`) for the evaluation.
#include <string>
#include <vector>

#include "localization/triangulation.h"

namespace hddnet {

// Cameras with intrinsics and poses, sorted by name, from: a folder of Strecha *.camera
// files (PINHOLE from K and the file's size), a Middlebury *_par.txt file (`name K R t`;
// the size read from the image in image_path), or a COLMAP model folder (text or binary).
// K is taken as the file gives it (its pixel convention is not stated; a half-pixel
// difference is far below the benchmark's thresholds).
std::vector<ReferenceImage> ReadGroundTruthCameras(const std::string& ground_truth_path,
                                                   const std::string& image_path);

struct LocalizationSplitOptions {
  int query_every = 3;   // views query_offset, query_offset + k, ... (name order) are queries
  int query_offset = 2;  // 2: the 3rd, 6th, ... view ("every third view a query")
  void Check() const;
};

struct LocalizationSplit {
  std::vector<ReferenceImage> references, queries;
};
LocalizationSplit SplitCameras(const std::vector<ReferenceImage>& cameras,
                               const LocalizationSplitOptions& options);

// Writes output_path/{reference.nvm, database_intrinsics.txt, queries_with_intrinsics.txt,
// queries_ground_truth.txt}.
void WriteLocalizationSplit(const LocalizationSplit& split, const std::string& output_path);

}  // namespace hddnet
