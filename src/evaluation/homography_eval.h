#pragma once
// Image-matching metrics on homography pairs: the D2-Net/HPatches protocol (mean
// matching accuracy of mutual nearest neighbours at 1..10 px) extended as in the
// HDD-Net paper (top-N keypoints, MMA over the budget N), plus repeatability.
//
// Coordinates: homographies map OpenCV pixel coordinates (origin at the centre of
// the first pixel). Keypoints come in COLMAP's convention, OpenCV + 0.5
// (kColmapPixelOffset); they are converted before any geometry. All distances are
// measured in image 2 of a pair (image k of a sequence), as D2-Net does.
#include <Eigen/Core>
#include <iosfwd>
#include <string>
#include <vector>

#include "evaluation/hpatches.h"
#include "features/types.h"
#include "matching/matcher.h"

namespace hddnet {

class LocalFeatureMethod;

struct HomographyEvalOptions {
  // Pixel thresholds for a correct match (distance <= threshold), increasing.
  std::vector<double> thresholds = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  // Distance for a keypoint to count as repeated (Key.Net/HPatches: 3 px).
  double repeatability_threshold = 3.0;
  // The one matcher for every method. Default: mutual nearest neighbours only
  // (no ratio test, no distance limit), as in D2-Net's HPatches benchmark.
  MatchingOptions matching = MutualNearestNeighbours();

  static MatchingOptions MutualNearestNeighbours();
  void Check() const;  // throws Error naming the bad option
};

// The features of one image as a method returned them.
struct ImageFeatures {
  int width = 0, height = 0;
  FeatureKeypoints keypoints;      // COLMAP convention; `score`: higher = stronger
  FeatureDescriptors descriptors;  // rows aligned with keypoints, L2-normalised
};

// COLMAP-convention keypoint -> OpenCV pixel coordinates (the homographies' frame).
Eigen::Vector2d ColmapToOpenCv(const FeatureKeypoint& keypoint);

// Indices of the `budget` highest-scoring keypoints, by decreasing score (ties: lower
// index first). All of them, in that order, when there are at most `budget`.
std::vector<int> SelectTopKeypoints(const FeatureKeypoints& keypoints, int budget);

// Metrics of one pair (image 1, image 2) for a keypoint budget N.
struct PairMetrics {
  std::string sequence;
  std::string group;
  int image1 = 1, image2 = 2;  // image indices within the sequence
  int budget = 0;
  int num_returned1 = 0, num_returned2 = 0;    // keypoints the method returned
  int num_keypoints1 = 0, num_keypoints2 = 0;  // after keeping the top N by score
  int num_matches = 0;                         // mutual nearest neighbours (by default)
  std::vector<int> num_correct;                // per threshold
  std::vector<double> mma;        // D2-Net: num_correct / num_matches (0 without matches)
  std::vector<double> paper_mma;  // HDD-Net paper: num_correct / N
  // Keypoints whose projection lands inside the other image (the common region).
  int num_common1 = 0, num_common2 = 0;
  int num_repeated = 0;        // one-to-one pairs of common keypoints within the threshold
  double repeatability = 0;    // num_repeated / min(num_common1, num_common2); 0 if that is 0
};

// Means over the pairs of a group.
struct GroupMetrics {
  std::string group;
  int num_pairs = 0;
  std::vector<double> mma, paper_mma, num_correct;  // per threshold
  double repeatability = 0;
  double num_matches = 0;
  double num_keypoints = 0;  // per image, after the top-N cut
  double num_returned = 0;   // per image, before it
};

struct HomographyEvalSummary {
  int budget = 0;
  std::vector<double> thresholds;
  std::vector<PairMetrics> pairs;
  // viewpoint, illumination, other groups by name, then "overall" (all pairs).
  std::vector<GroupMetrics> groups;

  const GroupMetrics& overall() const { return groups.back(); }
  const GroupMetrics* FindGroup(const std::string& group) const;  // nullptr if absent
  // Index of `threshold` in `thresholds`, or -1.
  int ThresholdIndex(double threshold) const;
};

PairMetrics EvaluatePair(const Eigen::Matrix3d& H_1_2, const ImageFeatures& image1,
                         const ImageFeatures& image2, int budget,
                         const HomographyEvalOptions& options);

// Order and means of groups as described in HomographyEvalSummary::groups.
std::vector<GroupMetrics> AggregateByGroup(const std::vector<PairMetrics>& pairs,
                                           int num_thresholds);

// In-memory pairs, e.g. the trainer's validation set.
struct FeaturesPair {
  std::string sequence = "pair";
  std::string group = "all";  // must not be "overall" (the aggregate of all groups)
  int image1 = 1, image2 = 2;
  Eigen::Matrix3d H_1_2 = Eigen::Matrix3d::Identity();  // OpenCV pixels of 1 -> 2
  ImageFeatures features1, features2;
};

HomographyEvalSummary EvaluateHomographyPairs(const std::vector<FeaturesPair>& pairs, int budget,
                                              const HomographyEvalOptions& options);

// A whole HPatches-layout dataset, every method at every budget.
struct DatasetEvalOptions {
  HomographyDatasetOptions dataset;
  HomographyEvalOptions eval;
  std::ostream* progress = nullptr;  // one line per method, budget and sequence
};

struct MethodRun {
  std::string method;
  std::string description;
  int budget = 0;
  HomographyEvalSummary summary;
};

struct HomographyEvalResult {
  std::string dataset_dir;
  std::vector<HomographySequence> sequences;  // evaluated
  std::vector<SkippedSequence> skipped;
  DatasetEvalOptions options;
  std::vector<MethodRun> runs;  // methods in the given order, budgets inside
};

HomographyEvalResult EvaluateDataset(const std::string& dataset_dir,
                                     const std::vector<LocalFeatureMethod*>& methods,
                                     const std::vector<int>& budgets,
                                     const DatasetEvalOptions& options);

}  // namespace hddnet
