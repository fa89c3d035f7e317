#include "evaluation/homography_eval.h"

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <numeric>
#include <ostream>
#include <unordered_map>

#include "evaluation/methods.h"
#include "util/error.h"
#include "util/timer.h"

namespace hddnet {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Applies H; false when the point maps to (or behind) the line at infinity.
bool Project(const Eigen::Matrix3d& H, const Eigen::Vector2d& p, Eigen::Vector2d* q) {
  const Eigen::Vector3d h = H * p.homogeneous();
  if (!(h.z() > 1e-12 * std::max(1.0, h.head<2>().cwiseAbs().maxCoeff()))) return false;
  *q = h.hnormalized();
  return std::isfinite(q->x()) && std::isfinite(q->y());
}

// Inside the image area in OpenCV coordinates: pixel centres 0..w-1, edges at -0.5, w-0.5.
bool InsideImage(const Eigen::Vector2d& p, int width, int height) {
  return p.x() >= -0.5 && p.y() >= -0.5 && p.x() < width - 0.5 && p.y() < height - 0.5;
}

// One-to-one pairs within `threshold` between a (points of image 1 projected into
// image 2) and b (points of image 2), greedily by increasing distance; ties by
// index, so the count is deterministic.
int CountRepeated(const std::vector<Eigen::Vector2d>& a, const std::vector<Eigen::Vector2d>& b,
                  double threshold) {
  if (a.empty() || b.empty()) return 0;
  // Grid of cell side `threshold`: neighbours are in the 3x3 cells around a point.
  const double cell = std::max(threshold, 1e-9);
  auto key = [cell](const Eigen::Vector2d& p) {
    const int64_t cx = static_cast<int64_t>(std::floor(p.x() / cell));
    const int64_t cy = static_cast<int64_t>(std::floor(p.y() / cell));
    return std::make_pair(cx, cy);
  };
  std::map<std::pair<int64_t, int64_t>, std::vector<int>> grid;
  for (int j = 0; j < static_cast<int>(b.size()); ++j) grid[key(b[j])].push_back(j);

  struct Candidate {
    double dist;
    int i, j;
  };
  std::vector<Candidate> candidates;
  for (int i = 0; i < static_cast<int>(a.size()); ++i) {
    const auto [cx, cy] = key(a[i]);
    for (int64_t dx = -1; dx <= 1; ++dx) {
      for (int64_t dy = -1; dy <= 1; ++dy) {
        const auto it = grid.find({cx + dx, cy + dy});
        if (it == grid.end()) continue;
        for (int j : it->second) {
          const double d = (a[i] - b[j]).norm();
          if (d <= threshold) candidates.push_back({d, i, j});
        }
      }
    }
  }
  std::sort(candidates.begin(), candidates.end(), [](const Candidate& x, const Candidate& y) {
    if (x.dist != y.dist) return x.dist < y.dist;
    if (x.i != y.i) return x.i < y.i;
    return x.j < y.j;
  });
  std::vector<char> used_a(a.size(), 0), used_b(b.size(), 0);
  int count = 0;
  for (const Candidate& c : candidates) {
    if (used_a[c.i] || used_b[c.j]) continue;
    used_a[c.i] = used_b[c.j] = 1;
    ++count;
  }
  return count;
}

FeatureDescriptors SelectRows(const FeatureDescriptors& d, const std::vector<int>& rows) {
  FeatureDescriptors out(static_cast<Eigen::Index>(rows.size()), d.cols());
  for (size_t r = 0; r < rows.size(); ++r) out.row(r) = d.row(rows[r]);
  return out;
}

void CheckFeatures(const ImageFeatures& f, const char* which) {
  HDDNET_CHECK(f.width > 0 && f.height > 0, "EvaluatePair: ", which, " has no image size (",
               f.width, "x", f.height, ")");
  HDDNET_CHECK(static_cast<size_t>(f.descriptors.rows()) == f.keypoints.size(),
               "EvaluatePair: ", which, " has ", f.keypoints.size(), " keypoints but ",
               f.descriptors.rows(), " descriptors");
}

}  // namespace

MatchingOptions HomographyEvalOptions::MutualNearestNeighbours() {
  MatchingOptions m;
  m.cross_check = true;
  m.max_ratio = 1.0;
  m.max_distance = -1;
  return m;
}

void HomographyEvalOptions::Check() const {
  HDDNET_CHECK(!thresholds.empty(), "HomographyEvalOptions.thresholds is empty");
  for (size_t i = 0; i < thresholds.size(); ++i) {
    HDDNET_CHECK(std::isfinite(thresholds[i]) && thresholds[i] > 0,
                 "HomographyEvalOptions.thresholds must be positive, got ", thresholds[i]);
    HDDNET_CHECK(i == 0 || thresholds[i] > thresholds[i - 1],
                 "HomographyEvalOptions.thresholds must be increasing");
  }
  HDDNET_CHECK(std::isfinite(repeatability_threshold) && repeatability_threshold > 0,
               "HomographyEvalOptions.repeatability_threshold must be positive, got ",
               repeatability_threshold);
  matching.Check();
}

Eigen::Vector2d ColmapToOpenCv(const FeatureKeypoint& keypoint) {
  return Eigen::Vector2d(static_cast<double>(keypoint.x) - kColmapPixelOffset,
                         static_cast<double>(keypoint.y) - kColmapPixelOffset);
}

std::vector<int> SelectTopKeypoints(const FeatureKeypoints& keypoints, int budget) {
  std::vector<int> order(keypoints.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return keypoints[a].score > keypoints[b].score;
  });
  if (budget >= 0 && order.size() > static_cast<size_t>(budget)) order.resize(budget);
  return order;
}

const GroupMetrics* HomographyEvalSummary::FindGroup(const std::string& group) const {
  for (const auto& g : groups) {
    if (g.group == group) return &g;
  }
  return nullptr;
}

int HomographyEvalSummary::ThresholdIndex(double threshold) const {
  for (size_t i = 0; i < thresholds.size(); ++i) {
    if (std::abs(thresholds[i] - threshold) < 1e-9) return static_cast<int>(i);
  }
  return -1;
}

PairMetrics EvaluatePair(const Eigen::Matrix3d& H_1_2, const ImageFeatures& image1,
                         const ImageFeatures& image2, int budget,
                         const HomographyEvalOptions& options) {
  options.Check();
  HDDNET_CHECK(budget >= 1, "EvaluatePair: the keypoint budget must be >= 1, got ", budget);
  CheckFeatures(image1, "image 1");
  CheckFeatures(image2, "image 2");
  HDDNET_CHECK(H_1_2.allFinite() && std::abs(H_1_2.determinant()) > 0,
               "EvaluatePair: the homography is singular or not finite");
  const Eigen::Matrix3d H_2_1 = H_1_2.inverse();

  PairMetrics m;
  m.budget = budget;
  m.num_returned1 = static_cast<int>(image1.keypoints.size());
  m.num_returned2 = static_cast<int>(image2.keypoints.size());
  const std::vector<int> top1 = SelectTopKeypoints(image1.keypoints, budget);
  const std::vector<int> top2 = SelectTopKeypoints(image2.keypoints, budget);
  m.num_keypoints1 = static_cast<int>(top1.size());
  m.num_keypoints2 = static_cast<int>(top2.size());

  // Geometry in OpenCV coordinates.
  std::vector<Eigen::Vector2d> p1(top1.size()), p2(top2.size()), p1_in_2(top1.size());
  std::vector<char> p1_valid(top1.size(), 0);
  for (size_t i = 0; i < top1.size(); ++i) {
    p1[i] = ColmapToOpenCv(image1.keypoints[top1[i]]);
    p1_valid[i] = Project(H_1_2, p1[i], &p1_in_2[i]);
  }
  for (size_t j = 0; j < top2.size(); ++j) p2[j] = ColmapToOpenCv(image2.keypoints[top2[j]]);

  // Matching accuracy.
  const auto matches =
      MatchDescriptors(SelectRows(image1.descriptors, top1), SelectRows(image2.descriptors, top2),
                       options.matching);
  const size_t num_thresholds = options.thresholds.size();
  m.num_matches = static_cast<int>(matches.size());
  m.num_correct.assign(num_thresholds, 0);
  for (const auto& [i, j] : matches) {
    const double d = p1_valid[i] ? (p1_in_2[i] - p2[j]).norm() : kInf;
    for (size_t t = 0; t < num_thresholds; ++t) {
      if (d <= options.thresholds[t]) ++m.num_correct[t];
    }
  }
  m.mma.resize(num_thresholds);
  m.paper_mma.resize(num_thresholds);
  for (size_t t = 0; t < num_thresholds; ++t) {
    m.mma[t] = m.num_matches > 0 ? static_cast<double>(m.num_correct[t]) / m.num_matches : 0.0;
    m.paper_mma[t] = static_cast<double>(m.num_correct[t]) / budget;
  }

  // Repeatability over the common region, seen from both images.
  std::vector<Eigen::Vector2d> common1, common2;
  for (size_t i = 0; i < top1.size(); ++i) {
    if (p1_valid[i] && InsideImage(p1_in_2[i], image2.width, image2.height))
      common1.push_back(p1_in_2[i]);
  }
  for (size_t j = 0; j < top2.size(); ++j) {
    Eigen::Vector2d back;
    if (Project(H_2_1, p2[j], &back) && InsideImage(back, image1.width, image1.height))
      common2.push_back(p2[j]);
  }
  m.num_common1 = static_cast<int>(common1.size());
  m.num_common2 = static_cast<int>(common2.size());
  m.num_repeated = CountRepeated(common1, common2, options.repeatability_threshold);
  const int denominator = std::min(m.num_common1, m.num_common2);
  m.repeatability = denominator > 0 ? static_cast<double>(m.num_repeated) / denominator : 0.0;
  return m;
}

std::vector<GroupMetrics> AggregateByGroup(const std::vector<PairMetrics>& pairs,
                                           int num_thresholds) {
  std::vector<std::string> names;
  for (const auto& p : pairs) {
    HDDNET_CHECK(p.group != "overall",
                 "AggregateByGroup: 'overall' is reserved for the aggregate of all groups");
    HDDNET_CHECK(static_cast<int>(p.mma.size()) == num_thresholds &&
                     static_cast<int>(p.paper_mma.size()) == num_thresholds &&
                     static_cast<int>(p.num_correct.size()) == num_thresholds,
                 "AggregateByGroup: pair ", p.sequence, " (", p.image1, ",", p.image2, ") has ",
                 p.mma.size(), " thresholds, expected ", num_thresholds);
    if (std::find(names.begin(), names.end(), p.group) == names.end()) names.push_back(p.group);
  }
  std::sort(names.begin(), names.end(), [](const std::string& a, const std::string& b) {
    const int ra = SequenceGroupRank(a), rb = SequenceGroupRank(b);
    return ra != rb ? ra < rb : a < b;
  });
  names.push_back("overall");

  std::vector<GroupMetrics> groups;
  for (const std::string& name : names) {
    GroupMetrics g;
    g.group = name;
    g.mma.assign(num_thresholds, 0);
    g.paper_mma.assign(num_thresholds, 0);
    g.num_correct.assign(num_thresholds, 0);
    for (const auto& p : pairs) {
      if (name != "overall" && p.group != name) continue;
      ++g.num_pairs;
      for (int t = 0; t < num_thresholds; ++t) {
        g.mma[t] += p.mma[t];
        g.paper_mma[t] += p.paper_mma[t];
        g.num_correct[t] += p.num_correct[t];
      }
      g.repeatability += p.repeatability;
      g.num_matches += p.num_matches;
      g.num_keypoints += 0.5 * (p.num_keypoints1 + p.num_keypoints2);
      g.num_returned += 0.5 * (p.num_returned1 + p.num_returned2);
    }
    if (g.num_pairs > 0) {
      const double n = g.num_pairs;
      for (int t = 0; t < num_thresholds; ++t) {
        g.mma[t] /= n;
        g.paper_mma[t] /= n;
        g.num_correct[t] /= n;
      }
      g.repeatability /= n;
      g.num_matches /= n;
      g.num_keypoints /= n;
      g.num_returned /= n;
    }
    groups.push_back(std::move(g));
  }
  return groups;
}

HomographyEvalSummary EvaluateHomographyPairs(const std::vector<FeaturesPair>& pairs, int budget,
                                              const HomographyEvalOptions& options) {
  options.Check();
  HomographyEvalSummary summary;
  summary.budget = budget;
  summary.thresholds = options.thresholds;
  for (const FeaturesPair& pair : pairs) {
    PairMetrics m = EvaluatePair(pair.H_1_2, pair.features1, pair.features2, budget, options);
    m.sequence = pair.sequence;
    m.group = pair.group;
    m.image1 = pair.image1;
    m.image2 = pair.image2;
    summary.pairs.push_back(std::move(m));
  }
  summary.groups =
      AggregateByGroup(summary.pairs, static_cast<int>(options.thresholds.size()));
  return summary;
}

HomographyEvalResult EvaluateDataset(const std::string& dataset_dir,
                                     const std::vector<LocalFeatureMethod*>& methods,
                                     const std::vector<int>& budgets,
                                     const DatasetEvalOptions& options) {
  options.eval.Check();
  HDDNET_CHECK(!methods.empty(), "EvaluateDataset: no methods given");
  HDDNET_CHECK(!budgets.empty(), "EvaluateDataset: no keypoint budgets given");
  for (int b : budgets) HDDNET_CHECK(b >= 1, "EvaluateDataset: keypoint budget ", b, " is not >= 1");

  HomographyEvalResult result;
  result.dataset_dir = dataset_dir;
  result.options = options;
  result.options.progress = nullptr;
  {
    HomographyDataset dataset = ReadHomographyDataset(dataset_dir, options.dataset);
    result.sequences = std::move(dataset.sequences);
    result.skipped = std::move(dataset.skipped);
  }
  HDDNET_CHECK(!result.sequences.empty(), "dataset '", dataset_dir,
               "': every sequence was skipped by the image-size rule");
  std::ostream* log = options.progress;
  if (log) {
    *log << "Dataset " << dataset_dir << ": " << result.sequences.size() << " sequences";
    if (!result.skipped.empty()) *log << ", " << result.skipped.size() << " skipped";
    *log << std::endl;
    for (const auto& s : result.skipped) *log << "  skipped " << s.name << ": " << s.reason << std::endl;
  }

  const int t3 = [&] {
    for (size_t i = 0; i < options.eval.thresholds.size(); ++i)
      if (std::abs(options.eval.thresholds[i] - 3.0) < 1e-9) return static_cast<int>(i);
    return static_cast<int>(options.eval.thresholds.size()) - 1;
  }();

  for (LocalFeatureMethod* method : methods) {
    HDDNET_CHECK(method != nullptr, "EvaluateDataset: null method");
    for (int budget : budgets) {
      MethodRun run;
      run.method = method->name();
      run.description = method->description();
      run.budget = budget;
      run.summary.budget = budget;
      run.summary.thresholds = options.eval.thresholds;
      Timer run_timer;
      for (size_t s = 0; s < result.sequences.size(); ++s) {
        const HomographySequence& seq = result.sequences[s];
        Timer timer;
        std::vector<FeatureKeypoints> keypoints;
        std::vector<FeatureDescriptors> descriptors;
        method->ExtractBatch(seq.image_paths, budget, &keypoints, &descriptors);
        HDDNET_CHECK(keypoints.size() == seq.image_paths.size() &&
                         descriptors.size() == seq.image_paths.size(),
                     "method ", run.method, " returned features for ", keypoints.size(), " of ",
                     seq.image_paths.size(), " images of ", seq.dir);
        std::vector<ImageFeatures> features(seq.image_paths.size());
        for (size_t k = 0; k < features.size(); ++k) {
          features[k].width = seq.widths[k];
          features[k].height = seq.heights[k];
          features[k].keypoints = std::move(keypoints[k]);
          features[k].descriptors = std::move(descriptors[k]);
          HDDNET_CHECK(static_cast<size_t>(features[k].descriptors.rows()) ==
                           features[k].keypoints.size(),
                       "method ", run.method, " returned ", features[k].keypoints.size(),
                       " keypoints but ", features[k].descriptors.rows(), " descriptors for '",
                       seq.image_paths[k], "'");
        }
        double mma3 = 0, matches = 0, returned = 0;
        for (int k = 2; k <= seq.num_images(); ++k) {
          PairMetrics m = EvaluatePair(seq.homographies[k - 1], features[0], features[k - 1],
                                       budget, options.eval);
          m.sequence = seq.name;
          m.group = seq.group;
          m.image1 = 1;
          m.image2 = k;
          mma3 += m.mma[t3];
          matches += m.num_matches;
          returned += m.num_returned2;
          run.summary.pairs.push_back(std::move(m));
        }
        if (log) {
          const int n = seq.num_images() - 1;
          char line[256];
          std::snprintf(line, sizeof(line),
                        "%s@%d [%zu/%zu] %s: %d keypoints returned for image 1, %.0f for the "
                        "others (mean); per pair %.0f matches, MMA@%gpx %.3f (%s)",
                        run.method.c_str(), budget, s + 1, result.sequences.size(),
                        seq.name.c_str(), static_cast<int>(features[0].keypoints.size()),
                        returned / n, matches / n, options.eval.thresholds[t3], mma3 / n,
                        FormatDuration(timer.ElapsedSeconds()).c_str());
          *log << line << std::endl;
        }
      }
      run.summary.groups = AggregateByGroup(run.summary.pairs,
                                            static_cast<int>(options.eval.thresholds.size()));
      if (log) {
        const GroupMetrics& o = run.summary.overall();
        char line[256];
        std::snprintf(line, sizeof(line),
                      "%s@%d overall: MMA@%gpx %.3f, repeatability %.3f, %.1f matches (%s)",
                      run.method.c_str(), budget, options.eval.thresholds[t3], o.mma[t3],
                      o.repeatability, o.num_matches,
                      FormatDuration(run_timer.ElapsedSeconds()).c_str());
        *log << line << std::endl;
      }
      result.runs.push_back(std::move(run));
    }
  }
  return result;
}

}  // namespace hddnet
