#include "pairing/pairing.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <numeric>
#include <set>
#include <sstream>
#include <unordered_set>

#include "util/error.h"
#include "util/misc.h"

namespace hddnet {

std::vector<ImagePair> DeduplicatePairs(const std::vector<ImagePair>& pairs, int* num_self,
                                        int* num_duplicates) {
  std::unordered_set<pair_t> seen;
  std::vector<ImagePair> out;
  int self = 0, dup = 0;
  for (const auto& p : pairs) {
    if (p.first == p.second) {
      ++self;
      continue;
    }
    if (!seen.insert(ImagePairToPairId(p.first, p.second)).second) {
      ++dup;
      continue;
    }
    out.push_back(p);
  }
  if (num_self) *num_self = self;
  if (num_duplicates) *num_duplicates = dup;
  return out;
}

std::vector<ImageRecord> ImagesSortedByName(const Database& database) {
  std::vector<ImageRecord> images = database.ReadAllImages();
  std::sort(images.begin(), images.end(),
            [](const ImageRecord& a, const ImageRecord& b) { return a.name < b.name; });
  return images;
}

std::vector<ImagePair> ExhaustivePairs(const std::vector<image_t>& ids, int block_size) {
  HDDNET_CHECK(block_size >= 1, "ExhaustiveMatching.block_size must be >= 1, got ", block_size);
  const size_t n = ids.size(), b = static_cast<size_t>(block_size);
  std::vector<ImagePair> pairs;
  pairs.reserve(n * (n - (n > 0)) / 2);
  for (size_t s1 = 0; s1 < n; s1 += b) {
    for (size_t s2 = s1; s2 < n; s2 += b) {
      for (size_t i = s1; i < std::min(n, s1 + b); ++i) {
        for (size_t j = std::max(s2, i + 1); j < std::min(n, s2 + b); ++j) {
          pairs.emplace_back(ids[i], ids[j]);
        }
      }
    }
  }
  return pairs;
}

PairList ReadPairList(const std::string& path, const Database& database) {
  PairList result;
  std::vector<ImagePair> raw;
  std::set<std::string> missing;
  auto lookup = [&](const std::string& name, image_t* id) {
    const auto image = database.ReadImageWithName(name);
    if (!image) {
      if (missing.insert(name).second) result.missing_names.push_back(name);
      return false;
    }
    *id = image->image_id;
    return true;
  };
  ForEachDataLine(path, [&](const std::string& line, int line_no) {
    std::istringstream ls(line);
    std::string a, b;
    ls >> a >> b;
    HDDNET_CHECK(!b.empty(), path, ":", line_no, ": expected two image names, got '", line, "'");
    image_t ia = 0, ib = 0;
    const bool ok_a = lookup(a, &ia);
    const bool ok_b = lookup(b, &ib);
    if (ok_a && ok_b) raw.emplace_back(ia, ib);
  });
  result.pairs = DeduplicatePairs(raw, &result.num_self, &result.num_duplicates);
  return result;
}

void SequentialPairingOptions::Check() const {
  HDDNET_CHECK(overlap >= 1, "SequentialMatching.overlap must be >= 1, got ", overlap);
}

std::vector<ImagePair> SequentialPairs(const std::vector<image_t>& ids,
                                       const SequentialPairingOptions& options) {
  options.Check();
  std::vector<ImagePair> pairs;
  const int n = static_cast<int>(ids.size());
  for (int i = 0; i < n; ++i) {
    for (int k = 1; k <= options.overlap && i + k < n; ++k) pairs.emplace_back(ids[i], ids[i + k]);
    if (options.quadratic_overlap) {
      for (int e = 0; e < 31; ++e) {
        const int64_t k = int64_t(1) << e;
        if (i + k >= n) break;
        if (k > options.overlap) pairs.emplace_back(ids[i], ids[i + k]);
      }
    }
  }
  return DeduplicatePairs(pairs);
}

void RetrievalOptions::Check() const {
  HDDNET_CHECK(num_neighbors >= 1, "RetrievalMatching.num_neighbors must be >= 1, got ", num_neighbors);
  HDDNET_CHECK(num_words >= 1, "RetrievalMatching.num_words must be >= 1, got ", num_words);
  HDDNET_CHECK(num_iterations >= 0, "RetrievalMatching.num_iterations must be >= 0, got ",
               num_iterations);
  HDDNET_CHECK(max_training_descriptors >= 1,
               "RetrievalMatching.max_training_descriptors must be >= 1, got ",
               max_training_descriptors);
}

namespace {
// Index of the nearest row of `centers` (Euclidean): argmax of d.c - |c|^2 / 2, by GEMM.
Eigen::VectorXi Assign(const FeatureDescriptors& d, const FeatureDescriptors& centers) {
  Eigen::MatrixXf score = d * centers.transpose();
  score.rowwise() -= 0.5f * centers.rowwise().squaredNorm().transpose();
  Eigen::VectorXi a(d.rows());
  for (Eigen::Index i = 0; i < d.rows(); ++i) score.row(i).maxCoeff(&a(i));
  return a;
}
void NormalizeRows(FeatureDescriptors* m) {
  for (Eigen::Index i = 0; i < m->rows(); ++i) {
    const float n = m->row(i).norm();
    if (n > 0) m->row(i) /= n;
  }
}
}  // namespace

namespace {
// The codebook's training sample: every stride-th descriptor of the images' concatenation
// (deterministic and spread over images), stride = max(1, total / max_training_descriptors).
// Fed one image at a time, so the images need not all be in memory.
class TrainingSample {
 public:
  TrainingSample(int64_t total, const RetrievalOptions& options)
      : stride_(std::max<int64_t>(1, total / options.max_training_descriptors)) {
    HDDNET_CHECK(total > 0, "retrieval: no descriptors to train the codebook");
  }
  void Add(const FeatureDescriptors& d) {
    if (d.rows() == 0) return;
    HDDNET_CHECK(dim_ < 0 || d.cols() == dim_, "retrieval: descriptor dimensions differ (", dim_,
                 " and ", d.cols(), ")");
    dim_ = d.cols();
    for (Eigen::Index i = 0; i < d.rows(); ++i, ++k_)
      if (k_ % stride_ == 0) values_.insert(values_.end(), d.row(i).data(), d.row(i).data() + dim_);
  }
  FeatureDescriptors Matrix() const {
    return Eigen::Map<const FeatureDescriptors>(values_.data(), values_.size() / dim_, dim_);
  }

 private:
  int64_t stride_, k_ = 0;
  Eigen::Index dim_ = -1;
  std::vector<float> values_;
};

// Plain k-means on the sample: centres are the means of their descriptors, so VLAD
// residuals have zero mean per word (unit-length centres would add a component common to
// every image).
VladCodebook KMeansCodebook(const FeatureDescriptors& sample, const RetrievalOptions& options) {
  const Eigen::Index dim = sample.cols();
  const int words = static_cast<int>(std::min<int64_t>(options.num_words, sample.rows()));
  // Initial centres: evenly spaced samples (the order mixes images).
  VladCodebook cb;
  cb.centers.resize(words, dim);
  for (int w = 0; w < words; ++w) cb.centers.row(w) = sample.row(int64_t(w) * sample.rows() / words);
  for (int it = 0; it < options.num_iterations; ++it) {
    const Eigen::VectorXi a = Assign(sample, cb.centers);
    FeatureDescriptors sums = FeatureDescriptors::Zero(words, dim);
    Eigen::VectorXi counts = Eigen::VectorXi::Zero(words);
    for (Eigen::Index i = 0; i < sample.rows(); ++i) {
      sums.row(a(i)) += sample.row(i);
      ++counts(a(i));
    }
    for (int w = 0; w < words; ++w)
      if (counts(w) > 0) cb.centers.row(w) = sums.row(w) / static_cast<float>(counts(w));
  }
  return cb;
}
}  // namespace

VladCodebook TrainVladCodebook(const std::vector<const FeatureDescriptors*>& descriptors,
                               const RetrievalOptions& options) {
  options.Check();
  int64_t total = 0;
  for (const auto* d : descriptors) total += d->rows();
  TrainingSample sample(total, options);
  for (const auto* d : descriptors) sample.Add(*d);
  return KMeansCodebook(sample.Matrix(), options);
}

Eigen::VectorXf VladDescriptor(const FeatureDescriptors& d, const VladCodebook& cb) {
  const Eigen::Index words = cb.centers.rows(), dim = cb.centers.cols();
  FeatureDescriptors v = FeatureDescriptors::Zero(words, dim);
  if (d.rows() > 0) {
    HDDNET_CHECK(d.cols() == dim, "retrieval: descriptors of dimension ", d.cols(),
                 " for a codebook of dimension ", dim);
    const Eigen::VectorXi a = Assign(d, cb.centers);
    for (Eigen::Index i = 0; i < d.rows(); ++i) v.row(a(i)) += d.row(i) - cb.centers.row(a(i));
  }
  NormalizeRows(&v);  // intra-normalisation: no word dominates
  Eigen::VectorXf out = Eigen::Map<Eigen::VectorXf>(v.data(), v.size());
  out = out.array().sign() * out.array().abs().sqrt();
  const float n = out.norm();
  if (n > 0) out /= n;
  return out;
}

Eigen::MatrixXf ComputeGlobalDescriptors(const std::string& database_path,
                                         const std::vector<image_t>& ids,
                                         const RetrievalOptions& retrieval,
                                         size_t num_codebook_images) {
  retrieval.Check();
  Eigen::MatrixXf global;
  if (ids.empty()) return global;
  auto db = Database::Open(database_path);
  // Two passes over the images, one image in memory at a time (a benchmark's thousands of
  // images at 8000 descriptors would not fit): sample for the codebook, then describe.
  int64_t total = 0;
  const size_t num_codebook = std::min(ids.size(), num_codebook_images);
  for (size_t i = 0; i < ids.size(); ++i) {
    const auto image = db->ReadImage(ids[i]);
    HDDNET_CHECK(image, database_path, ": no image with id ", ids[i]);
    const auto record = db->ReadFeatureRecord(ids[i]);
    HDDNET_CHECK(record && db->ExistsDescriptors(ids[i]), database_path, ": image '",
                 image->name, "' has no HDD-Net features");
    if (i < num_codebook) total += record->num_keypoints;  // = its descriptor rows
  }
  TrainingSample sample(total, retrieval);
  for (size_t i = 0; i < num_codebook; ++i) sample.Add(db->ReadDescriptorsFloat(ids[i]));
  const VladCodebook codebook = KMeansCodebook(sample.Matrix(), retrieval);
  for (size_t i = 0; i < ids.size(); ++i) {
    const Eigen::VectorXf v = VladDescriptor(db->ReadDescriptorsFloat(ids[i]), codebook);
    if (global.size() == 0) global.resize(ids.size(), v.size());
    global.row(i) = v.transpose();
  }
  return global;
}

std::vector<ImagePair> RetrievalPairs(const std::vector<image_t>& ids, const Eigen::MatrixXf& global,
                                      int num_neighbors) {
  return RetrievalPairs(ids, global, ids, global, num_neighbors);
}

std::vector<ImagePair> RetrievalPairs(const std::vector<image_t>& query_ids,
                                      const Eigen::MatrixXf& query_global,
                                      const std::vector<image_t>& database_ids,
                                      const Eigen::MatrixXf& database_global, int num_neighbors) {
  HDDNET_CHECK(static_cast<Eigen::Index>(query_ids.size()) == query_global.rows() &&
                   static_cast<Eigen::Index>(database_ids.size()) == database_global.rows(),
               "retrieval: ", query_ids.size(), " and ", database_ids.size(), " images but ",
               query_global.rows(), " and ", database_global.rows(), " global descriptors");
  HDDNET_CHECK(num_neighbors >= 1, "RetrievalMatching.num_neighbors must be >= 1");
  std::vector<ImagePair> pairs;
  if (query_ids.empty() || database_ids.empty()) return pairs;
  const Eigen::MatrixXf sim = query_global * database_global.transpose();
  const int n = static_cast<int>(database_ids.size());
  for (int i = 0; i < static_cast<int>(query_ids.size()); ++i) {
    std::vector<int> order;
    for (int j = 0; j < n; ++j)
      if (database_ids[j] != query_ids[i]) order.push_back(j);
    const size_t k = std::min<size_t>(num_neighbors, order.size());
    std::partial_sort(order.begin(), order.begin() + k, order.end(), [&](int a, int b) {
      return sim(i, a) > sim(i, b) || (sim(i, a) == sim(i, b) && a < b);
    });
    for (size_t r = 0; r < k; ++r) pairs.emplace_back(query_ids[i], database_ids[order[r]]);
  }
  return DeduplicatePairs(pairs);
}

}  // namespace hddnet
