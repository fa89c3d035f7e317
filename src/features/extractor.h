#pragma once
// FeatureExtractor: the library entry point for HDD-Net features, shaped like
// COLMAP's FeatureExtractor::Create(options) / Extract(bitmap, &keypoints, &descriptors).
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "features/types.h"

namespace hddnet {

namespace nets {
struct ModelFileInfo;
}
struct PeakFilterOptions;

struct HDDNetExtractionOptions {
  // Keep at most this many keypoints (strongest first).
  int max_num_features = 2048;
  // Images whose longer side exceeds this are downscaled for the networks; keypoints
  // are mapped back to full resolution.
  int max_image_size = 1600;
  // Model file; empty = the default model (models/hddnet_default.hddnet).
  std::string model_path;
  // Threads for the networks; -1 = all cores.
  int num_threads = -1;
  bool use_gpu = false;  // only when built against a CUDA LibTorch
  // Extraction pyramid: factor sqrt(2), 5 levels down. The release also computes one
  // level up (x sqrt(2), twice the image's area); with the models trained here that level
  // costs half of the work and lowers accuracy (docs/extraction.md, "Extraction presets"), so the
  // default has none.
  double pyramid_factor = 1.4142135623730951;
  int num_levels_down = 5;
  int num_levels_up = 0;
  // Images whose longer side is below this are also detected on levels above their
  // resolution up to twice its size (x1.41 and x2 at the default factor; num_levels_up at
  // least), as SIFT's first octave detects every image at twice its size. On templeRing
  // (640x480) that halves the reprojection error and brings the position error to SIFT
  // cut's (rotation 1.16x); on Oxford's 765-1000 px images one level up lowered every
  // group's MMA, hence a bound between the two (docs/extraction.md, "Small images").
  // 0: num_levels_up at every size.
  int upsample_below = 720;
  static constexpr int kMaxLevelsUp = 3;
  // The levels above the image for an image (after max_image_size) of this longer side.
  int EffectiveLevelsUp(int longer_side) const;
  // Single-scale: only the (possibly downscaled) input image, no pyramid at all.
  bool single_scale = false;
  // Run the descriptor on every pyramid level and describe each keypoint on its own
  // level (the release), or only on the (downscaled) input image and sample every
  // keypoint there: one descriptor pass instead of one per level (~4x less work with
  // the default pyramid); its accuracy cost is measured with eval/.
  bool describe_each_level = true;
  // Sub-pixel keypoint positions from a quadratic fit of the score map around each
  // maximum (RefinePeaks). The release keeps integer level pixels; its effect on
  // accuracy is measured with eval/ (models/experiments.md).
  bool subpixel_refinement = true;
  // How: "quadratic" (the fit above, RefinePeaks) or "soft_argmax" (RefinePeaksSoftArgmax
  // over subpixel_window pixels: the detector's training-time localisation).
  std::string subpixel_method = "quadratic";
  int subpixel_window = 5;
  // "fp32", "bf16" (the networks' convolutions in bfloat16, CPU autocast: fast with
  // AVX512-BF16 or AMX, emulated and slow without), or "auto": bf16 where the CPU has
  // AVX512-BF16 or AMX-BF16, else fp32. On Oxford-affine bf16 changed no group's MMA by
  // more than 0.001 (docs/extraction.md, "Extraction presets").
  std::string precision = "auto";
  // The descriptor's convolutions in int8 (nets/quantized_conv.h), except the fusion's last
  // (signed output), which keeps `precision`; activations quantized in [0, int8_clip]
  // (they are batch-normalised: unit variance before the ReLU). "1", "0", or "auto": int8
  // where `precision` is auto and resolves to fp32 on the CPU (no AVX512-BF16 or AMX, e.g.
  // AVX2 CPUs: 1.6x faster there, Oxford within 0.005 of float), float where bf16 runs.
  // Its accuracy and speed: docs/extraction.md, "int8 descriptor".
  std::string descriptor_int8 = "auto";
  double int8_clip = 8.0;
  // The precision "auto" resolves to on this machine ("fp32" or "bf16").
  std::string ResolvedPrecision() const;
  // Whether the descriptor runs in int8 on this machine (resolves descriptor_int8 "auto").
  bool ResolvedDescriptorInt8() const;
  // The descriptor runs on horizontal strips of about this many pixels of a level (its
  // hand-crafted block and trunk; the fusion on the matching 1/4-resolution strips):
  // peak memory grows with it, and strips below ~2^18 pixels of a 1600 px level pay
  // their 16-row halos in time. The features are the same at any value (tested); 0 =
  // whole levels.
  int64_t strip_pixels = 1 << 19;
  int nms_size = 15;     // odd, window side in pixels of each level
  // Size-aware NMS: the window is nms_size where the network input's longer side is
  // nms_reference_size pixels or more, and shrinks in proportion below it (odd, at least
  // kMinNmsSize), so a small image (640x480: 5) is not capped at a density that a large
  // image's budget needs. 0: nms_size at every size (the release). EffectiveNmsSize.
  // 2400 against 1600 (windows 11 / 15 at 1600 px, 5 / 7 at 640, 5-7 / 7-9 on
  // Oxford's 765-1000 px): more points and lower pose errors on templeRing and Herz-Jesu,
  // Oxford equal, Fountain 1 % fewer points (docs/extraction.md, "Keypoints only where there is
  // signal").
  int nms_reference_size = 2400;
  static constexpr int kMinNmsSize = 5;
  // The window for an image whose network input has this longer side.
  int EffectiveNmsSize(int input_longer_side) const;
  // Level l's share of the budget is proportional to area_l^level_quota_exponent: 1 is
  // the release (half of the points on the finest level), 0 an equal share per level,
  // in between favours coarser (larger-scale) keypoints less strongly. Measured on
  // Oxford-affine and ETH (models/experiments.md, "Keypoints per level").
  double level_quota_exponent = 1.0;
  // A peak within this many pixels of the network input (the possibly downscaled image)
  // of a keypoint kept on another level is skipped and the level's next taken, copies
  // only where distinct peaks run out (SelectPerLevel): the pyramid finds one corner on
  // several levels. 0 keeps every level's peaks (the release). Measured on Oxford-affine
  // and ETH (models/experiments.md, "Keypoints across levels").
  double cross_level_radius = 0.0;
  int border_size = 15;  // pixels of each level's border without keypoints
  // Keypoints only where there is signal (keypoint_selection.h, PeakFilterOptions), so
  // max_num_features is an upper bound: on an object against a plain or black background
  // the top-N peaks are otherwise mostly the background's (the detector's score is
  // normalised locally) and their descriptors match across unrelated views. A peak is
  // kept when the level image's standard deviation over the nms_size window around it is
  // at least max(min_contrast, min_contrast_noise_ratio x the level's noise sigma) (the
  // image in [0, 1], divided by its maximum), when it passes SIFT's edge test on the
  // score's Hessian with ratio edge_ratio, and when its score is at least min_score_ratio
  // x the image's best peak score. 0 switches a test off (all 0: the release). Measured
  // on Oxford-affine, ETH and templeRing (docs/extraction.md, "Keypoints only where there is signal").
  double min_contrast = 0.01;
  double min_contrast_noise_ratio = 0.0;
  double edge_ratio = 10.0;  // SIFT's (Lowe 2004; COLMAP's edge_threshold)
  double min_score_ratio = 0.0;
  // Dark bands along the image's edges (letterboxes, black frames; keypoint_selection.h
  // ContentRect: every pixel at most kFrameDarkLevel of the image's maximum) count as
  // outside the image: border_size applies from their inner edge, where the networks
  // respond as along the image's own edge. Off: the release.
  bool frame_border = true;
  static constexpr float kFrameDarkLevel = 0.07f;  // catches video black (16 of 255)
  // Refuse models with random weights unless this is set (tests, smoke runs).
  bool allow_untrained_model = false;

  // Named schemes, applied over the network resolution, pyramid, description,
  // precision and cross-level options:
  //   "default": the defaults above;
  //   "release": the authors' extraction (1 level up at every size, descriptor on each
  //              level, fp32, none of the selection's contrast, edge, score and frame
  //              tests, and a fixed NMS window);
  //   "fast":    the default on images downscaled to 896 px (max_image_size 896);
  //   "sfm":     the default with cross_level_radius 2 (for reconstruction).
  // Other options keep their values. Throws Error naming the known presets.
  void ApplyPreset(const std::string& name);
  static std::vector<std::string> PresetNames();

  void Check() const;  // throws Error naming the bad option
  // The per-level peak tests above (keypoint_selection.h).
  PeakFilterOptions PeakFilter() const;
  // Canonical text of the options that change the features (for resume checks).
  std::string FeatureAffectingText() const;
  // The pyramid and description scheme in words, for logs and reports.
  std::string SchemeText() const;
};

class FeatureExtractor {
 public:
  virtual ~FeatureExtractor() = default;
  static std::unique_ptr<FeatureExtractor> Create(const HDDNetExtractionOptions& options);

  // gray: CV_32FC1 in [0, 1] (any size). mask: empty, or CV_8UC1 of the same size
  // where 0 marks pixels without keypoints (COLMAP's mask convention). Keypoints come
  // out in COLMAP's convention (types.h), sorted by decreasing score; descriptors are
  // rows aligned with them.
  virtual void Extract(const cv::Mat& gray, const cv::Mat& mask, FeatureKeypoints* keypoints,
                       FeatureDescriptors* descriptors) = 0;

  // The same extraction at several budgets from one run of the networks (what the
  // evaluation's 100/500/1000 needs): (*keypoints)[i] and (*descriptors)[i] are exactly
  // what Extract returns with max_num_features = budgets[i]. The per-level quotas depend
  // on the budget, so the top 100 of a 1000-point extraction is not the 100-point one.
  virtual void ExtractBudgets(const cv::Mat& gray, const cv::Mat& mask,
                              const std::vector<int>& budgets,
                              std::vector<FeatureKeypoints>* keypoints,
                              std::vector<FeatureDescriptors>* descriptors) = 0;

  virtual const nets::ModelFileInfo& model_info() const = 0;
  virtual std::string descriptor_type() const = 0;  // e.g. "hddnet-release-128"
  virtual int descriptor_dim() const = 0;
};

}  // namespace hddnet
