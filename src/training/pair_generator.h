#pragma once
// Synthetic training pairs for HDD-Net, after Key.Net's generator (hddnet-model.md
// 1.4) and the paper (sec. 4): from a folder of natural images, pairs of S x S
// grayscale crops related by a known random homography, with photometric changes on
// the destination side standing in for AMOS webcam pairs. No LibTorch here.
//
// Conventions: pixel coordinates have their origin at the first pixel's centre.
// dst_to_src maps a destination-crop pixel to the source-crop point showing the same
// scene point (dst(x) ~ src(H x)); src_to_dst is its inverse. Both are normalised so
// that H(2,2) = 1.
#include <array>
#include <cstdint>
#include <opencv2/core.hpp>
#include <random>
#include <string>
#include <vector>

namespace hddnet::training {

using Homography = std::array<double, 9>;  // row-major 3x3

struct PairGeneratorOptions {
  int crop_size = 192;
  // Geometry (paper: rotation +-30 deg, scale 0.5-2.0, skew +-0.6; KeyNetRanges()
  // gives Key.Net's wider ones). h = Skew * Scale * Rotation (* perspective), about
  // the crop centre, mapping destination to source.
  double max_rotation_deg = 30.0;
  // Fraction of geometric pairs whose rotation is drawn from U(-180, 180) deg instead:
  // real sequences rotate far more than +-30 deg (Oxford bark 120-150, boat 40-80), and
  // a descriptor never shown it does not learn it. 0 = the paper.
  double large_rotation_fraction = 0.0;
  double min_scale = 0.5;
  double max_scale = 2.0;
  double max_skew = 0.6;
  // Perspective terms h31, h32 ~ U(-p, p) / crop_size (0: affine, as in the paper).
  double max_perspective = 0.0;
  // Crops are sampled from the image with a step of 1 image pixel per crop pixel; when a
  // large-scale pair does not fit the image, both crops may be sampled more finely
  // (step down to this value, i.e. mild upsampling) rather than rejected.
  double min_source_step = 0.7;
  // Gaussian pre-smoothing when a crop is sampled with a step > 1 (no aliasing).
  bool antialias = true;
  // Fraction of pairs with the identity homography and the photometric change only
  // (illumination pairs, the paper's AMOS stand-in).
  double illumination_pair_fraction = 0.0;

  // Photometric change on the destination (Key.Net's colour distortion plus a few
  // illumination effects); each effect is applied with probability photometric_prob.
  bool photometric = true;
  double photometric_prob = 0.5;
  double max_brightness = 36.0;     // additive, grey levels
  double min_contrast = 0.5;        // multiplicative, applied twice as in Key.Net
  double max_contrast = 1.5;
  double min_saturation = 0.5;
  double max_saturation = 1.5;
  double max_hue = 18.0;            // OpenCV hue units (0..180, wrapped)
  double max_gamma = 2.0;           // gamma ~ log-uniform in [1/max, max]
  double max_shading = 0.5;         // smooth multiplicative field exp(+-max_shading)
  double max_noise_sigma = 3.0;     // additive Gaussian noise, grey levels
  // Defocus on the destination, part of the photometric change (so only with
  // photometric = true): with probability blur_prob (independent of
  // photometric_prob), a Gaussian blur of sigma ~ U(0.5, max_blur_sigma) pixels before
  // the noise. Oxford's blur sequences (bikes, trees) are where the model trails SIFT
  // most; 0 = none, as in the paper and Key.Net.
  double blur_prob = 0.0;
  double max_blur_sigma = 2.5;

  // Rejection of textureless crops: a pixel is textured when its gradient magnitude
  // (Sobel / 8 on the [0,1] image) exceeds texture_gradient; a pair is kept when both
  // crops have at least min_textured_fraction such pixels.
  double texture_gradient = 0.02;
  double min_textured_fraction = 0.15;
  int max_attempts = 20;  // per pair, before the pair is given up

  // Dataset: images are split into training and validation before any pair is made,
  // so no image contributes to both.
  int pairs_per_image = 4;
  int val_pairs_per_image = 2;
  double val_fraction = 0.1;
  int max_images = 0;  // 0 = all
  uint64_t seed = 12345;

  static PairGeneratorOptions KeyNetRanges();  // rotation +-45 deg, skew +-0.8
  void Check() const;                          // throws Error naming the bad option
  // Canonical text of every option (the cache records it; any change regenerates).
  std::string ToText() const;
};

struct TrainingPair {
  cv::Mat src, dst;  // CV_8UC1, crop_size x crop_size
  Homography dst_to_src{}, src_to_dst{};
  bool illumination_only = false;
};

// A set of pairs in contiguous memory (what the cache stores and the trainer batches).
struct PairSet {
  int crop_size = 0;
  std::vector<uint8_t> src, dst;  // size() * crop_size^2 each
  std::vector<Homography> dst_to_src, src_to_dst;
  std::vector<int32_t> image_index;  // index into PairDataset::image_files
  std::vector<uint8_t> illumination_only;

  size_t size() const { return dst_to_src.size(); }
  bool empty() const { return dst_to_src.empty(); }
  void Add(const TrainingPair& pair, int image);
  // Appends another set's pairs (same crop size), its image indices shifted by image_offset.
  void Append(const PairSet& other, int image_offset);
  // Views onto the stored crops (no copy).
  cv::Mat Src(size_t i) const;
  cv::Mat Dst(size_t i) const;
};

struct PairDataset {
  // Sorted, relative to the image folder; with several folders, each folder's files in
  // turn, named "<folder>/<file>".
  std::vector<std::string> image_files;
  PairSet train, validation;
  bool from_cache = false;
};

// Image files (jpg, jpeg, png, ppm, pgm, bmp, tif, tiff) directly in `dir`, sorted by
// name. Throws an Error naming the folder if it is missing, unreadable or has none.
std::vector<std::string> ListImageFiles(const std::string& dir);

// Homography helpers.
Homography Multiply(const Homography& a, const Homography& b);
Homography Invert(const Homography& h);  // normalised to h(2,2) = 1; throws if singular
cv::Point2d Apply(const Homography& h, const cv::Point2d& p);

// Samples a pair from one BGR (or grey) image. Returns false when no pair passing
// the checks was found in options.max_attempts tries. `illumination_only` forces the
// identity homography.
bool GeneratePair(const cv::Mat& image, const PairGeneratorOptions& options,
                  bool illumination_only, std::mt19937_64* rng, TrainingPair* pair);

// Textured-pixel fraction of a crop as used by the rejection test.
double TexturedFraction(const cv::Mat& gray_u8, double texture_gradient);

// One source of training images: a folder, and how many times pairs_per_image pairs each
// of its training images gives (a weight, to balance a small source against a large one).
struct ImageRoot {
  std::string dir;
  int weight = 1;
};

// The folders of `data.data_dir`: one folder, or several separated by ';', each optionally
// followed by "@W" with an integer weight W >= 1 ("a;b@2"). Throws an Error naming the bad
// entry (an empty one, a bad weight).
std::vector<ImageRoot> ParseImageRoots(const std::string& spec);

// Generates the whole dataset from a folder (or the folders of a ParseImageRoots list: each
// folder is split into training and validation images on its own, with the same
// val_fraction and max_images, so the validation pairs hold out images of every source;
// the first folder's pairs are those it gives alone). Deterministic for a given seed, file list
// and options (each image draws from its own seeded generator). Throws an Error naming
// the file for an unreadable image, and when no pair at all could be generated.
PairDataset GeneratePairDataset(const std::string& image_dir,
                                const PairGeneratorOptions& options, bool verbose = false);

// The cache: one binary file with a header (magic, version, the options' text, a hash of
// the image list), the pairs, and an FNV-1a checksum over all of it.
enum class CacheStatus { kLoaded, kMissing, kStale, kCorrupt };
void WritePairCache(const std::string& path, const std::string& header_text,
                    const PairDataset& dataset);
CacheStatus ReadPairCache(const std::string& path, const std::string& expected_header_text,
                          PairDataset* dataset);
// The header text for a folder (or a ParseImageRoots list) + options: options text and
// the image list's hash (names and sizes), so a changed option or a changed folder
// regenerates.
std::string PairCacheHeader(const std::string& image_dir, const PairGeneratorOptions& options);

// Loads pairs from `cache_path` when it matches the folder and options, otherwise
// generates them and (re)writes the cache. An empty cache_path disables the cache.
PairDataset LoadOrGeneratePairs(const std::string& image_dir,
                                const PairGeneratorOptions& options,
                                const std::string& cache_path, bool verbose = false);

}  // namespace hddnet::training
