#include "localization/pairs.h"

#include <algorithm>
#include <map>
#include <set>
#include <sstream>

#include "database/database.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {

std::vector<std::string> ReadNameColumn(const std::string& path) {
  std::vector<std::string> names;
  ForEachDataLine(path, [&](const std::string& line, int) {
    std::istringstream ls(line);
    std::string name;
    ls >> name;
    names.push_back(name);
  });
  HDDNET_CHECK(!names.empty(), path, ": no image names");
  return names;
}

NamePairs RetrievalNamePairs(const std::string& database_path,
                             const std::vector<std::string>& query_names,
                             const std::vector<std::string>& reference_names,
                             const RetrievalOptions& options) {
  options.Check();
  HDDNET_CHECK(!reference_names.empty(), "retrieval needs reference images");
  std::map<image_t, std::string> name_of;
  std::vector<image_t> query_ids, reference_ids;
  {
    const std::unique_ptr<Database> db = Database::Open(database_path);
    for (auto [names, ids] : {std::make_pair(&query_names, &query_ids),
                              std::make_pair(&reference_names, &reference_ids)}) {
      for (const std::string& n : *names) {
        const auto image = db->ReadImageWithName(n);
        HDDNET_CHECK(image, "image '", n, "' is not in the database ", database_path);
        ids->push_back(image->image_id);
        name_of[image->image_id] = n;
      }
    }
  }
  // One codebook, learnt on the references, describes both sides: the references first,
  // then the queries that are not references, each image once.
  std::vector<image_t> all = reference_ids;
  std::map<image_t, Eigen::Index> row;
  for (size_t i = 0; i < all.size(); ++i) row.emplace(all[i], static_cast<Eigen::Index>(i));
  for (image_t id : query_ids)
    if (row.emplace(id, static_cast<Eigen::Index>(all.size())).second) all.push_back(id);
  const Eigen::MatrixXf global_all = ComputeGlobalDescriptors(database_path, all, options,
                                                              reference_ids.size());
  auto rows = [&](const std::vector<image_t>& ids) {
    Eigen::MatrixXf m(ids.size(), global_all.cols());
    for (size_t i = 0; i < ids.size(); ++i) m.row(i) = global_all.row(row.at(ids[i]));
    return m;
  };
  const std::vector<ImagePair> pairs = RetrievalPairs(query_ids, rows(query_ids), reference_ids,
                                                      rows(reference_ids), options.num_neighbors);
  NamePairs out;
  for (const ImagePair& p : pairs) out.emplace_back(name_of.at(p.first), name_of.at(p.second));
  return out;
}

NamePairs CovisibilityNamePairs(const Reconstruction& model, int num_matched) {
  HDDNET_CHECK(num_matched >= 1, "num_matched must be >= 1, got ", num_matched);
  std::map<uint32_t, std::map<uint32_t, int>> shared;
  for (const auto& [id, point] : model.points3D) {
    std::set<uint32_t> images;
    for (const auto& [image_id, idx] : point.track) images.insert(image_id);
    for (uint32_t a : images)
      for (uint32_t b : images)
        if (a != b) ++shared[a][b];
  }
  NamePairs out;
  std::set<std::pair<uint32_t, uint32_t>> seen;
  for (const auto& [a, counts] : shared) {
    std::vector<std::pair<int, std::string>> order;  // (-count, name): most shared first
    std::map<std::string, uint32_t> id_of;
    for (const auto& [b, n] : counts) {
      order.emplace_back(-n, model.images.at(b).name);
      id_of[model.images.at(b).name] = b;
    }
    std::sort(order.begin(), order.end());
    for (size_t k = 0; k < order.size() && static_cast<int>(k) < num_matched; ++k) {
      const uint32_t b = id_of[order[k].second];
      if (seen.insert({std::min(a, b), std::max(a, b)}).second)
        out.emplace_back(model.images.at(a).name, order[k].second);
    }
  }
  return out;
}

void WriteNamePairs(const std::string& path, const NamePairs& pairs) {
  std::string text;
  for (const auto& p : pairs) text += p.first + " " + p.second + "\n";
  WriteFileAtomic(path, text);
}

}  // namespace hddnet
