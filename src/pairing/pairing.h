#pragma once
// Which image pairs to match: all pairs (in blocks), an imported list of name pairs, a
// sequential window (video), or retrieval by a global descriptor aggregated from the
// local features. Pairs are (image_id1, image_id2) in the order they will be matched
// (Lowe's ratio test runs from the first image to the second), each unordered pair once.
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "database/database.h"
#include "features/types.h"

namespace hddnet {

using ImagePair = std::pair<image_t, image_t>;

// Drops self pairs and repeats ((a, b) and (b, a) are one pair; the first occurrence's
// order is kept). Counts what was dropped when the pointers are given.
std::vector<ImagePair> DeduplicatePairs(const std::vector<ImagePair>& pairs,
                                        int* num_self = nullptr, int* num_duplicates = nullptr);

// The database's images sorted by name (ids are not in name order in COLMAP databases).
std::vector<ImageRecord> ImagesSortedByName(const Database& database);

// All pairs of `image_ids`, i < j in list order, grouped in blocks of block_size x
// block_size images (COLMAP's ExhaustiveMatching.block_size) so that one block touches
// at most 2 * block_size images' descriptors.
std::vector<ImagePair> ExhaustivePairs(const std::vector<image_t>& image_ids, int block_size = 50);

struct PairList {
  std::vector<ImagePair> pairs;            // deduplicated, in file order
  std::vector<std::string> missing_names;  // names not in the database, each once
  int num_self = 0, num_duplicates = 0;
};
// Reads lines "name1 name2" ('#' comments and blank lines allowed; extra columns are
// ignored, as COLMAP does). Throws Error naming the file and line for a line with one name.
PairList ReadPairList(const std::string& path, const Database& database);

struct SequentialPairingOptions {
  int overlap = 10;              // each image is matched with the next `overlap` images
  bool quadratic_overlap = true; // and with the images 2^k further on (COLMAP's default)
  void Check() const;
};
// Pairs of consecutive images in name order (COLMAP's sequential_matcher).
std::vector<ImagePair> SequentialPairs(const std::vector<image_t>& ordered_ids,
                                       const SequentialPairingOptions& options);

struct RetrievalOptions {
  int num_neighbors = 20;     // top-k most similar images per image
  int num_words = 32;         // VLAD codebook size (k-means on the descriptors)
  int num_iterations = 10;    // k-means iterations
  int max_training_descriptors = 50000;  // sampled for the codebook
  uint32_t seed = 1;
  void Check() const;
};

// A VLAD codebook learned from (a sample of) the images' descriptors.
struct VladCodebook {
  FeatureDescriptors centers;  // num_words x D (k-means means)
};
VladCodebook TrainVladCodebook(const std::vector<const FeatureDescriptors*>& descriptors,
                               const RetrievalOptions& options);
// VLAD: residuals to the nearest word summed per word, intra-normalised, signed square
// root, L2-normalised; num_words * D values.
Eigen::VectorXf VladDescriptor(const FeatureDescriptors& descriptors, const VladCodebook& codebook);

// VLAD global descriptors of the database's images `ids` (rows in that order), from a
// codebook learnt on the HDD-Net descriptors of the first num_codebook_images of them (all
// by default). Throws Error naming an image without them.
Eigen::MatrixXf ComputeGlobalDescriptors(const std::string& database_path,
                                         const std::vector<image_t>& ids,
                                         const RetrievalOptions& retrieval,
                                         size_t num_codebook_images = SIZE_MAX);
// For every image, its num_neighbors most similar images (dot product of the global
// descriptors); pairs deduplicated. global.row(i) belongs to image_ids[i].
std::vector<ImagePair> RetrievalPairs(const std::vector<image_t>& image_ids,
                                      const Eigen::MatrixXf& global, int num_neighbors);
// For every query, its num_neighbors most similar database images (an image is never its
// own neighbour; ties go to the lower row): localisation's query-to-reference pairs.
// query_global.row(i) belongs to query_ids[i], database_global.row(j) to database_ids[j].
std::vector<ImagePair> RetrievalPairs(const std::vector<image_t>& query_ids,
                                      const Eigen::MatrixXf& query_global,
                                      const std::vector<image_t>& database_ids,
                                      const Eigen::MatrixXf& database_global, int num_neighbors);

}  // namespace hddnet
