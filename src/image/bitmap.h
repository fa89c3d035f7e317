#pragma once
// Image input as COLMAP 3.8's ImageReader sees it: the pixels as stored in the file
// (no EXIF rotation), plus the EXIF focal length that seeds the camera prior.
#include <opencv2/core.hpp>

#include <cstdint>
#include <string>

namespace hddnet {

struct Bitmap {
  // As decoded: CV_8U or CV_16U, 1 or 3 channels, BGR channel order (OpenCV's).
  cv::Mat image;
  std::string path;

  int width() const { return image.cols; }
  int height() const { return image.rows; }
};

// The most pixels ReadBitmap decodes (16384 x 16384; a 260-megapixel photo still fits).
// JPEG, PNG, PNM and BMP files that declare more are refused before decoding; other
// formats (TIFF, WebP, ...) are bounded by OpenCV's own limit (2^30 pixels).
constexpr uint64_t kMaxImagePixels = uint64_t{1} << 28;

// Reads an image file. By default the EXIF orientation tag is ignored, as COLMAP 3.8
// does (FreeImage_Load does not rotate), so that keypoints and the database's
// width/height agree with stock COLMAP. With apply_exif_orientation the image is
// rotated/flipped by ReadExifOrientation() (JPEG EXIF only).
// An alpha channel is dropped; gray+alpha becomes gray.
// Throws Error naming the file and the problem: missing file, directory, empty file,
// truncated JPEG (no EOI marker) or PNG (no IEND chunk), not a decodable image,
// zero-size image, unsupported pixel type (e.g. float TIFF).
Bitmap ReadBitmap(const std::string& path, bool apply_exif_orientation = false);

// CV_32FC1 gray in [0, 1]: 8-bit / 255, 16-bit / 65535. Colour is converted with
// OpenCV's COLOR_BGR2GRAY (0.299 R + 0.587 G + 0.114 B) at the image's own integer
// depth, i.e. rounded there exactly as cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) does in the
// Python releases of Key.Net/HDD-Net. (Their further division by the image maximum is
// part of the networks' input stage, not done here.)
cv::Mat ToGrayFloat(const Bitmap& bitmap);

// COLMAP 3.8's Bitmap::ExifFocalLength, in pixels, for an image of width x height:
//  1. FocalLengthIn35mmFilm > 0:  focal = f35 / 35 * max(width, height).
//  2. Else FocalLength (mm) with PixelXDimension, FocalPlaneXResolution and
//     FocalPlaneResolutionUnit (inches or cm only):
//       ccd_width = PixelXDimension / FocalPlaneXResolution          (in the unit)
//       focal = f_mm / (ccd_width * {25.4 | 10}) * max(width, height)
// COLMAP reads these through FreeImage's tag strings, which prints FocalLength as
// "%.1f mm": f_mm is rounded to 0.1 mm here too. (Checked against the Debian colmap
// 3.8 binary, whose cameras table agrees with this function; see bitmap_test.cc.)
// Not mirrored: (a) COLMAP first looks Make/Model up in its camera sensor-width
// database (focal = f_mm / sensor_width * max_size) before step 2; we have no such
// database, so for cameras in it COLMAP may find a focal where we return false or a
// different one. (b) A zero FocalPlaneXResolution numerator: COLMAP divides by it and
// reports a focal of 0; we return false.
// Only JPEG EXIF (APP1) is read (libexif). Returns false when nothing usable.
bool ReadExifFocalLength(const std::string& path, int width, int height, double* focal_px);

// The EXIF Orientation tag (IFD0) of a JPEG, 1..8; 1 when absent or invalid.
int ReadExifOrientation(const std::string& path);

// Turns an image stored with EXIF orientation `orientation` (1..8) upright, with the
// same transforms OpenCV's imread applies. 5..8 swap width and height.
cv::Mat ApplyExifOrientation(const cv::Mat& image, int orientation);

}  // namespace hddnet
