#include "synth/texture.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "synth/random.h"
#include "util/error.h"

namespace hddnet {
namespace synth {
namespace {

// Smoothstep: C1-continuous blending, so the noise has no visible lattice creases.
inline float Smooth(float t) { return t * t * (3.0f - 2.0f * t); }

constexpr double kPi = 3.14159265358979323846;

// Sub-pixel drawing: OpenCV takes fixed-point coordinates with this many fractional bits.
constexpr int kShift = 4;
constexpr double kShiftScale = 1 << kShift;

cv::Point FixedPoint(double x, double y) {
  return cv::Point(static_cast<int>(std::lround(x * kShiftScale)),
                   static_cast<int>(std::lround(y * kShiftScale)));
}

cv::Scalar RandomColour(Random& rng, const cv::Vec3f& base) {
  cv::Vec3f target;
  const double kind = rng.Uniform();
  if (kind < 0.45) {
    for (int c = 0; c < 3; ++c) target[c] = static_cast<float>(rng.Uniform(0, 255));
  } else if (kind < 0.8) {
    // Near-black or near-white: the strongest corners.
    const float g = rng.Bernoulli(0.5) ? static_cast<float>(rng.Uniform(0, 50))
                                       : static_cast<float>(rng.Uniform(205, 255));
    for (int c = 0; c < 3; ++c) target[c] = g + static_cast<float>(rng.Uniform(-15, 15));
  } else {
    // A shade of the base colour: low-contrast structure.
    const float f = static_cast<float>(rng.Uniform(0.4, 1.6));
    for (int c = 0; c < 3; ++c) target[c] = base[c] * f;
  }
  // Contrast varies: blend towards the base colour by a random amount.
  const float alpha = static_cast<float>(rng.Uniform(0.35, 1.0));
  cv::Scalar out;
  for (int c = 0; c < 3; ++c) {
    out[c] = std::clamp(base[c] + alpha * (target[c] - base[c]), 0.0f, 255.0f);
  }
  return out;
}

}  // namespace

cv::Mat ValueNoise(int width, int height, uint32_t seed, double min_cell, double max_cell,
                   double persistence_exponent) {
  HDDNET_CHECK(width > 0 && height > 0, "ValueNoise: size must be positive, got ", width, "x",
               height);
  HDDNET_CHECK(min_cell > 0 && max_cell >= min_cell,
               "ValueNoise: need 0 < min_cell <= max_cell, got ", min_cell, " and ", max_cell);
  Random rng(seed);
  cv::Mat acc(height, width, CV_32FC3, cv::Scalar::all(0));
  double total_amplitude = 0;
  std::vector<int> ix(width);
  std::vector<float> tx(width);
  for (double cell = max_cell; cell >= min_cell * (1 - 1e-9); cell /= 2) {
    const float amplitude = static_cast<float>(std::pow(cell, persistence_exponent));
    total_amplitude += amplitude;
    // A random lattice offset per octave, so that lattice points of different octaves
    // do not coincide (that would leave a visible grid).
    const double ox = rng.Uniform(0, cell), oy = rng.Uniform(0, cell);
    const int gw = static_cast<int>((width + ox) / cell) + 2;
    const int gh = static_cast<int>((height + oy) / cell) + 2;
    std::vector<cv::Vec3f> lattice(static_cast<size_t>(gw) * gh);
    for (auto& v : lattice) {
      for (int c = 0; c < 3; ++c) v[c] = static_cast<float>(rng.Uniform(-1, 1));
    }
    for (int x = 0; x < width; ++x) {
      const double f = (x + 0.5 + ox) / cell;
      ix[x] = static_cast<int>(f);
      tx[x] = Smooth(static_cast<float>(f - ix[x]));
    }
    for (int y = 0; y < height; ++y) {
      const double f = (y + 0.5 + oy) / cell;
      const int iy = static_cast<int>(f);
      const float ty = Smooth(static_cast<float>(f - iy));
      const cv::Vec3f* row0 = &lattice[static_cast<size_t>(iy) * gw];
      const cv::Vec3f* row1 = row0 + gw;
      cv::Vec3f* out = acc.ptr<cv::Vec3f>(y);
      for (int x = 0; x < width; ++x) {
        const int i = ix[x];
        const float t = tx[x];
        for (int c = 0; c < 3; ++c) {
          const float top = row0[i][c] + t * (row0[i + 1][c] - row0[i][c]);
          const float bottom = row1[i][c] + t * (row1[i + 1][c] - row1[i][c]);
          out[x][c] += amplitude * (top + ty * (bottom - top));
        }
      }
    }
  }
  acc *= 1.0 / total_amplitude;
  return acc;
}

cv::Mat MakeTexture(int width, int height, uint32_t seed) {
  HDDNET_CHECK(width > 0 && height > 0, "MakeTexture: size must be positive, got ", width, "x",
               height);
  Random rng(seed);
  const int max_side = std::max(width, height), min_side = std::min(width, height);

  // 1. Base: a random mean colour modulated by multi-octave colour noise, with a grey
  // component shared by the channels so that the noise has luminance contrast.
  cv::Vec3f base;
  for (int c = 0; c < 3; ++c) base[c] = static_cast<float>(rng.Uniform(70, 185));
  const float colour_contrast = static_cast<float>(rng.Uniform(60, 120));
  const float grey_contrast = static_cast<float>(rng.Uniform(120, 220));
  const cv::Mat noise = ValueNoise(width, height, MixSeed(seed, 1), 4,
                                   std::max(4.0, max_side / 1.5), 0.8);
  cv::Mat img(height, width, CV_32FC3);
  for (int y = 0; y < height; ++y) {
    const cv::Vec3f* n = noise.ptr<cv::Vec3f>(y);
    cv::Vec3f* out = img.ptr<cv::Vec3f>(y);
    for (int x = 0; x < width; ++x) {
      const float grey = n[x][0] + n[x][1] + n[x][2];
      for (int c = 0; c < 3; ++c) {
        out[x][c] = base[c] + grey_contrast * grey / 3.0f + colour_contrast * n[x][c];
      }
    }
  }
  cv::Mat canvas;
  img.convertTo(canvas, CV_8UC3);

  // 2. Shapes, sizes log-uniform from a few pixels to a quarter of the image, drawn
  // largest first so that the small ones (most corners) stay on top.
  const int num_shapes = std::max(8, static_cast<int>(static_cast<double>(width) * height / 800));
  std::vector<double> sizes(num_shapes);
  const double max_size = std::max(6.0, min_side / 4.0);
  for (double& s : sizes) s = rng.LogUniform(2.5, max_size);
  std::sort(sizes.begin(), sizes.end(), std::greater<double>());
  for (const double size : sizes) {
    const double cx = rng.Uniform(-0.05, 1.05) * width, cy = rng.Uniform(-0.05, 1.05) * height;
    const cv::Scalar colour = RandomColour(rng, base);
    const double kind = rng.Uniform();
    const double angle = rng.Uniform(0, 2 * kPi);
    if (kind < 0.28) {  // ellipse
      const double aspect = rng.Uniform(0.3, 1.0);
      cv::ellipse(canvas, FixedPoint(cx, cy),
                  cv::Size(static_cast<int>(size * kShiftScale),
                           static_cast<int>(size * aspect * kShiftScale)),
                  angle * 180 / kPi, 0, 360, colour, cv::FILLED, cv::LINE_AA, kShift);
    } else if (kind < 0.5) {  // rotated rectangle
      const double aspect = rng.Uniform(0.25, 1.0);
      const double c = std::cos(angle), s = std::sin(angle);
      const double hx = size, hy = size * aspect;
      std::vector<cv::Point> pts;
      for (const auto& [u, v] : {std::pair{-1, -1}, {1, -1}, {1, 1}, {-1, 1}}) {
        pts.push_back(FixedPoint(cx + c * u * hx - s * v * hy, cy + s * u * hx + c * v * hy));
      }
      cv::fillConvexPoly(canvas, pts, colour, cv::LINE_AA, kShift);
    } else if (kind < 0.72) {  // star-shaped polygon, 3 to 7 vertices
      const int n = rng.UniformInt(3, 7);
      std::vector<double> angles(n);
      for (double& a : angles) a = rng.Uniform(0, 2 * kPi);
      std::sort(angles.begin(), angles.end());
      std::vector<cv::Point> pts;
      for (const double a : angles) {
        const double r = size * rng.Uniform(0.35, 1.0);
        pts.push_back(FixedPoint(cx + r * std::cos(a), cy + r * std::sin(a)));
      }
      cv::fillPoly(canvas, std::vector<std::vector<cv::Point>>{pts}, colour, cv::LINE_AA, kShift);
    } else if (kind < 0.85) {  // line segment
      const double dx = std::cos(angle) * size, dy = std::sin(angle) * size;
      const int thickness = rng.UniformInt(1, 4);
      cv::line(canvas, FixedPoint(cx - dx, cy - dy), FixedPoint(cx + dx, cy + dy), colour,
               thickness, cv::LINE_AA, kShift);
    } else {  // small dot: blob-like keypoints
      const double r = rng.Uniform(1.0, 3.5);
      cv::circle(canvas, FixedPoint(cx, cy), static_cast<int>(r * kShiftScale), colour,
                 cv::FILLED, cv::LINE_AA, kShift);
    }
  }

  // 3. Smooth shading (like uneven illumination) and a fine grain, so that no region is
  // perfectly flat: dense descriptors need some signal everywhere.
  const cv::Mat shading = ValueNoise(width, height, MixSeed(seed, 2),
                                     std::max(4.0, max_side / 16.0),
                                     std::max(4.0, max_side / 2.0), 1.0);
  const cv::Mat grain = ValueNoise(width, height, MixSeed(seed, 3), 2, 4, 0.0);
  cv::Mat out(height, width, CV_8UC3);
  const float shading_amplitude = static_cast<float>(rng.Uniform(0.5, 0.9));
  const float grain_amplitude = static_cast<float>(rng.Uniform(8, 16));
  for (int y = 0; y < height; ++y) {
    const cv::Vec3b* in = canvas.ptr<cv::Vec3b>(y);
    const cv::Vec3f* sh = shading.ptr<cv::Vec3f>(y);
    const cv::Vec3f* g = grain.ptr<cv::Vec3f>(y);
    cv::Vec3b* o = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < width; ++x) {
      const float gain = 1.0f + shading_amplitude * (sh[x][0] + sh[x][1] + sh[x][2]) / 3.0f;
      const float grey = grain_amplitude * (g[x][0] + g[x][1] + g[x][2]) / 3.0f;
      for (int c = 0; c < 3; ++c) o[x][c] = cv::saturate_cast<uchar>(in[x][c] * gain + grey);
    }
  }
  return out;
}

}  // namespace synth
}  // namespace hddnet
