#include "controllers/feature_matching.h"

#include "util/shard.h"

#include <algorithm>
#include <list>
#include <ostream>
#include <unordered_map>

#include "database/write_lock.h"
#include "util/error.h"
#include "util/timer.h"

namespace hddnet {

void FeatureMatchingOptions::Check() const {
  HDDNET_CHECK(!database_path.empty(), "database_path is empty");
  matching.Check();
  HDDNET_CHECK(min_num_matches >= 0, "HDDNetMatching.min_num_matches must be >= 0, got ",
               min_num_matches);
  HDDNET_CHECK(block_size >= 1, "HDDNetMatching.block_size must be >= 1, got ", block_size);
  HDDNET_CHECK(cache_size >= 2, "HDDNetMatching.cache_size must be >= 2, got ", cache_size);
  Shard::Parse(shard, "--shard");
  if (!skip_geometric_verification) verification.Check();
}

namespace {

// Least-recently-used descriptor cache: a block reads each image's blob once.
class DescriptorCache {
 public:
  DescriptorCache(const Database& db, size_t capacity) : db_(db), capacity_(capacity) {}
  const FeatureDescriptors& Get(image_t id) {
    auto it = map_.find(id);
    if (it != map_.end()) {
      order_.splice(order_.begin(), order_, it->second.second);
      return it->second.first;
    }
    while (map_.size() >= capacity_) {
      map_.erase(order_.back());
      order_.pop_back();
    }
    order_.push_front(id);
    auto& entry = map_[id];
    entry.first = db_.ReadDescriptorsFloat(id);
    entry.second = order_.begin();
    return entry.first;
  }

 private:
  const Database& db_;
  size_t capacity_;
  std::list<image_t> order_;
  std::unordered_map<image_t, std::pair<FeatureDescriptors, std::list<image_t>::iterator>> map_;
};

FeatureMatches Dedup(std::vector<std::pair<uint32_t, uint32_t>> m) {
  std::sort(m.begin(), m.end());
  m.erase(std::unique(m.begin(), m.end()), m.end());
  return m;
}

}  // namespace

FeatureMatchingSummary MatchImagePairs(const FeatureMatchingOptions& options,
                                       const std::vector<ImagePair>& input_pairs,
                                       std::ostream& log, const std::atomic<bool>* stop) {
  options.Check();
  FeatureMatchingSummary s;
  std::vector<ImagePair> pairs =
      DeduplicatePairs(input_pairs, &s.num_self_pairs, &s.num_duplicate_pairs);
  s.num_pairs = static_cast<int>(pairs.size());
  // Held through COLMAP's verification too: it writes this database for us.
  const auto lock = DatabaseWriteLock::Acquire(options.database_path, "matcher",
                                               options.wait_for_lock, log, stop);
  auto db = Database::Open(options.database_path);
  // Before matching, not after it: the verifier is Debian's COLMAP 3.8.
  if (!options.skip_geometric_verification)
    CheckDatabaseForColmap38(options.database_path, "matches_importer");
  if (const Shard shard = Shard::Parse(options.shard, "--shard"); shard.Active()) {
    std::unordered_map<image_t, std::string> shard_names;
    auto name_of = [&](image_t id) -> const std::string& {
      auto it = shard_names.find(id);
      if (it == shard_names.end()) {
        const auto image = db->ReadImage(id);
        HDDNET_CHECK(image, options.database_path, ": no image with id ", id);
        it = shard_names.emplace(id, image->name).first;
      }
      return it->second;
    };
    pairs.erase(std::remove_if(pairs.begin(), pairs.end(),
                               [&](const ImagePair& p) {
                                 return !shard.OwnsPair(name_of(p.first), name_of(p.second));
                               }),
                pairs.end());
    s.num_pairs = static_cast<int>(pairs.size());
  }

  // Check every image before writing anything: HDD-Net descriptors of one dimension.
  std::unordered_map<image_t, std::string> names;
  int dim = -1;
  for (const auto& p : pairs) {
    for (image_t id : {p.first, p.second}) {
      if (names.count(id)) continue;
      const auto image = db->ReadImage(id);
      HDDNET_CHECK(image, options.database_path, ": no image with id ", id);
      const auto record = db->ReadFeatureRecord(id);
      HDDNET_CHECK(record && db->ExistsDescriptors(id), options.database_path, ": image '",
                   image->name, "' has no HDD-Net features (run hddnet_colmap feature_extractor)");
      HDDNET_CHECK(dim < 0 || record->descriptor_dim == dim, options.database_path,
                   ": descriptors of different dimensions (", dim, " and ",
                   record->descriptor_dim, " for '", image->name, "')");
      dim = record->descriptor_dim;
      names[id] = image->name;
    }
  }

  Timer timer;
  DescriptorCache cache(*db, static_cast<size_t>(options.cache_size));
  std::vector<std::pair<std::string, std::string>> name_pairs;
  for (size_t b = 0; b < pairs.size(); b += options.block_size) {
    if (stop && *stop) {
      s.interrupted = true;
      break;
    }
    const size_t e = std::min(pairs.size(), b + options.block_size);
    // Match outside the transaction, write the block in one transaction.
    std::vector<std::pair<size_t, FeatureMatches>> results;
    for (size_t i = b; i < e; ++i) {
      const auto& [a, c] = pairs[i];
      if (db->ExistsMatches(a, c)) {
        ++s.num_already_done;
        continue;
      }
      FeatureMatches m = Dedup(MatchDescriptors(cache.Get(a), cache.Get(c), options.matching));
      if (static_cast<int>(m.size()) < options.min_num_matches) m.clear();
      results.emplace_back(i, std::move(m));
    }
    Database::Transaction transaction(db.get());
    for (const auto& [i, m] : results) {
      db->WriteMatches(pairs[i].first, pairs[i].second, m);
      if (m.empty()) {
        ++s.num_too_few;
      } else {
        ++s.num_matched;
        s.num_matches += static_cast<int64_t>(m.size());
      }
    }
    transaction.Commit();
    log << "Matched pairs " << e << " / " << pairs.size() << " in "
        << FormatDuration(timer.ElapsedSeconds()) << std::endl;  // progress: flushed
  }
  for (const auto& p : pairs) name_pairs.emplace_back(names[p.first], names[p.second]);
  if (s.interrupted || options.skip_geometric_verification || pairs.empty()) return s;

  db.reset();  // COLMAP writes the database now
  log << "Geometric verification by colmap matches_importer (log: "
      << VerificationLogPath(options.database_path, options.verification) << ")" << std::endl;
  VerifyWithColmap(options.database_path, name_pairs, options.verification);
  s.verified = true;
  db = Database::Open(options.database_path);
  for (const auto& p : pairs) {
    const auto g = db->ReadTwoViewGeometry(p.first, p.second);
    if (g && static_cast<int>(g->inlier_matches.size()) >= options.verification.min_num_inliers) {
      ++s.num_inlier_pairs;
      s.num_inlier_matches += static_cast<int64_t>(g->inlier_matches.size());
    }
  }
  return s;
}

namespace {
std::vector<image_t> IdsByName(const std::string& database_path) {
  auto db = Database::Open(database_path);
  std::vector<image_t> ids;
  for (const auto& image : ImagesSortedByName(*db)) ids.push_back(image.image_id);
  return ids;
}
}  // namespace

FeatureMatchingSummary RunExhaustiveMatching(const FeatureMatchingOptions& options,
                                             std::ostream& log, const std::atomic<bool>* stop) {
  options.Check();
  const auto pairs = ExhaustivePairs(IdsByName(options.database_path), options.block_size);
  log << "Exhaustive matching: " << pairs.size() << " pairs\n";
  return MatchImagePairs(options, pairs, log, stop);
}

FeatureMatchingSummary RunListMatching(const FeatureMatchingOptions& options,
                                       const std::string& match_list_path, std::ostream& log,
                                       const std::atomic<bool>* stop) {
  options.Check();
  PairList list;
  {
    auto db = Database::Open(options.database_path);
    list = ReadPairList(match_list_path, *db);
  }
  for (const auto& name : list.missing_names)
    log << "WARNING: " << match_list_path << ": image '" << name << "' is not in the database\n";
  log << "Pair list: " << list.pairs.size() << " pairs (" << list.num_duplicates
      << " duplicates and " << list.num_self << " self pairs dropped)\n";
  FeatureMatchingSummary s = MatchImagePairs(options, list.pairs, log, stop);
  s.missing_names = list.missing_names;
  s.num_duplicate_pairs += list.num_duplicates;
  s.num_self_pairs += list.num_self;
  return s;
}

FeatureMatchingSummary RunSequentialMatching(const FeatureMatchingOptions& options,
                                             const SequentialPairingOptions& sequential,
                                             std::ostream& log, const std::atomic<bool>* stop) {
  options.Check();
  const auto pairs = SequentialPairs(IdsByName(options.database_path), sequential);
  log << "Sequential matching: " << pairs.size() << " pairs\n";
  return MatchImagePairs(options, pairs, log, stop);
}

FeatureMatchingSummary RunRetrievalMatching(const FeatureMatchingOptions& options,
                                            const RetrievalOptions& retrieval, std::ostream& log,
                                            const std::atomic<bool>* stop) {
  options.Check();
  retrieval.Check();
  const std::vector<image_t> ids = IdsByName(options.database_path);
  const Eigen::MatrixXf global = ComputeGlobalDescriptors(options.database_path, ids, retrieval);
  const auto pairs = ids.empty() ? std::vector<ImagePair>()
                                 : RetrievalPairs(ids, global, retrieval.num_neighbors);
  log << "Retrieval matching: " << pairs.size() << " pairs (top " << retrieval.num_neighbors
      << " of " << ids.size() << " images)\n";
  return MatchImagePairs(options, pairs, log, stop);
}

}  // namespace hddnet
