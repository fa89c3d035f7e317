#include "features/extractor.h"
#include "features/keypoint_selection.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "util/cpu_isa.h"
#include "util/error.h"
#include "util/misc.h"

// The extraction options without LibTorch: the command layer parses and checks them in
// processes that never load the networks.
namespace hddnet {

void HDDNetExtractionOptions::Check() const {
  HDDNET_CHECK(max_num_features > 0, "--HDDNetExtraction.max_num_features must be > 0");
  HDDNET_CHECK(max_image_size >= 64, "--HDDNetExtraction.max_image_size must be >= 64");
  HDDNET_CHECK(num_threads == -1 || num_threads > 0,
               "--HDDNetExtraction.num_threads must be -1 (all cores) or > 0");
  HDDNET_CHECK(pyramid_factor > 1.0, "--HDDNetExtraction.pyramid_factor must be > 1");
  HDDNET_CHECK(num_levels_down >= 0 && num_levels_down <= 16,
               "--HDDNetExtraction.num_levels_down must be in [0, 16]");
  HDDNET_CHECK(num_levels_up >= 0 && num_levels_up <= kMaxLevelsUp,
               "--HDDNetExtraction.num_levels_up must be in [0, ", kMaxLevelsUp, "]");
  HDDNET_CHECK(upsample_below >= 0, "--HDDNetExtraction.upsample_below must be >= 0 (0: off)");
  HDDNET_CHECK(nms_size >= 1 && nms_size % 2 == 1, "--HDDNetExtraction.nms_size must be odd");
  HDDNET_CHECK(nms_reference_size >= 0,
               "--HDDNetExtraction.nms_reference_size must be >= 0 (0: a fixed window)");
  HDDNET_CHECK(level_quota_exponent >= 0 && level_quota_exponent <= 2,
               "--HDDNetExtraction.level_quota_exponent must be in [0, 2]");
  HDDNET_CHECK(cross_level_radius >= 0 && cross_level_radius <= 64,
               "--HDDNetExtraction.cross_level_radius must be in [0, 64] pixels");
  HDDNET_CHECK(subpixel_method == "quadratic" || subpixel_method == "soft_argmax",
               "--HDDNetExtraction.subpixel_method must be quadratic or soft_argmax, got '",
               subpixel_method, "'");
  HDDNET_CHECK(subpixel_window >= 3 && subpixel_window <= 31 && subpixel_window % 2 == 1,
               "--HDDNetExtraction.subpixel_window must be odd, in [3, 31]");
  HDDNET_CHECK(border_size >= 0, "--HDDNetExtraction.border_size must be >= 0");
  PeakFilter().Check();
  HDDNET_CHECK(min_score_ratio >= 0 && min_score_ratio < 1,
               "--HDDNetExtraction.min_score_ratio must be in [0, 1)");
  HDDNET_CHECK(strip_pixels >= 0, "--HDDNetExtraction.strip_pixels must be >= 0 (0: whole levels)");
  HDDNET_CHECK(precision == "auto" || precision == "fp32" || precision == "bf16",
               "--HDDNetExtraction.precision must be auto, fp32 or bf16, got '", precision, "'");
  HDDNET_CHECK(!use_gpu || precision != "bf16",
               "--HDDNetExtraction.precision bf16 is for the CPU (use fp32 with use_gpu)");
  HDDNET_CHECK(descriptor_int8 == "auto" || descriptor_int8 == "0" || descriptor_int8 == "1",
               "--HDDNetExtraction.descriptor_int8 must be auto, 0 or 1, got '", descriptor_int8,
               "'");
  HDDNET_CHECK(!use_gpu || descriptor_int8 != "1",
               "--HDDNetExtraction.descriptor_int8 1 is for the CPU (use 0 or auto with use_gpu)");
  HDDNET_CHECK(int8_clip > 0 && std::isfinite(int8_clip),
               "--HDDNetExtraction.int8_clip must be a positive number, got ", int8_clip);
}

int HDDNetExtractionOptions::EffectiveLevelsUp(int longer_side) const {
  if (longer_side >= upsample_below) return num_levels_up;
  // The levels that reach twice the size (the tolerance: two of sqrt(2) make exactly 2).
  const int to_double =
      static_cast<int>(std::ceil(std::log(2.0) / std::log(pyramid_factor) - 1e-9));
  return std::max(num_levels_up, std::min(to_double, kMaxLevelsUp));
}

int HDDNetExtractionOptions::EffectiveNmsSize(int input_longer_side) const {
  if (nms_reference_size <= 0 || input_longer_side >= nms_reference_size) return nms_size;
  const double scaled = static_cast<double>(nms_size) * input_longer_side / nms_reference_size;
  const int odd = 2 * static_cast<int>(std::floor(scaled / 2)) + 1;  // odd, within 1 of it
  return std::clamp(odd, std::min(kMinNmsSize, nms_size), nms_size);
}

PeakFilterOptions HDDNetExtractionOptions::PeakFilter() const {
  PeakFilterOptions f;
  f.min_contrast = min_contrast;
  f.min_contrast_noise_ratio = min_contrast_noise_ratio;
  f.window = nms_size < 3 ? 3 : nms_size;
  f.edge_ratio = edge_ratio;
  return f;
}

std::string HDDNetExtractionOptions::ResolvedPrecision() const {
  if (precision != "auto") return precision;
  if (use_gpu) return "fp32";
  return NativeBf16Allowed() ? "bf16" : "fp32";
}

bool HDDNetExtractionOptions::ResolvedDescriptorInt8() const {
  if (descriptor_int8 != "auto") return descriptor_int8 == "1";
  // Only in place of float on the CPU: an explicit fp32 stays float, and bf16 (within 0.001
  // of fp32 on Oxford) is kept where it runs natively. AVX2 or better: where it was
  // measured, and where x86 LibTorch builds have the oneDNN quantized engine (the extractor
  // says so if one does not).
  return !use_gpu && precision == "auto" && ResolvedPrecision() == "fp32" &&
         CpuIsaAllowed(CpuIsa::kAvx2);
}

std::vector<std::string> HDDNetExtractionOptions::PresetNames() {
  return {"default", "release", "fast", "sfm"};
}

void HDDNetExtractionOptions::ApplyPreset(const std::string& name) {
  const HDDNetExtractionOptions d;
  max_image_size = d.max_image_size;
  pyramid_factor = d.pyramid_factor;
  num_levels_down = d.num_levels_down;
  num_levels_up = d.num_levels_up;
  upsample_below = d.upsample_below;
  single_scale = d.single_scale;
  describe_each_level = d.describe_each_level;
  precision = d.precision;
  cross_level_radius = d.cross_level_radius;
  nms_reference_size = d.nms_reference_size;
  min_contrast = d.min_contrast;
  min_contrast_noise_ratio = d.min_contrast_noise_ratio;
  edge_ratio = d.edge_ratio;
  min_score_ratio = d.min_score_ratio;
  frame_border = d.frame_border;
  if (name == "default") return;
  if (name == "release") {
    num_levels_up = 1;
    upsample_below = 0;
    precision = "fp32";
    min_contrast = min_contrast_noise_ratio = edge_ratio = min_score_ratio = 0;
    frame_border = false;
    nms_reference_size = 0;
  } else if (name == "fast") {
    // 0.31x the pixels of a 1600 px image: 0.90-0.96x COLMAP SIFT's time there, where
    // 1024 took 1.10-1.17x (bench/results/extraction-2026-12-18.md). One descriptor pass
    // on the full image instead cost viewpoint and blur accuracy for about the same time
    // (docs/extraction.md, "Extraction presets").
    max_image_size = 896;
  } else if (name == "sfm") {
    // One keypoint per place across the pyramid: more distinct places for the same
    // budget, so on ETH more SfM points than SIFT cut to the same count (the default has
    // fewer), at a reprojection error above the default's and below SIFT's; Oxford's MMA
    // is lower (copies are easy correct matches there). models/experiments.md, "Keypoints
    // across levels".
    cross_level_radius = 2;
  } else {
    std::string known;
    for (const auto& n : PresetNames()) known += (known.empty() ? "" : ", ") + n;
    throw Error(Msg("--HDDNetExtraction.preset: unknown preset '", name, "' (known: ", known, ")"));
  }
}

std::string HDDNetExtractionOptions::FeatureAffectingText() const {
  std::ostringstream os;
  os.precision(17);
  os << "max_num_features=" << max_num_features << ";max_image_size=" << max_image_size
     << ";pyramid_factor=" << pyramid_factor << ";num_levels_down=" << num_levels_down
     << ";num_levels_up=" << num_levels_up << ";single_scale=" << single_scale
     << ";nms_size=" << nms_size << ";border_size=" << border_size
     << ";describe_each_level=" << describe_each_level
     << ";subpixel_refinement=" << subpixel_refinement;
  // Absent at the release's 1: databases written before the option existed resume.
  if (level_quota_exponent != 1.0) os << ";level_quota_exponent=" << level_quota_exponent;
  // Absent at 0 (num_levels_up at every size, as before the option existed).
  if (upsample_below > 0) os << ";upsample_below=" << upsample_below;
  // Absent at 0 (the release), for the same reason.
  if (cross_level_radius != 0.0) os << ";cross_level_radius=" << cross_level_radius;
  // Absent at quadratic (the only method before the option existed).
  if (subpixel_refinement && subpixel_method != "quadratic")
    os << ";subpixel_method=" << subpixel_method << ";subpixel_window=" << subpixel_window;
  // Absent when off (the selection before the options existed).
  if (frame_border) os << ";frame_border=1";
  if (nms_reference_size > 0) os << ";nms_reference_size=" << nms_reference_size;
  if (min_contrast != 0 || min_contrast_noise_ratio != 0 || edge_ratio != 0 ||
      min_score_ratio != 0)
    os << ";min_contrast=" << min_contrast << ";min_contrast_noise_ratio="
       << min_contrast_noise_ratio << ";edge_ratio=" << edge_ratio
       << ";min_score_ratio=" << min_score_ratio;
  // Resolved, and absent at fp32: databases written before the option existed resume.
  if (ResolvedPrecision() != "fp32") os << ";precision=" << ResolvedPrecision();
  // Absent when off, for the same reason.
  if (ResolvedDescriptorInt8()) os << ";descriptor_int8=1;int8_clip=" << int8_clip;
  return os.str();
}

std::string HDDNetExtractionOptions::SchemeText() const {
  std::ostringstream os;
  if (single_scale) {
    os << "single scale";
  } else {
    os << "pyramid x" << pyramid_factor << " (" << num_levels_up << " up";
    if (upsample_below > 0) os << "; to x2 below " << upsample_below << " px";
    os << ", " << num_levels_down << " down), descriptor "
       << (describe_each_level ? "on each level" : "on the input image");
  }
  os << ", " << (subpixel_refinement ? "sub-pixel" : "integer") << " keypoints"
     << (subpixel_refinement && subpixel_method != "quadratic"
             ? " (" + subpixel_method + " " + std::to_string(subpixel_window) + ")"
             : "")
     << ", "
     << ResolvedPrecision() << (precision == "auto" ? " (auto)" : "")
     << (ResolvedDescriptorInt8()
             ? std::string(", int8 descriptor") + (descriptor_int8 == "auto" ? " (auto)" : "")
             : "");
  return os.str();
}

}  // namespace hddnet
