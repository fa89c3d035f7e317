#include "features/extractor.h"

#include <algorithm>
#include <cmath>
#include <iostream>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "features/keypoint_selection.h"
#include "nets/autocast.h"
#include "nets/hddnet.h"
#include "nets/model_file.h"
#include "util/cpu_isa.h"
#include "util/allocator.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {

namespace {

// One level of the extraction pyramid.
struct Level {
  cv::Mat image;       // CV_32FC1, cropped to multiples of 4
  double sx = 1, sy = 1;  // original-image pixels per level pixel
  bool is_base = false;   // the (possibly downscaled) input image itself
};

// A level peak's centre in original-image pixels, COLMAP's convention: pixel (u, v) of a
// level covers [u, u+1) x sx original pixels, so its centre is (u + 0.5) * sx.
cv::Point2d OriginalPosition(const Level& level, const ScorePeak& p) {
  return {(p.x + p.dx + 0.5) * level.sx, (p.y + p.dy + 0.5) * level.sy};
}

torch::Tensor ToTensor(const cv::Mat& m) {
  return torch::from_blob(const_cast<float*>(m.ptr<float>()), {1, 1, m.rows, m.cols},
                          torch::kFloat32)
      .clone();
}

class HDDNetFeatureExtractor : public FeatureExtractor {
 public:
  explicit HDDNetFeatureExtractor(const HDDNetExtractionOptions& options) : options_(options) {
    options_.Check();
    HDDNET_CHECK(!options_.use_gpu || torch::cuda::is_available(),
                 "--HDDNetExtraction.use_gpu 1: this build's LibTorch has no CUDA device");
    ConfigureAllocatorForLargeTensors();
    std::string path = options_.model_path;
    if (path.empty()) {
      path = FindDefaultModelFile(nets::kDefaultModelFileName);
      HDDNET_CHECK(!path.empty(), "no model file given and no default model '",
                   nets::kDefaultModelFileName, "' found in '", HDDNET_BUILD_MODEL_DIR, "' or '",
                   HDDNET_INSTALL_MODEL_DIR,
                   "': pass --HDDNetExtraction.model_path (models are made by hddnet_train)");
    }
    model_ = nets::LoadModelFile(path, &info_);
    HDDNET_CHECK(info_.IsTrained() || options_.allow_untrained_model, "model file '", path,
                 "' holds random (untrained) weights for: ", info_.UntrainedParts(),
                 "; its features are meaningless. Pass "
                 "--HDDNetExtraction.allow_untrained_model 1 only for smoke tests");
    if (!info_.IsTrained()) {
      std::cerr << "WARNING: model '" << path << "' is UNTRAINED (random weights) for: "
                << info_.UntrainedParts() << "; features are not meaningful\n";
    }
    bf16_ = options_.ResolvedPrecision() == "bf16";
    // A capped oneDNN has no bf16 convolution: every image would fail later, one by one.
    HDDNET_CHECK(!bf16_ || options_.use_gpu || OneDnnCapAllowsBf16(OneDnnIsaCap()),
                 "--HDDNetExtraction.precision bf16: oneDNN is capped at '", OneDnnIsaCap(),
                 "' (ONEDNN_MAX_CPU_ISA / DNNL_MAX_CPU_ISA, or HDDNET_MAX_ISA), which has no bf16 "
                 "convolutions; use --HDDNetExtraction.precision auto or fp32");
    model_->eval();
    model_->descriptor->set_strip_pixels(options_.strip_pixels);
    nets::FoldBatchNorm(model_);
    if (options_.ResolvedDescriptorInt8()) {
      HDDNET_CHECK(nets::QuantizedConvChain::Available(),
                   "--HDDNetExtraction.descriptor_int8 ", options_.descriptor_int8,
                   " (int8 here): this LibTorch has no oneDNN quantized engine; use 0");
      model_->descriptor->EnableInt8(options_.int8_clip);
    }
    if (options_.use_gpu) {
      device_ = torch::Device(torch::kCUDA);
      model_->to(device_);
    }
    const int threads = ResolveNumThreads(options_.num_threads);
    torch::set_num_threads(threads);
  }

  void Extract(const cv::Mat& gray, const cv::Mat& mask, FeatureKeypoints* keypoints,
               FeatureDescriptors* descriptors) override {
    std::vector<FeatureKeypoints> k;
    std::vector<FeatureDescriptors> d;
    ExtractBudgets(gray, mask, {options_.max_num_features}, &k, &d);
    *keypoints = std::move(k[0]);
    *descriptors = std::move(d[0]);
  }

  void ExtractBudgets(const cv::Mat& gray, const cv::Mat& mask, const std::vector<int>& budgets,
                      std::vector<FeatureKeypoints>* keypoints,
                      std::vector<FeatureDescriptors>* descriptors) override {
    HDDNET_CHECK(!gray.empty() && gray.type() == CV_32FC1,
                 "Extract: expected a non-empty CV_32FC1 image");
    HDDNET_CHECK(mask.empty() || (mask.type() == CV_8UC1 && mask.size() == gray.size()),
                 "Extract: the mask must be CV_8UC1 of the image's size");
    HDDNET_CHECK(!budgets.empty(), "ExtractBudgets: no budgets given");
    for (int b : budgets) HDDNET_CHECK(b >= 1, "ExtractBudgets: budget ", b, " is not >= 1");
    // A constant image (black frame, lens cap, blank scan) has nothing to detect, but
    // the networks' padding still gives its borders a response: ~500 keypoints with
    // identical descriptors that would all match each other.
    double lowest = 0, highest = 0;
    cv::minMaxLoc(gray, &lowest, &highest);
    if (!(highest > lowest)) {
      keypoints->assign(budgets.size(), FeatureKeypoints());
      descriptors->assign(budgets.size(), FeatureDescriptors(0, descriptor_dim()));
      return;
    }
    torch::InferenceMode inference;
    nets::CpuAutocast autocast(bf16_);
    // Named scopes: what bench/extraction_profile.cc reports per stage (free when no
    // profiler runs).
    std::vector<Level> levels;
    {
      RECORD_USER_SCOPE("hddnet::extract.pyramid");
      levels = BuildPyramid(gray);
    }
    std::vector<double> areas;
    for (const auto& l : levels) areas.push_back(static_cast<double>(l.image.total()));

    const size_t base = BaseIndex(levels);
    // The content inside dark edge bands, in original pixels (empty rect: no bands).
    cv::Rect2d content;
    if (options_.frame_border) content = FrameContent(levels[base]);
    const cv::Mat& input = levels[base].image;
    const int nms_size = options_.EffectiveNmsSize(std::max(input.cols, input.rows));
    std::vector<std::vector<ScorePeak>> peaks(levels.size());
    std::vector<torch::Tensor> inputs(levels.size());
    for (size_t l = 0; l < levels.size(); ++l) {
      inputs[l] = ToTensor(levels[l].image).to(device_);
      torch::Tensor score;
      {
        RECORD_USER_SCOPE("hddnet::extract.detector");
        score = model_->detector->forward(inputs[l]).to(torch::kCPU, torch::kFloat32).contiguous();
      }
      RECORD_USER_SCOPE("hddnet::extract.peaks");
      cv::Mat smap(levels[l].image.rows, levels[l].image.cols, CV_32FC1, score.data_ptr<float>());
      peaks[l] = FindLocalMaxima(smap, nms_size, options_.border_size);
      if (!content.empty()) KeepInsideFrame(levels[l], content, options_.border_size, &peaks[l]);
      if (peak_filter_.Any()) {
        const double sigma =
            peak_filter_.min_contrast_noise_ratio > 0 ? EstimateNoiseSigma(levels[l].image) : 0;
        FilterPeaks(levels[l].image, smap, sigma, peak_filter_, &peaks[l]);
      }
      // Refined first, so the mask sees the position the keypoint gets.
      if (options_.subpixel_refinement && options_.subpixel_method == "soft_argmax")
        RefinePeaksSoftArgmax(smap, options_.subpixel_window, &peaks[l]);
      else if (options_.subpixel_refinement)
        RefinePeaks(smap, &peaks[l]);
      if (!mask.empty()) FilterMasked(levels[l], mask, &peaks[l]);
    }
    if (options_.min_score_ratio > 0) DropWeakPeaks(options_.min_score_ratio, &peaks);
    // Each budget's selection (quotas depend on the budget), as peak indices per level.
    // Positions in the base level's pixels (the network input's), where the radius is set.
    std::vector<std::vector<cv::Point2f>> positions(levels.size());
    for (size_t l = 0; l < levels.size(); ++l)
      for (const ScorePeak& p : peaks[l]) {
        const cv::Point2d o = OriginalPosition(levels[l], p);
        positions[l].emplace_back(static_cast<float>(o.x / levels[base].sx),
                                  static_cast<float>(o.y / levels[base].sy));
      }
    std::vector<std::vector<std::vector<int>>> takes;
    std::vector<int> take_max(levels.size(), 0);
    for (int b : budgets) {
      takes.push_back(SelectPerLevel(
          positions, PointsPerLevel(b, areas, options_.level_quota_exponent),
          options_.cross_level_radius));
      for (size_t l = 0; l < levels.size(); ++l)
        if (!takes.back()[l].empty()) take_max[l] = std::max(take_max[l], takes.back()[l].back() + 1);
    }

    // Describe the first take_max[l] peaks of each level once; every budget's
    // selection lies within them (peaks come sorted by score).
    std::vector<torch::Tensor> level_desc(levels.size());
    torch::Tensor base_dense;
    for (size_t l = 0; l < levels.size(); ++l) {
      if (take_max[l] == 0) continue;  // the descriptor is only run where points are kept
      // Sampled on the keypoint's own level (release), or on the base level's map.
      const size_t dl = options_.describe_each_level ? l : base;
      const double rx = levels[l].sx / levels[dl].sx, ry = levels[l].sy / levels[dl].sy;
      auto pts = torch::empty({1, take_max[l], 2});
      auto acc = pts.accessor<float, 3>();
      for (int i = 0; i < take_max[l]; ++i) {
        acc[0][i][0] = static_cast<float>((peaks[l][i].x + peaks[l][i].dx + 0.5) * rx - 0.5);
        acc[0][i][1] = static_cast<float>((peaks[l][i].y + peaks[l][i].dy + 0.5) * ry - 0.5);
      }
      RECORD_USER_SCOPE("hddnet::extract.descriptor");
      torch::Tensor dense;
      if (dl != base) {
        dense = model_->descriptor->forward(inputs[l]);
      } else {
        if (!base_dense.defined()) base_dense = model_->descriptor->forward(inputs[base]);
        dense = base_dense;
      }
      // Sampled and normalised in float (bf16 maps included); a scope of its own inside
      // the descriptor's.
      {
        RECORD_USER_SCOPE("hddnet::extract.sampling");
        level_desc[l] = nets::SampleDescriptors(dense.to(torch::kFloat32), pts.to(device_))[0]
                            .to(torch::kCPU)
                            .contiguous();
      }
    }

    RECORD_USER_SCOPE("hddnet::extract.selection");

    keypoints->assign(budgets.size(), {});
    descriptors->assign(budgets.size(), {});
    const int dim = descriptor_dim();
    for (size_t bi = 0; bi < budgets.size(); ++bi) {
      struct Candidate {
        FeatureKeypoint kp;
        size_t level, row;
      };
      std::vector<Candidate> all;
      for (size_t l = 0; l < levels.size(); ++l) {
        for (int i : takes[bi][l]) {
          const auto& p = peaks[l][i];
          FeatureKeypoint kp;
          const cv::Point2d o = OriginalPosition(levels[l], p);
          kp.x = static_cast<float>(o.x);
          kp.y = static_cast<float>(o.y);
          kp.scale = static_cast<float>(std::sqrt(levels[l].sx * levels[l].sy));
          kp.score = p.score;
          kp.level = static_cast<int>(l);
          all.push_back({kp, l, static_cast<size_t>(i)});
        }
      }
      std::stable_sort(all.begin(), all.end(), [](const Candidate& a, const Candidate& b) {
        return a.kp.score > b.kp.score;
      });
      if (all.size() > static_cast<size_t>(budgets[bi])) all.resize(budgets[bi]);
      FeatureKeypoints& kps = (*keypoints)[bi];
      FeatureDescriptors& desc = (*descriptors)[bi];
      kps.reserve(all.size());
      desc.resize(static_cast<Eigen::Index>(all.size()), dim);
      for (size_t i = 0; i < all.size(); ++i) {
        kps.push_back(all[i].kp);
        const float* src = level_desc[all[i].level].data_ptr<float>() + all[i].row * dim;
        std::copy(src, src + dim, desc.row(static_cast<Eigen::Index>(i)).data());
      }
    }
  }

  const nets::ModelFileInfo& model_info() const override { return info_; }
  std::string descriptor_type() const override {
    return "hddnet-" + nets::DescriptorVariantName(info_.config.descriptor.variant) + "-" +
           std::to_string(descriptor_dim());
  }
  int descriptor_dim() const override { return info_.config.descriptor.dim; }

 private:
  // The release's pyramid: the (possibly downscaled) image, EffectiveLevelsUp levels
  // upsampled by the factor (bilinear, no smoothing) and num_levels_down levels each
  // smoothed (sigma = 2 * factor / 6, as skimage's pyramid_reduce) and reduced from the
  // previous one. Every level is divided by the image maximum and cropped to a multiple
  // of 4 (bottom/right), which the descriptor's 1/4 map needs.
  std::vector<Level> BuildPyramid(const cv::Mat& gray) const {
    const double ow = gray.cols, oh = gray.rows;
    cv::Mat base = gray;
    const int longer = std::max(gray.cols, gray.rows);
    if (longer > options_.max_image_size) {
      const double s = static_cast<double>(options_.max_image_size) / longer;
      cv::resize(gray, base,
                 cv::Size(std::max(1, static_cast<int>(std::lround(gray.cols * s))),
                          std::max(1, static_cast<int>(std::lround(gray.rows * s)))),
                 0, 0, cv::INTER_AREA);
    }
    double max_val = 0;
    cv::minMaxLoc(base, nullptr, &max_val);
    if (max_val > 0) base = base / max_val;

    std::vector<cv::Mat> images;  // finest first
    const double f = options_.pyramid_factor;
    if (!options_.single_scale) {
      for (int k = options_.EffectiveLevelsUp(std::max(base.cols, base.rows)); k >= 1; --k) {
        cv::Mat up;
        const double s = std::pow(f, k);
        cv::resize(base, up,
                   cv::Size(static_cast<int>(std::lround(base.cols * s)),
                            static_cast<int>(std::lround(base.rows * s))),
                   0, 0, cv::INTER_LINEAR);
        images.push_back(up);
      }
    }
    const size_t base_index = images.size();
    images.push_back(base);
    if (!options_.single_scale) {
      cv::Mat prev = base;
      for (int k = 1; k <= options_.num_levels_down; ++k) {
        cv::Mat blurred, down;
        const double sigma = 2.0 * f / 6.0;
        cv::GaussianBlur(prev, blurred, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT);
        cv::resize(blurred, down,
                   cv::Size(static_cast<int>(std::ceil(prev.cols / f)),
                            static_cast<int>(std::ceil(prev.rows / f))),
                   0, 0, cv::INTER_LINEAR);
        images.push_back(down);
        prev = down;
      }
    }
    // A level must fit the NMS window inside its border, and the networks' windows.
    const int min_side = std::max(2 * options_.border_size + options_.nms_size, 32);
    std::vector<Level> levels;
    for (size_t i = 0; i < images.size(); ++i) {
      const cv::Mat& img = images[i];
      const int w = img.cols / 4 * 4, h = img.rows / 4 * 4;
      if (std::min(w, h) < min_side) continue;
      Level l;
      l.is_base = i == base_index;
      l.sx = ow / img.cols;
      l.sy = oh / img.rows;
      l.image = img(cv::Rect(0, 0, w, h)).clone();
      levels.push_back(std::move(l));
    }
    HDDNET_CHECK(!levels.empty() && images[base_index].cols / 4 * 4 >= min_side &&
                     images[base_index].rows / 4 * 4 >= min_side,
                 "image of ", gray.cols, "x", gray.rows,
                 " is too small for extraction (needs at least ", min_side, " pixels per side)");
    return levels;
  }

  static size_t BaseIndex(const std::vector<Level>& levels) {
    size_t base = 0;
    while (!levels[base].is_base) ++base;
    return base;
  }

  // The base level's content rectangle in original pixels, or an empty one when the image
  // has no dark edge bands (then the level borders alone apply). The level is divided by
  // its maximum, so its brightest pixel is never dark and the content never empty.
  static cv::Rect2d FrameContent(const Level& base) {
    const cv::Rect r = ContentRect(base.image, HDDNetExtractionOptions::kFrameDarkLevel);
    if (r.empty() || r == cv::Rect(0, 0, base.image.cols, base.image.rows)) return {};
    return {r.x * base.sx, r.y * base.sy, r.width * base.sx, r.height * base.sy};
  }

  // Drops the peaks within `border` level pixels of a side of `content` (original pixels)
  // that is inside the image: a frame's inner edge is the networks' image edge.
  static void KeepInsideFrame(const Level& level, const cv::Rect2d& content, int border,
                              std::vector<ScorePeak>* peaks) {
    const double x0 = content.x / level.sx, x1 = content.br().x / level.sx;
    const double y0 = content.y / level.sy, y1 = content.br().y / level.sy;
    peaks->erase(std::remove_if(peaks->begin(), peaks->end(),
                                [&](const ScorePeak& p) {
                                  return p.x + 0.5 < x0 + border || p.x + 0.5 > x1 - border ||
                                         p.y + 0.5 < y0 + border || p.y + 0.5 > y1 - border;
                                }),
                 peaks->end());
  }

  // Keeps the peaks whose score is at least `ratio` x the best peak score over all levels
  // (one floor for the image, so that a weak image keeps its best and a level of weak
  // peaks does not fill its quota).
  static void DropWeakPeaks(double ratio, std::vector<std::vector<ScorePeak>>* peaks) {
    float best = 0;
    for (const auto& level : *peaks)
      if (!level.empty()) best = std::max(best, level.front().score);  // sorted by score
    const float floor = static_cast<float>(ratio * best);
    for (auto& level : *peaks)
      level.erase(std::remove_if(level.begin(), level.end(),
                                 [&](const ScorePeak& p) { return p.score < floor; }),
                  level.end());
  }

  // No keypoints where the original-resolution mask is 0.
  static void FilterMasked(const Level& level, const cv::Mat& mask, std::vector<ScorePeak>* peaks) {
    std::vector<ScorePeak> kept;
    for (const auto& p : *peaks) {
      const cv::Point2d o = OriginalPosition(level, p);
      const int x = std::min(mask.cols - 1, static_cast<int>(o.x));
      const int y = std::min(mask.rows - 1, static_cast<int>(o.y));
      if (mask.at<uint8_t>(y, x) != 0) kept.push_back(p);
    }
    peaks->swap(kept);
  }

  HDDNetExtractionOptions options_;
  PeakFilterOptions peak_filter_ = options_.PeakFilter();
  nets::ModelFileInfo info_;
  nets::HDDNet model_{nullptr};
  torch::Device device_{torch::kCPU};
  bool bf16_ = false;
};

}  // namespace

std::unique_ptr<FeatureExtractor> FeatureExtractor::Create(const HDDNetExtractionOptions& options) {
  return std::make_unique<HDDNetFeatureExtractor>(options);
}

}  // namespace hddnet
