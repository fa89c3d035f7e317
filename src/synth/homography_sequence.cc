#include "synth/homography_sequence.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <sstream>

#include <Eigen/LU>
#include <opencv2/imgcodecs.hpp>

#include "synth/random.h"
#include "synth/texture.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace synth {
namespace {

constexpr double kPi = 3.14159265358979323846;

Eigen::Matrix3d Translation(double tx, double ty) {
  Eigen::Matrix3d T = Eigen::Matrix3d::Identity();
  T(0, 2) = tx;
  T(1, 2) = ty;
  return T;
}

template <int C>
void WarpImpl(const cv::Mat& src, const Eigen::Matrix3d& Hinv, int S, cv::Mat* dst,
              cv::Mat* valid) {
  using Pixel = cv::Vec<uchar, C>;
  const double max_x = src.cols - 1.0, max_y = src.rows - 1.0;
  const float norm = 1.0f / (S * S);
  for (int v = 0; v < dst->rows; ++v) {
    Pixel* out = dst->ptr<Pixel>(v);
    uchar* ok = valid->ptr<uchar>(v);
    for (int u = 0; u < dst->cols; ++u) {
      float sum[C] = {};
      for (int j = 0; j < S; ++j) {
        // Pixel (u, v) covers [u-0.5, u+0.5) x [v-0.5, v+0.5) (origin at the first centre).
        const double y = v - 0.5 + (j + 0.5) / S;
        for (int i = 0; i < S; ++i) {
          const double x = u - 0.5 + (i + 0.5) / S;
          const double w = Hinv(2, 0) * x + Hinv(2, 1) * y + Hinv(2, 2);
          if (!(w > 1e-12)) continue;  // behind the horizon of the homography
          const double px = (Hinv(0, 0) * x + Hinv(0, 1) * y + Hinv(0, 2)) / w;
          const double py = (Hinv(1, 0) * x + Hinv(1, 1) * y + Hinv(1, 2)) / w;
          if (px < -0.5 || py < -0.5 || px > max_x + 0.5 || py > max_y + 0.5) continue;
          const double fx = std::clamp(px, 0.0, max_x), fy = std::clamp(py, 0.0, max_y);
          const int x0 = std::min(static_cast<int>(fx), src.cols - 1);
          const int y0 = std::min(static_cast<int>(fy), src.rows - 1);
          const int x1 = std::min(x0 + 1, src.cols - 1), y1 = std::min(y0 + 1, src.rows - 1);
          const float ax = static_cast<float>(fx - x0), ay = static_cast<float>(fy - y0);
          const Pixel* r0 = src.ptr<Pixel>(y0);
          const Pixel* r1 = src.ptr<Pixel>(y1);
          for (int c = 0; c < C; ++c) {
            const float top = r0[x0][c] + ax * (r0[x1][c] - r0[x0][c]);
            const float bottom = r1[x0][c] + ax * (r1[x1][c] - r1[x0][c]);
            sum[c] += top + ay * (bottom - top);
          }
        }
      }
      for (int c = 0; c < C; ++c) out[u][c] = cv::saturate_cast<uchar>(sum[c] * norm);
      // Valid where the pixel centre's pre-image lies inside src.
      const double w = Hinv(2, 0) * u + Hinv(2, 1) * v + Hinv(2, 2);
      const double px = (Hinv(0, 0) * u + Hinv(0, 1) * v + Hinv(0, 2)) / w;
      const double py = (Hinv(1, 0) * u + Hinv(1, 1) * v + Hinv(1, 2)) / w;
      ok[u] = (w > 1e-12 && px >= -0.5 && py >= -0.5 && px <= max_x + 0.5 && py <= max_y + 0.5)
                  ? 255
                  : 0;
    }
  }
}

// value = gain * value + offset with gain, offset drawn from `seed`.
void JitterBrightness(cv::Mat* image, uint32_t seed, double jitter) {
  if (jitter <= 0) return;
  Random rng(seed);
  const double gain = 1 + rng.Uniform(-1, 1) * jitter;
  const double offset = rng.Uniform(-40, 40) * jitter;
  image->convertTo(*image, -1, gain, offset);
}

std::string FormatHomography(const Eigen::Matrix3d& H) {
  std::ostringstream os;
  os << std::setprecision(17);
  for (int r = 0; r < 3; ++r) {
    os << H(r, 0) << ' ' << H(r, 1) << ' ' << H(r, 2) << '\n';
  }
  return os.str();
}

}  // namespace

void HomographyOptions::Check() const {
  HDDNET_CHECK(width >= 16 && height >= 16 && width <= 16384 && height <= 16384,
               "HomographyOptions: width and height must be in [16, 16384], got ", width, "x",
               height);
  HDDNET_CHECK(num_images >= 1, "HomographyOptions: num_images must be >= 1, got ", num_images);
  HDDNET_CHECK(max_rotation_degrees >= 0 && max_rotation_degrees <= 180,
               "HomographyOptions: max_rotation_degrees must be in [0, 180], got ",
               max_rotation_degrees);
  HDDNET_CHECK(max_scale_change >= 1 && max_scale_change <= 4,
               "HomographyOptions: max_scale_change must be in [1, 4], got ", max_scale_change);
  HDDNET_CHECK(max_anisotropy >= 1 && max_anisotropy <= 2,
               "HomographyOptions: max_anisotropy must be in [1, 2], got ", max_anisotropy);
  HDDNET_CHECK(max_perspective >= 0 && max_perspective <= 0.5,
               "HomographyOptions: max_perspective must be in [0, 0.5], got ", max_perspective);
  HDDNET_CHECK(max_translation >= 0 && max_translation <= 0.5,
               "HomographyOptions: max_translation must be in [0, 0.5], got ", max_translation);
  HDDNET_CHECK(brightness_jitter >= 0 && brightness_jitter < 0.5,
               "HomographyOptions: brightness_jitter must be in [0, 0.5), got ", brightness_jitter);
  HDDNET_CHECK(supersampling >= 1 && supersampling <= 8,
               "HomographyOptions: supersampling must be in [1, 8], got ", supersampling);
}

Eigen::Matrix3d RandomHomography(int width, int height, uint32_t seed, double difficulty,
                                 const HomographyOptions& options) {
  HDDNET_CHECK(width > 0 && height > 0, "RandomHomography: bad size ", width, "x", height);
  HDDNET_CHECK(difficulty >= 0 && difficulty <= 1,
               "RandomHomography: difficulty must be in [0, 1], got ", difficulty);
  Random rng(seed);
  const double d = difficulty;
  const double theta = rng.Uniform(-1, 1) * options.max_rotation_degrees * d * kPi / 180;
  const double scale = std::exp(rng.Uniform(-1, 1) * std::log(options.max_scale_change) * d);
  const double aniso = std::exp(rng.Uniform(-1, 1) * std::log(options.max_anisotropy) * d);
  const double p1 = rng.Uniform(-1, 1) * options.max_perspective * d / (width / 2.0);
  const double p2 = rng.Uniform(-1, 1) * options.max_perspective * d / (height / 2.0);
  const double tx = rng.Uniform(-1, 1) * options.max_translation * d * width;
  const double ty = rng.Uniform(-1, 1) * options.max_translation * d * height;

  Eigen::Matrix3d A = Eigen::Matrix3d::Identity();
  const double c = std::cos(theta), s = std::sin(theta);
  const double sx = scale * aniso, sy = scale / aniso;
  A(0, 0) = c * sx;
  A(0, 1) = -s * sy;
  A(1, 0) = s * sx;
  A(1, 1) = c * sy;
  Eigen::Matrix3d P = Eigen::Matrix3d::Identity();
  P(2, 0) = p1;
  P(2, 1) = p2;
  // About the image centre, so that the warp keeps the content in view.
  const double cx = (width - 1) / 2.0, cy = (height - 1) / 2.0;
  Eigen::Matrix3d H = Translation(cx + tx, cy + ty) * A * P * Translation(-cx, -cy);
  return H / H(2, 2);
}

cv::Mat WarpPerspective(const cv::Mat& src, const Eigen::Matrix3d& H, cv::Size dst_size,
                        int supersampling, cv::Mat* valid) {
  HDDNET_CHECK(!src.empty() && (src.type() == CV_8UC1 || src.type() == CV_8UC3),
               "WarpPerspective: source must be a non-empty CV_8UC1 or CV_8UC3 image");
  HDDNET_CHECK(dst_size.width > 0 && dst_size.height > 0, "WarpPerspective: bad size ",
               dst_size.width, "x", dst_size.height);
  HDDNET_CHECK(supersampling >= 1, "WarpPerspective: supersampling must be >= 1, got ",
               supersampling);
  const Eigen::FullPivLU<Eigen::Matrix3d> lu(H);
  HDDNET_CHECK(lu.isInvertible(), "WarpPerspective: the homography is singular");
  const Eigen::Matrix3d Hinv = lu.inverse();
  cv::Mat dst(dst_size, src.type());
  cv::Mat mask(dst_size, CV_8U);
  if (src.channels() == 1) {
    WarpImpl<1>(src, Hinv, supersampling, &dst, &mask);
  } else {
    WarpImpl<3>(src, Hinv, supersampling, &dst, &mask);
  }
  if (valid) *valid = mask;
  return dst;
}

HomographySequence MakeHomographySequence(const cv::Mat& canvas,
                                          const HomographyOptions& options) {
  options.Check();
  HDDNET_CHECK(canvas.type() == CV_8UC3 && canvas.cols >= options.width &&
                   canvas.rows >= options.height,
               "MakeHomographySequence: the canvas must be CV_8UC3 and at least ", options.width,
               "x", options.height, ", got ", canvas.cols, "x", canvas.rows);
  const int ox = (canvas.cols - options.width) / 2, oy = (canvas.rows - options.height) / 2;
  HomographySequence seq;
  seq.images.push_back(canvas(cv::Rect(ox, oy, options.width, options.height)).clone());
  seq.H.push_back(Eigen::Matrix3d::Identity());
  const cv::Size size(options.width, options.height);
  for (int k = 2; k <= options.num_images; ++k) {
    const double difficulty =
        options.num_images <= 2 ? 1.0 : 0.4 + 0.6 * (k - 2) / (options.num_images - 2.0);
    const Eigen::Matrix3d H =
        RandomHomography(options.width, options.height, MixSeed(options.seed, k), difficulty,
                         options);
    // Canvas coordinates are image-1 coordinates shifted by (ox, oy).
    cv::Mat image = WarpPerspective(canvas, H * Translation(-ox, -oy), size,
                                    options.supersampling);
    JitterBrightness(&image, MixSeed(options.seed, 1000 + k), options.brightness_jitter);
    seq.images.push_back(image);
    seq.H.push_back(H);
  }
  return seq;
}

HomographySequence MakeHomographySequence(const HomographyOptions& options) {
  options.Check();
  // A margin of half the longer side on each side covers the pre-images of the warps.
  const int margin = std::max(options.width, options.height) / 2;
  const cv::Mat canvas =
      MakeTexture(options.width + 2 * margin, options.height + 2 * margin, options.seed);
  return MakeHomographySequence(canvas, options);
}

HomographyPair MakeHomographyPair(const cv::Mat& image, uint32_t seed, double difficulty,
                                  const HomographyOptions& options) {
  options.Check();
  HDDNET_CHECK(!image.empty() && (image.type() == CV_8UC1 || image.type() == CV_8UC3),
               "MakeHomographyPair: the image must be a non-empty CV_8UC1 or CV_8UC3 image");
  HomographyPair pair;
  pair.image1 = image.clone();
  pair.H = RandomHomography(image.cols, image.rows, seed, difficulty, options);
  pair.image2 = WarpPerspective(image, pair.H, image.size(), options.supersampling, &pair.valid2);
  JitterBrightness(&pair.image2, MixSeed(seed, 1), options.brightness_jitter);
  pair.image2.setTo(0, pair.valid2 == 0);  // keep "black outside" exact after the offset
  return pair;
}

void WriteHomographySequence(const std::string& dir, const HomographySequence& sequence) {
  namespace fs = std::filesystem;
  HDDNET_CHECK(!sequence.images.empty() && sequence.images.size() == sequence.H.size(),
               "WriteHomographySequence: need as many homographies as images (",
               sequence.images.size(), " images, ", sequence.H.size(), " homographies)");
  std::error_code ec;
  fs::create_directories(dir, ec);
  HDDNET_CHECK(!ec, "WriteHomographySequence: cannot create folder '", dir, "': ", ec.message());
  for (size_t k = 0; k < sequence.images.size(); ++k) {
    const std::string path = (fs::path(dir) / (std::to_string(k + 1) + ".ppm")).string();
    HDDNET_CHECK(cv::imwrite(path, sequence.images[k]), "WriteHomographySequence: cannot write '",
                 path, "'");
    if (k == 0) continue;
    WriteFileAtomic((fs::path(dir) / ("H_1_" + std::to_string(k + 1))).string(),
                    FormatHomography(sequence.H[k]));
  }
}

void WriteHomographySequence(const std::string& dir, int width, int height, uint32_t seed,
                             int num_images) {
  HomographyOptions options;
  options.width = width;
  options.height = height;
  options.seed = seed;
  options.num_images = num_images;
  WriteHomographySequence(dir, MakeHomographySequence(options));
}

Eigen::Matrix3d ReadHomographyFile(const std::string& path) {
  std::istringstream in(ReadFileToString(path));
  Eigen::Matrix3d H;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      HDDNET_CHECK(in >> H(r, c), "file '", path, "': expected 9 numbers (a 3x3 homography)");
    }
  }
  std::string extra;
  HDDNET_CHECK(!(in >> extra), "file '", path, "': unexpected '", extra, "' after 9 numbers");
  return H;
}

}  // namespace synth
}  // namespace hddnet
