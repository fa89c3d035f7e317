#include "training/pair_generator.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "util/error.h"
#include "util/hash.h"
#include "util/misc.h"
#include "util/timer.h"

namespace hddnet::training {
namespace fs = std::filesystem;

// ---------------------------------------------------------------------------
// Options

PairGeneratorOptions PairGeneratorOptions::KeyNetRanges() {
  PairGeneratorOptions o;
  o.max_rotation_deg = 45.0;
  o.max_skew = 0.8;
  return o;
}

void PairGeneratorOptions::Check() const {
  auto in = [](double v, double lo, double hi) { return v >= lo && v <= hi; };
  HDDNET_CHECK(crop_size >= 16 && crop_size % 4 == 0, "data.crop_size must be a multiple of 4 and >= 16, got ",
               crop_size);
  HDDNET_CHECK(in(max_rotation_deg, 0, 180), "data.max_rotation_deg must be in [0, 180], got ",
               max_rotation_deg);
  HDDNET_CHECK(min_scale > 0 && min_scale <= max_scale, "data.min_scale must be in (0, data.max_scale], got ",
               min_scale, " and max_scale ", max_scale);
  HDDNET_CHECK(max_scale <= 8, "data.max_scale must be <= 8, got ", max_scale);
  HDDNET_CHECK(in(max_skew, 0, 2), "data.max_skew must be in [0, 2], got ", max_skew);
  HDDNET_CHECK(in(max_perspective, 0, 1), "data.max_perspective must be in [0, 1], got ",
               max_perspective);
  HDDNET_CHECK(min_source_step > 0 && min_source_step <= 1,
               "data.min_source_step must be in (0, 1], got ", min_source_step);
  HDDNET_CHECK(in(illumination_pair_fraction, 0, 1),
               "data.illumination_pair_fraction must be in [0, 1], got ", illumination_pair_fraction);
  HDDNET_CHECK(in(photometric_prob, 0, 1), "data.photometric_prob must be in [0, 1], got ",
               photometric_prob);
  HDDNET_CHECK(in(max_brightness, 0, 255), "data.max_brightness must be in [0, 255], got ",
               max_brightness);
  HDDNET_CHECK(min_contrast > 0 && min_contrast <= max_contrast,
               "data.min_contrast must be in (0, data.max_contrast], got ", min_contrast);
  HDDNET_CHECK(min_saturation >= 0 && min_saturation <= max_saturation,
               "data.min_saturation must be in [0, data.max_saturation], got ", min_saturation);
  HDDNET_CHECK(in(max_hue, 0, 90), "data.max_hue must be in [0, 90], got ", max_hue);
  HDDNET_CHECK(max_gamma >= 1, "data.max_gamma must be >= 1, got ", max_gamma);
  HDDNET_CHECK(in(max_shading, 0, 3), "data.max_shading must be in [0, 3], got ", max_shading);
  HDDNET_CHECK(in(max_noise_sigma, 0, 64), "data.max_noise_sigma must be in [0, 64], got ",
               max_noise_sigma);
  HDDNET_CHECK(texture_gradient >= 0, "data.texture_gradient must be >= 0, got ", texture_gradient);
  HDDNET_CHECK(in(min_textured_fraction, 0, 1), "data.min_textured_fraction must be in [0, 1], got ",
               min_textured_fraction);
  HDDNET_CHECK(max_attempts >= 1, "data.max_attempts must be >= 1, got ", max_attempts);
  HDDNET_CHECK(pairs_per_image >= 1, "data.pairs_per_image must be >= 1, got ", pairs_per_image);
  HDDNET_CHECK(val_pairs_per_image >= 1, "data.val_pairs_per_image must be >= 1, got ",
               val_pairs_per_image);
  HDDNET_CHECK(in(val_fraction, 0, 0.9), "data.val_fraction must be in [0, 0.9], got ", val_fraction);
  HDDNET_CHECK(in(large_rotation_fraction, 0, 1),
               "data.large_rotation_fraction must be in [0, 1], got ", large_rotation_fraction);
  HDDNET_CHECK(in(blur_prob, 0, 1), "data.blur_prob must be in [0, 1], got ", blur_prob);
  HDDNET_CHECK(in(max_blur_sigma, 0.5, 16), "data.max_blur_sigma must be in [0.5, 16], got ",
               max_blur_sigma);
  HDDNET_CHECK(max_images >= 0, "data.max_images must be >= 0, got ", max_images);
}

std::string PairGeneratorOptions::ToText() const {
  std::ostringstream os;
  os << std::setprecision(17);
  os << "crop_size = " << crop_size << "\n"
     << "max_rotation_deg = " << max_rotation_deg << "\n";
  // Only when set, so that caches of configurations without it keep their key.
  if (large_rotation_fraction > 0)
    os << "large_rotation_fraction = " << large_rotation_fraction << "\n";
  os << "min_scale = " << min_scale << "\n"
     << "max_scale = " << max_scale << "\n"
     << "max_skew = " << max_skew << "\n"
     << "max_perspective = " << max_perspective << "\n"
     << "min_source_step = " << min_source_step << "\n"
     << "antialias = " << antialias << "\n"
     << "illumination_pair_fraction = " << illumination_pair_fraction << "\n"
     << "photometric = " << photometric << "\n"
     << "photometric_prob = " << photometric_prob << "\n"
     << "max_brightness = " << max_brightness << "\n"
     << "min_contrast = " << min_contrast << "\n"
     << "max_contrast = " << max_contrast << "\n"
     << "min_saturation = " << min_saturation << "\n"
     << "max_saturation = " << max_saturation << "\n"
     << "max_hue = " << max_hue << "\n"
     << "max_gamma = " << max_gamma << "\n"
     << "max_shading = " << max_shading << "\n"
     << "max_noise_sigma = " << max_noise_sigma << "\n";
  if (blur_prob > 0)  // as large_rotation_fraction: absent from older caches' keys
    os << "blur_prob = " << blur_prob << "\n"
       << "max_blur_sigma = " << max_blur_sigma << "\n";
  os
     << "texture_gradient = " << texture_gradient << "\n"
     << "min_textured_fraction = " << min_textured_fraction << "\n"
     << "max_attempts = " << max_attempts << "\n"
     << "pairs_per_image = " << pairs_per_image << "\n"
     << "val_pairs_per_image = " << val_pairs_per_image << "\n"
     << "val_fraction = " << val_fraction << "\n"
     << "max_images = " << max_images << "\n"
     << "seed = " << seed << "\n";
  return os.str();
}

// ---------------------------------------------------------------------------
// PairSet

void PairSet::Add(const TrainingPair& pair, int image) {
  HDDNET_CHECK(pair.src.type() == CV_8UC1 && pair.dst.type() == CV_8UC1 &&
                   pair.src.rows == crop_size && pair.src.cols == crop_size &&
                   pair.dst.size() == pair.src.size(),
               "PairSet::Add: pair is not two ", crop_size, "x", crop_size, " uint8 crops");
  const size_t n = static_cast<size_t>(crop_size) * crop_size;
  for (const cv::Mat* m : {&pair.src, &pair.dst}) {
    auto& v = (m == &pair.src) ? src : dst;
    const size_t off = v.size();
    v.resize(off + n);
    const cv::Mat c = m->isContinuous() ? *m : m->clone();
    std::memcpy(v.data() + off, c.data, n);
  }
  dst_to_src.push_back(pair.dst_to_src);
  src_to_dst.push_back(pair.src_to_dst);
  image_index.push_back(image);
  illumination_only.push_back(pair.illumination_only ? 1 : 0);
}

void PairSet::Append(const PairSet& other, int image_offset) {
  HDDNET_CHECK(other.crop_size == crop_size, "PairSet::Append: crops of ", other.crop_size,
               " px into a set of ", crop_size, " px");
  src.insert(src.end(), other.src.begin(), other.src.end());
  dst.insert(dst.end(), other.dst.begin(), other.dst.end());
  dst_to_src.insert(dst_to_src.end(), other.dst_to_src.begin(), other.dst_to_src.end());
  src_to_dst.insert(src_to_dst.end(), other.src_to_dst.begin(), other.src_to_dst.end());
  for (const int32_t k : other.image_index) image_index.push_back(k + image_offset);
  illumination_only.insert(illumination_only.end(), other.illumination_only.begin(),
                           other.illumination_only.end());
}

cv::Mat PairSet::Src(size_t i) const {
  return cv::Mat(crop_size, crop_size, CV_8UC1,
                 const_cast<uint8_t*>(src.data() + i * crop_size * crop_size));
}
cv::Mat PairSet::Dst(size_t i) const {
  return cv::Mat(crop_size, crop_size, CV_8UC1,
                 const_cast<uint8_t*>(dst.data() + i * crop_size * crop_size));
}

// ---------------------------------------------------------------------------
// Files

std::vector<std::string> ListImageFiles(const std::string& dir) {
  std::error_code ec;
  HDDNET_CHECK(!dir.empty(), "image folder: no folder given (data.data_dir / --data_dir)");
  HDDNET_CHECK(fs::exists(dir, ec), "image folder '", dir, "' does not exist");
  HDDNET_CHECK(fs::is_directory(dir, ec), "image folder '", dir, "' is not a folder");
  std::vector<std::string> files;
  fs::directory_iterator it(dir, ec);
  HDDNET_CHECK(!ec, "image folder '", dir, "' cannot be read: ", ec.message());
  for (const auto& entry : it) {
    if (!entry.is_regular_file(ec)) continue;
    const std::string name = entry.path().filename().string();
    for (const char* ext : {".jpg", ".jpeg", ".png", ".ppm", ".pgm", ".bmp", ".tif", ".tiff"}) {
      if (EndsWithCaseInsensitive(name, ext)) {
        files.push_back(name);
        break;
      }
    }
  }
  HDDNET_CHECK(!files.empty(), "image folder '", dir,
               "' has no images (looked for .jpg .jpeg .png .ppm .pgm .bmp .tif .tiff)");
  std::sort(files.begin(), files.end());
  return files;
}

// ---------------------------------------------------------------------------
// Homographies

Homography Multiply(const Homography& a, const Homography& b) {
  Homography c{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      double s = 0;
      for (int k = 0; k < 3; ++k) s += a[i * 3 + k] * b[k * 3 + j];
      c[i * 3 + j] = s;
    }
  return c;
}

static Homography Normalized(Homography h) {
  HDDNET_CHECK(std::abs(h[8]) > 1e-12, "homography has h33 = 0");
  const double s = 1.0 / h[8];
  for (double& v : h) v *= s;
  return h;
}

Homography Invert(const Homography& h) {
  const cv::Matx33d m(h.data());
  HDDNET_CHECK(std::abs(cv::determinant(m)) > 1e-15, "homography is singular");
  const cv::Matx33d inv = m.inv();
  Homography out;
  for (int i = 0; i < 9; ++i) out[i] = inv.val[i];
  return Normalized(out);
}

cv::Point2d Apply(const Homography& h, const cv::Point2d& p) {
  const double x = h[0] * p.x + h[1] * p.y + h[2];
  const double y = h[3] * p.x + h[4] * p.y + h[5];
  const double w = h[6] * p.x + h[7] * p.y + h[8];
  return {x / w, y / w};
}

static Homography Translation(double tx, double ty) { return {1, 0, tx, 0, 1, ty, 0, 0, 1}; }
static Homography Scaling(double s) { return {s, 0, 0, 0, s, 0, 0, 0, 1}; }
static cv::Mat ToMat(const Homography& h) { return cv::Mat(3, 3, CV_64F, const_cast<double*>(h.data())).clone(); }

// ---------------------------------------------------------------------------
// Pair generation

namespace {

double Uniform(std::mt19937_64* rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(*rng);
}
bool Chance(std::mt19937_64* rng, double p) { return Uniform(rng, 0, 1) < p; }

// The photometric change, on a BGR crop in [0,255] (CV_32FC3); returns grey uint8.
cv::Mat Photometric(const cv::Mat& bgr_u8, const PairGeneratorOptions& o, bool strong,
                    std::mt19937_64* rng) {
  cv::Mat img;
  bgr_u8.convertTo(img, CV_32FC3);
  const double p = strong ? std::max(0.8, o.photometric_prob) : o.photometric_prob;
  auto clip = [](cv::Mat& m) {
    cv::min(m, 255.0, m);
    cv::max(m, 0.0, m);
  };
  // Key.Net's colour distortion: brightness, contrast, saturation / hue, contrast again,
  // channel permutation.
  if (Chance(rng, p)) {
    img += cv::Scalar::all(Uniform(rng, -o.max_brightness, o.max_brightness));
    clip(img);
  }
  const bool contrast = Chance(rng, p);
  if (contrast) {
    img *= Uniform(rng, o.min_contrast, o.max_contrast);
    clip(img);
  }
  const bool saturation = Chance(rng, p), hue = Chance(rng, p);
  if (saturation || hue) {
    cv::Mat hsv;
    cv::cvtColor(img / 255.0, hsv, cv::COLOR_BGR2HSV);  // H in [0, 360), S, V in [0, 1]
    std::vector<cv::Mat> ch;
    cv::split(hsv, ch);
    if (saturation) {
      ch[1] *= Uniform(rng, o.min_saturation, o.max_saturation);
      cv::min(ch[1], 1.0, ch[1]);
    }
    if (hue) {
      // OpenCV's uint8 hue unit is 2 degrees; wrap properly (Key.Net wrapped at 360).
      ch[0] += Uniform(rng, -o.max_hue, o.max_hue) * 2.0;
      cv::Mat neg = ch[0] < 0, over = ch[0] >= 360;
      cv::add(ch[0], 360.0, ch[0], neg);
      cv::subtract(ch[0], 360.0, ch[0], over);
    }
    cv::merge(ch, hsv);
    cv::cvtColor(hsv, img, cv::COLOR_HSV2BGR);
    img *= 255.0;
    clip(img);
  }
  if (contrast) {
    img *= Uniform(rng, o.min_contrast, o.max_contrast);
    clip(img);
  }
  if (Chance(rng, p)) {
    std::vector<cv::Mat> ch;
    cv::split(img, ch);
    std::shuffle(ch.begin(), ch.end(), *rng);
    cv::merge(ch, img);
  }
  cv::Mat gray;
  cv::cvtColor(img, gray, cv::COLOR_BGR2GRAY);
  // Illumination effects that colour jitter lacks: gamma, smooth shading, sensor noise.
  if (o.max_gamma > 1 && Chance(rng, p)) {
    const double g = std::exp(Uniform(rng, -std::log(o.max_gamma), std::log(o.max_gamma)));
    gray /= 255.0;
    cv::pow(gray, g, gray);
    gray *= 255.0;
  }
  if (o.max_shading > 0 && Chance(rng, p)) {
    const int s = gray.rows;
    const double a = Uniform(rng, -o.max_shading, o.max_shading);  // linear ramp
    const double b = Uniform(rng, -o.max_shading, o.max_shading);  // blob
    const double ang = Uniform(rng, 0, 2 * M_PI);
    const double cx = Uniform(rng, 0, s), cy = Uniform(rng, 0, s);
    const double sigma = Uniform(rng, 0.3, 1.0) * s;
    cv::Mat field(gray.size(), CV_32F);
    for (int y = 0; y < s; ++y) {
      float* f = field.ptr<float>(y);
      for (int x = 0; x < gray.cols; ++x) {
        const double u = (std::cos(ang) * (x - s / 2.0) + std::sin(ang) * (y - s / 2.0)) / s;
        const double r2 = ((x - cx) * (x - cx) + (y - cy) * (y - cy)) / (2 * sigma * sigma);
        f[x] = static_cast<float>(std::exp(2 * a * u + b * std::exp(-r2)));
      }
    }
    gray = gray.mul(field);
  }
  // Drawn only when enabled, so pairs without blur keep their random sequence.
  if (o.blur_prob > 0 && Chance(rng, o.blur_prob)) {
    const double sigma = Uniform(rng, 0.5, o.max_blur_sigma);
    cv::GaussianBlur(gray, gray, cv::Size(), sigma, sigma, cv::BORDER_REFLECT);
  }
  if (o.max_noise_sigma > 0 && Chance(rng, p)) {
    cv::Mat noise(gray.size(), CV_32F);
    cv::RNG cvrng((*rng)());
    cvrng.fill(noise, cv::RNG::NORMAL, 0.0, Uniform(rng, 0, o.max_noise_sigma));
    gray += noise;
  }
  cv::Mat out;
  gray.convertTo(out, CV_8U);  // rounds and saturates to [0, 255]
  return out;
}

}  // namespace

double TexturedFraction(const cv::Mat& gray_u8, double texture_gradient) {
  cv::Mat f, gx, gy, mag;
  gray_u8.convertTo(f, CV_32F, 1.0 / 255.0);
  cv::Sobel(f, gx, CV_32F, 1, 0, 3, 1.0 / 8.0);
  cv::Sobel(f, gy, CV_32F, 0, 1, 3, 1.0 / 8.0);
  cv::magnitude(gx, gy, mag);
  return static_cast<double>(cv::countNonZero(mag > texture_gradient)) / mag.total();
}

bool GeneratePair(const cv::Mat& image, const PairGeneratorOptions& o, bool illumination_only,
                  std::mt19937_64* rng, TrainingPair* pair) {
  HDDNET_CHECK(!image.empty(), "GeneratePair: empty image");
  cv::Mat bgr;
  if (image.channels() == 1) {
    cv::cvtColor(image, bgr, cv::COLOR_GRAY2BGR);
  } else {
    HDDNET_CHECK(image.channels() == 3, "GeneratePair: image must have 1 or 3 channels");
    bgr = image;
  }
  HDDNET_CHECK(bgr.depth() == CV_8U, "GeneratePair: image must be 8-bit");
  // Each full image is divided by its own maximum, as the networks expect (Key.Net).
  cv::Mat full_gray;
  cv::cvtColor(bgr, full_gray, cv::COLOR_BGR2GRAY);
  double max_gray = 0;
  cv::minMaxLoc(full_gray, nullptr, &max_gray);
  const double gain = max_gray > 0 ? 255.0 / max_gray : 1.0;

  const int s = o.crop_size;
  const double half = (s - 1) / 2.0;  // crop centre, pixel-centre coordinates
  const double w_max = bgr.cols - 1, h_max = bgr.rows - 1;
  for (int attempt = 0; attempt < o.max_attempts; ++attempt) {
    // P maps centred destination coordinates to centred source coordinates.
    Homography p = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    if (!illumination_only) {
      // The extra draw only when enabled: the paper's configuration keeps its pairs.
      const double max_rot =
          o.large_rotation_fraction > 0 && Chance(rng, o.large_rotation_fraction)
              ? 180.0
              : o.max_rotation_deg;
      const double ang = Uniform(rng, -max_rot, max_rot) * M_PI / 180.0;
      const double sc = Uniform(rng, o.min_scale, o.max_scale);
      const double sk = Uniform(rng, -o.max_skew, o.max_skew);
      const Homography rot = {std::cos(ang), -std::sin(ang), 0, std::sin(ang), std::cos(ang), 0, 0, 0, 1};
      const Homography skew = {1, sk, 0, 0, 1, 0, 0, 0, 1};
      p = Multiply(skew, Multiply(Scaling(sc), rot));
      if (o.max_perspective > 0) {
        p[6] = Uniform(rng, -o.max_perspective, o.max_perspective) / s;
        p[7] = Uniform(rng, -o.max_perspective, o.max_perspective) / s;
      }
    }
    // Footprint of both crops around the common centre, in image pixels per unit step.
    double bx = half, by = half;
    bool finite = true;
    for (double cx : {-half, half})
      for (double cy : {-half, half}) {
        const double w = p[6] * cx + p[7] * cy + p[8];
        if (w < 0.1) finite = false;
        const cv::Point2d q = Apply(p, {cx, cy});
        bx = std::max(bx, std::abs(q.x));
        by = std::max(by, std::abs(q.y));
      }
    if (!finite) continue;
    const double step = std::min({1.0, w_max / (2 * bx), h_max / (2 * by)});
    if (step < o.min_source_step) continue;  // does not fit this image
    const double cx = Uniform(rng, step * bx, w_max - step * bx);
    const double cy = Uniform(rng, step * by, h_max - step * by);
    const Homography to_image = Multiply(Translation(cx, cy), Scaling(step));
    const Homography src_map = Multiply(to_image, Translation(-half, -half));
    const Homography dst_map = Multiply(to_image, Multiply(p, Translation(-half, -half)));

    cv::Mat src_bgr, dst_bgr, dst_source = bgr;
    // Local sampling step of the destination at its centre (|det| of the affine part).
    const double dst_step = step * std::sqrt(std::abs(p[0] * p[4] - p[1] * p[3]));
    if (o.antialias && dst_step > 1.0) {
      cv::GaussianBlur(bgr, dst_source, cv::Size(), 0.5 * std::sqrt(dst_step * dst_step - 1.0));
    }
    const int flags = cv::INTER_LINEAR | cv::WARP_INVERSE_MAP;
    cv::warpPerspective(bgr, src_bgr, ToMat(src_map), cv::Size(s, s), flags, cv::BORDER_REPLICATE);
    cv::warpPerspective(dst_source, dst_bgr, ToMat(dst_map), cv::Size(s, s), flags,
                        cv::BORDER_REPLICATE);
    if (gain != 1.0) {
      src_bgr.convertTo(src_bgr, CV_8UC3, gain);
      dst_bgr.convertTo(dst_bgr, CV_8UC3, gain);
    }
    cv::Mat src_gray, dst_gray;
    cv::cvtColor(src_bgr, src_gray, cv::COLOR_BGR2GRAY);
    if (o.photometric) {
      dst_gray = Photometric(dst_bgr, o, illumination_only, rng);
    } else {
      cv::cvtColor(dst_bgr, dst_gray, cv::COLOR_BGR2GRAY);
    }
    if (TexturedFraction(src_gray, o.texture_gradient) < o.min_textured_fraction ||
        TexturedFraction(dst_gray, o.texture_gradient) < o.min_textured_fraction) {
      continue;
    }
    pair->src = src_gray;
    pair->dst = dst_gray;
    pair->dst_to_src = Normalized(Multiply(Translation(half, half), Multiply(p, Translation(-half, -half))));
    pair->src_to_dst = Invert(pair->dst_to_src);
    pair->illumination_only = illumination_only;
    return true;
  }
  return false;
}

// ---------------------------------------------------------------------------
// Dataset

std::vector<ImageRoot> ParseImageRoots(const std::string& spec) {
  std::vector<ImageRoot> roots;
  std::stringstream in(spec);
  for (std::string entry; std::getline(in, entry, ';');) {
    ImageRoot root;
    root.dir = Trim(entry);
    // "@W" is a weight when W is digits (a folder's own '@' followed by a name stays).
    const size_t at = root.dir.rfind('@');
    const std::string w = at == std::string::npos ? "" : Trim(root.dir.substr(at + 1));
    if (!w.empty() && w.find_first_not_of("0123456789") == std::string::npos) {
      root.dir = Trim(root.dir.substr(0, at));
      HDDNET_CHECK(w.size() < 4 && std::stoi(w) >= 1, "data.data_dir '", spec, "': weight '", w,
                   "' of '", root.dir, "' is not an integer from 1 to 999");
      root.weight = std::stoi(w);
    }
    HDDNET_CHECK(!root.dir.empty(), "data.data_dir '", spec, "' has an empty folder entry");
    roots.push_back(root);
  }
  HDDNET_CHECK(!roots.empty(), "data.data_dir is empty");
  return roots;
}

namespace {

PairDataset GenerateFromFolder(const std::string& image_dir, const PairGeneratorOptions& options,
                               bool verbose) {
  Timer timer;
  PairDataset ds;
  ds.image_files = ListImageFiles(image_dir);
  ds.train.crop_size = ds.validation.crop_size = options.crop_size;
  const int n_files = static_cast<int>(ds.image_files.size());

  // Which images are used, and the split: one seeded permutation of the sorted list.
  std::vector<int> perm(n_files);
  std::iota(perm.begin(), perm.end(), 0);
  std::mt19937_64 split_rng(options.seed);
  std::shuffle(perm.begin(), perm.end(), split_rng);
  const int n_used = options.max_images > 0 ? std::min(options.max_images, n_files) : n_files;
  perm.resize(n_used);
  int n_val = static_cast<int>(std::lround(options.val_fraction * n_used));
  if (options.val_fraction > 0 && n_used >= 2) n_val = std::max(n_val, 1);
  n_val = std::min(n_val, n_used - 1);
  std::vector<char> is_val(n_files, 0), used(n_files, 0);
  for (int k = 0; k < n_used; ++k) {
    used[perm[k]] = 1;
    if (k < n_val) is_val[perm[k]] = 1;
  }

  int attempted = 0, rejected = 0;
  for (int i = 0; i < n_files; ++i) {
    if (!used[i]) continue;
    const std::string path = (fs::path(image_dir) / ds.image_files[i]).string();
    const cv::Mat image = cv::imread(path, cv::IMREAD_COLOR);
    HDDNET_CHECK(!image.empty(), "cannot read image '", path, "' (unreadable or not an image)");
    // Each image has its own generator: results do not depend on the other images.
    std::seed_seq seq{static_cast<uint32_t>(options.seed), static_cast<uint32_t>(options.seed >> 32),
                      static_cast<uint32_t>(i), 0x9a1u};
    std::mt19937_64 rng(seq);
    PairSet& set = is_val[i] ? ds.validation : ds.train;
    const int n = is_val[i] ? options.val_pairs_per_image : options.pairs_per_image;
    for (int k = 0; k < n; ++k) {
      TrainingPair pair;
      const bool illum = Uniform(&rng, 0, 1) < options.illumination_pair_fraction;
      ++attempted;
      if (GeneratePair(image, options, illum, &rng, &pair)) {
        set.Add(pair, i);
      } else {
        ++rejected;
      }
    }
  }
  HDDNET_CHECK(ds.train.size() > 0, "no training pair could be generated from the ", n_used,
               " images of '", image_dir, "': every crop was textureless or did not fit (crop_size ",
               options.crop_size, ", scales up to ", options.max_scale, ")");
  if (verbose) {
    std::cout << "Generated " << ds.train.size() << " training and " << ds.validation.size()
              << " validation pairs from " << n_used << " images of '" << image_dir << "' ("
              << rejected << " of " << attempted << " pairs rejected) in "
              << FormatDuration(timer.ElapsedSeconds()) << std::endl;
  }
  return ds;
}

}  // namespace

PairDataset GeneratePairDataset(const std::string& image_dir, const PairGeneratorOptions& options,
                                bool verbose) {
  options.Check();
  const std::vector<ImageRoot> roots = ParseImageRoots(image_dir);
  if (roots.size() == 1 && roots[0].weight == 1)
    return GenerateFromFolder(roots[0].dir, options, verbose);
  PairDataset ds;
  ds.train.crop_size = ds.validation.crop_size = options.crop_size;
  for (size_t k = 0; k < roots.size(); ++k) {
    // Each folder its own split and generators; the first folder's are those it has alone.
    PairGeneratorOptions o = options;
    o.seed = options.seed + k;
    o.pairs_per_image = options.pairs_per_image * roots[k].weight;
    const PairDataset part = GenerateFromFolder(roots[k].dir, o, verbose);
    const int offset = static_cast<int>(ds.image_files.size());
    for (const auto& f : part.image_files)
      ds.image_files.push_back((fs::path(roots[k].dir) / f).string());
    ds.train.Append(part.train, offset);
    ds.validation.Append(part.validation, offset);
  }
  return ds;
}

// ---------------------------------------------------------------------------
// Cache

namespace {

constexpr char kMagic[] = "HDDNETPAIRS\n";
constexpr uint32_t kCacheVersion = 1;

class HashingWriter {
 public:
  explicit HashingWriter(std::ofstream* out) : out_(out) {}
  void Write(const void* data, size_t n) {
    out_->write(static_cast<const char*>(data), static_cast<std::streamsize>(n));
    hash_.Update(data, n);
  }
  template <typename T>
  void Pod(const T& v) { Write(&v, sizeof(T)); }
  void String(const std::string& s) {
    Pod<uint64_t>(s.size());
    Write(s.data(), s.size());
  }
  uint64_t Digest() const { return hash_.Digest(); }

 private:
  std::ofstream* out_;
  Fnv1a64 hash_;
};

class HashingReader {
 public:
  explicit HashingReader(std::ifstream* in) : in_(in) {}
  bool Read(void* data, size_t n) {
    in_->read(static_cast<char*>(data), static_cast<std::streamsize>(n));
    if (static_cast<size_t>(in_->gcount()) != n) return false;
    hash_.Update(data, n);
    return true;
  }
  template <typename T>
  bool Pod(T* v) { return Read(v, sizeof(T)); }
  bool String(std::string* s, size_t max_size) {
    uint64_t n = 0;
    if (!Pod(&n) || n > max_size) return false;
    s->resize(n);
    return Read(s->data(), n);
  }
  uint64_t Digest() const { return hash_.Digest(); }

 private:
  std::ifstream* in_;
  Fnv1a64 hash_;
};

void WriteSet(HashingWriter* w, const PairSet& set) {
  const size_t n = static_cast<size_t>(set.crop_size) * set.crop_size;
  w->Pod<uint64_t>(set.size());
  for (size_t i = 0; i < set.size(); ++i) {
    w->Pod<int32_t>(set.image_index[i]);
    w->Pod<uint8_t>(set.illumination_only[i]);
    w->Write(set.dst_to_src[i].data(), sizeof(Homography));
    w->Write(set.src_to_dst[i].data(), sizeof(Homography));
  }
  w->Write(set.src.data(), n * set.size());
  w->Write(set.dst.data(), n * set.size());
}

bool ReadSet(HashingReader* r, int crop_size, PairSet* set) {
  uint64_t count = 0;
  if (!r->Pod(&count) || count > (1u << 26)) return false;
  set->crop_size = crop_size;
  set->image_index.resize(count);
  set->illumination_only.resize(count);
  set->dst_to_src.resize(count);
  set->src_to_dst.resize(count);
  for (size_t i = 0; i < count; ++i) {
    if (!r->Pod(&set->image_index[i]) || !r->Pod(&set->illumination_only[i]) ||
        !r->Read(set->dst_to_src[i].data(), sizeof(Homography)) ||
        !r->Read(set->src_to_dst[i].data(), sizeof(Homography))) {
      return false;
    }
  }
  const size_t n = static_cast<size_t>(crop_size) * crop_size * count;
  set->src.resize(n);
  set->dst.resize(n);
  return r->Read(set->src.data(), n) && r->Read(set->dst.data(), n);
}

}  // namespace

void WritePairCache(const std::string& path, const std::string& header_text,
                    const PairDataset& dataset) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    HDDNET_CHECK(out, "cannot write pair cache '", tmp, "'");
    HashingWriter w(&out);
    w.Write(kMagic, sizeof(kMagic) - 1);
    w.Pod<uint32_t>(kCacheVersion);
    w.String(header_text);
    w.Pod<int32_t>(dataset.train.crop_size);
    w.Pod<uint64_t>(dataset.image_files.size());
    for (const auto& f : dataset.image_files) w.String(f);
    WriteSet(&w, dataset.train);
    WriteSet(&w, dataset.validation);
    const uint64_t digest = w.Digest();
    out.write(reinterpret_cast<const char*>(&digest), sizeof(digest));
    out.flush();
    HDDNET_CHECK(out, "error writing pair cache '", tmp, "' (disk full?)");
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  HDDNET_CHECK(!ec, "cannot rename '", tmp, "' to '", path, "': ", ec.message());
}

CacheStatus ReadPairCache(const std::string& path, const std::string& expected_header_text,
                          PairDataset* dataset) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return CacheStatus::kMissing;
  HashingReader r(&in);
  char magic[sizeof(kMagic) - 1];
  uint32_t version = 0;
  if (!r.Read(magic, sizeof(magic)) || std::memcmp(magic, kMagic, sizeof(magic)) != 0 ||
      !r.Pod(&version)) {
    return CacheStatus::kCorrupt;
  }
  std::string header;
  if (version != kCacheVersion) return CacheStatus::kStale;
  if (!r.String(&header, 1 << 20)) return CacheStatus::kCorrupt;
  if (header != expected_header_text) return CacheStatus::kStale;
  PairDataset ds;
  int32_t crop = 0;
  uint64_t n_files = 0;
  if (!r.Pod(&crop) || crop <= 0 || crop > 4096 || !r.Pod(&n_files) || n_files > (1u << 24)) {
    return CacheStatus::kCorrupt;
  }
  ds.image_files.resize(n_files);
  for (auto& f : ds.image_files)
    if (!r.String(&f, 4096)) return CacheStatus::kCorrupt;
  if (!ReadSet(&r, crop, &ds.train) || !ReadSet(&r, crop, &ds.validation)) {
    return CacheStatus::kCorrupt;
  }
  const uint64_t digest = r.Digest();
  uint64_t stored = 0;
  in.read(reinterpret_cast<char*>(&stored), sizeof(stored));
  if (in.gcount() != sizeof(stored) || stored != digest) return CacheStatus::kCorrupt;
  ds.from_cache = true;
  *dataset = std::move(ds);
  return CacheStatus::kLoaded;
}

std::string PairCacheHeader(const std::string& image_dir, const PairGeneratorOptions& options) {
  const std::vector<ImageRoot> roots = ParseImageRoots(image_dir);
  std::string text = options.ToText();
  for (const ImageRoot& root : roots) {
    const std::vector<std::string> files = ListImageFiles(root.dir);
    Fnv1a64 h;
    for (const auto& f : files) {
      std::error_code ec;
      const auto size = fs::file_size(fs::path(root.dir) / f, ec);
      h.Update(f);
      h.Update(Msg(":", ec ? 0 : size, "\n"));
    }
    // One folder of weight 1: the header of the single-folder caches made before lists.
    if (roots.size() > 1 || root.weight != 1)
      text += Msg("image_root = ", root.dir, "\nimage_root_weight = ", root.weight, "\n");
    text += Msg("num_images = ", files.size(), "\nimage_list_hash = ", h.HexDigest(), "\n");
  }
  return text;
}

PairDataset LoadOrGeneratePairs(const std::string& image_dir, const PairGeneratorOptions& options,
                                const std::string& cache_path, bool verbose) {
  options.Check();
  if (cache_path.empty()) return GeneratePairDataset(image_dir, options, verbose);
  const std::string header = PairCacheHeader(image_dir, options);
  PairDataset ds;
  const CacheStatus status = ReadPairCache(cache_path, header, &ds);
  if (status == CacheStatus::kLoaded) {
    if (verbose) {
      std::cout << "Loaded " << ds.train.size() << " training and " << ds.validation.size()
                << " validation pairs from the cache '" << cache_path << "'" << std::endl;
    }
    return ds;
  }
  if (verbose && status != CacheStatus::kMissing) {
    std::cout << "Pair cache '" << cache_path << "' is "
              << (status == CacheStatus::kStale ? "for other options or images" : "corrupt")
              << ": regenerating" << std::endl;
  }
  ds = GeneratePairDataset(image_dir, options, verbose);
  const fs::path parent = fs::path(cache_path).parent_path();
  if (!parent.empty()) fs::create_directories(parent);
  WritePairCache(cache_path, header, ds);
  return ds;
}

}  // namespace hddnet::training
