#pragma once
// Local-feature methods compared by the evaluation: each turns an image file into
// keypoints (COLMAP convention, `score` higher = stronger) and float descriptors
// (L2-normalised rows). Matching is not theirs: every method goes through the same
// MatchDescriptors with the same options.
#include <memory>
#include <string>
#include <vector>

#include "features/extractor.h"
#include "features/types.h"

namespace hddnet {

class LocalFeatureMethod {
 public:
  virtual ~LocalFeatureMethod() = default;

  virtual std::string name() const = 0;
  // One line on what exactly runs (version, options), for the reports.
  virtual std::string description() const = 0;

  // Features of one image for a budget of `max_features`. A method may return more
  // than the budget (COLMAP does); the evaluation keeps the top ones by score.
  virtual void Extract(const std::string& image_path, int max_features,
                       FeatureKeypoints* keypoints, FeatureDescriptors* descriptors) = 0;

  // Several images at once (a sequence). The default calls Extract per image;
  // methods with a per-call start-up cost (an external binary) override it.
  virtual void ExtractBatch(const std::vector<std::string>& image_paths, int max_features,
                            std::vector<FeatureKeypoints>* keypoints,
                            std::vector<FeatureDescriptors>* descriptors);
};

// OpenCV's SIFT in-process (cv::SIFT, nfeatures = budget, otherwise OpenCV's
// defaults); descriptors L2-normalised, or RootSIFT.
struct OpenCvSiftOptions {
  bool root_sift = false;
};
std::unique_ptr<LocalFeatureMethod> CreateOpenCvSiftMethod(const OpenCvSiftOptions& options);

// COLMAP's CPU SIFT through the `colmap feature_extractor` binary, read back from
// its SQLite database. COLMAP's defaults except the budget
// (--SiftExtraction.max_num_features). COLMAP keeps whole DoG levels, coarsest
// first, until the budget is exceeded, and adds extra orientations, so it usually
// returns more than the budget; keypoint `score` is set to the keypoint's scale,
// COLMAP's own ranking, so that a top-N cut keeps what COLMAP prefers.
struct ColmapSiftOptions {
  std::string colmap_executable = "colmap";
  int num_threads = -1;     // --SiftExtraction.num_threads
  std::string work_dir;     // temporary folders go here; empty = the system temp folder
  bool keep_work_dir = false;  // keep COLMAP's database and log (debugging)
};
std::unique_ptr<LocalFeatureMethod> CreateColmapSiftMethod(const ColmapSiftOptions& options);

// COLMAP's uint8 SIFT descriptors -> float rows, L2-normalised (zero rows stay zero).
FeatureDescriptors NormalizeUint8Descriptors(const std::vector<uint8_t>& data, int rows, int cols);

// HDD-Net through the library's FeatureExtractor (features/extractor.h).
struct HDDNetMethodOptions {
  // The extractor's options as the feature_extractor command has them (model, threads,
  // scheme); max_num_features is replaced by each requested budget.
  HDDNetExtractionOptions extraction;
  // Budgets the evaluation will ask for: each image is extracted once for all of them
  // (FeatureExtractor::ExtractBudgets) instead of once per budget.
  std::vector<int> budgets;
};
// Throws Error when the library was built without the HDD-Net extractor.
std::unique_ptr<LocalFeatureMethod> CreateHDDNetMethod(const HDDNetMethodOptions& options);
bool HaveHDDNetMethod();

}  // namespace hddnet
