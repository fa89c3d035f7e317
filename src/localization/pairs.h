#pragma once
// Which images a localisation run matches, when the benchmark gives no pair list:
// query-to-reference pairs by retrieval (VLAD of the HDD-Net descriptors, top k reference
// images per query, as hloc's pairs_from_retrieval with NetVLAD), reference-to-reference
// pairs by retrieval among the references (the model has no points before triangulation)
// or by covisibility in a triangulated model (hloc's pairs_from_covisibility).
#include <string>
#include <utility>
#include <vector>

#include "localization/reconstruction.h"
#include "pairing/pairing.h"

namespace hddnet {

using NamePairs = std::vector<std::pair<std::string, std::string>>;

// The first column of each line ('#' comments and blank lines skipped): the names of an
// intrinsics list, a query list or an image list. Throws Error naming the file.
std::vector<std::string> ReadNameColumn(const std::string& path);

// For each query, its num_neighbors most similar reference images; with the queries equal
// to the references, each unordered pair once. The codebook is learnt on the references.
// Throws Error naming an image missing from the database or without HDD-Net features.
NamePairs RetrievalNamePairs(const std::string& database_path,
                             const std::vector<std::string>& query_names,
                             const std::vector<std::string>& reference_names,
                             const RetrievalOptions& options);

// For each image of the model, the num_matched images that share the most 3D points with it
// (ties by name), each unordered pair once.
NamePairs CovisibilityNamePairs(const Reconstruction& model, int num_matched);

// `name1 name2` per line, atomically.
void WriteNamePairs(const std::string& path, const NamePairs& pairs);

}  // namespace hddnet
