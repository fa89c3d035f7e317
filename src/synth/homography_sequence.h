#pragma once
// Synthetic homography sequences in HPatches layout, and single warped pairs, with exact
// ground-truth homographies: for testing evaluation tools and for the trainer's tests.
//
// Convention (OpenCV's, as in HPatches files): pixel coordinates with the origin at the
// centre of the first pixel; H maps a point of image 1 to image k: x_k ~ H * (x_1, y_1, 1).
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

namespace hddnet {
namespace synth {

struct HomographyOptions {
  int width = 640, height = 480;
  int num_images = 6;  // including the reference image 1
  uint32_t seed = 1;
  // Magnitudes of the hardest warp; image k of N gets a fraction rising from 0.4 to 1,
  // so that difficulty grows along the sequence as in HPatches.
  double max_rotation_degrees = 25;
  double max_scale_change = 1.35;   // zoom by a factor in [1/x, x]
  double max_anisotropy = 1.1;      // aspect change in [1/x, x]
  double max_perspective = 0.15;    // relative change of scale from the centre to an edge
  double max_translation = 0.06;    // fraction of the image size
  double brightness_jitter = 0.1;   // gain in [1-x, 1+x] and offset in [-40x, 40x]
  int supersampling = 2;            // antialiasing of the warps (samples per axis)

  void Check() const;
};

struct HomographySequence {
  std::vector<cv::Mat> images;     // CV_8UC3; images[0] is the reference ("1.ppm")
  std::vector<Eigen::Matrix3d> H;  // H[k] maps images[0] to images[k]; H[0] = I; H(2,2) = 1
};

struct HomographyPair {
  cv::Mat image1, image2;
  Eigen::Matrix3d H;  // maps image1 to image2, H(2,2) = 1
  cv::Mat valid2;     // CV_8U, 255 where image2 sees image1 (elsewhere image2 is black)
};

// A random homography of the given difficulty in [0, 1] for a width x height image:
// rotation, zoom, anisotropy and perspective about the image centre, and a translation.
Eigen::Matrix3d RandomHomography(int width, int height, uint32_t seed, double difficulty,
                                 const HomographyOptions& options);

// dst(H x) = src(x): bilinear, `supersampling`^2 samples per destination pixel, black
// where the pre-image falls outside src; `valid` (optional) gets 255 where it does not.
// src is CV_8UC1 or CV_8UC3.
cv::Mat WarpPerspective(const cv::Mat& src, const Eigen::Matrix3d& H, cv::Size dst_size,
                        int supersampling = 2, cv::Mat* valid = nullptr);

// Image 1 is MakeTexture content; images 2..N are warps of it. The warps sample a larger
// texture of which image 1 is the centre, so that they have no black borders.
HomographySequence MakeHomographySequence(const HomographyOptions& options);
// The same from a given canvas: image 1 is the centered width x height crop of `canvas`
// (which must be at least that large) and the warps sample the whole canvas.
HomographySequence MakeHomographySequence(const cv::Mat& canvas, const HomographyOptions& options);

// A pair from any image (e.g. a natural photo): image2 is image1 warped by a random
// homography of the given difficulty, same size, black outside, with photometric jitter.
HomographyPair MakeHomographyPair(const cv::Mat& image, uint32_t seed, double difficulty,
                                  const HomographyOptions& options = HomographyOptions());

// HPatches layout: dir/1.ppm .. dir/N.ppm and dir/H_1_2 .. dir/H_1_N (3 rows of 3 numbers).
// Creates dir; throws Error naming the file that could not be written.
void WriteHomographySequence(const std::string& dir, const HomographySequence& sequence);
void WriteHomographySequence(const std::string& dir, int width, int height, uint32_t seed,
                             int num_images = 6);
// Reads an HPatches H_1_k file (9 numbers); throws Error naming the file.
Eigen::Matrix3d ReadHomographyFile(const std::string& path);

}  // namespace synth
}  // namespace hddnet
