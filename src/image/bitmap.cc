#include "image/bitmap.h"

#include <libexif/exif-data.h>
#include <libexif/exif-loader.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace {

// ---------------------------------------------------------------------------
// Truncation checks. OpenCV decodes a cut-off JPEG into a partly grey image with only
// a warning on stderr, and libpng may do similar; so the container structure is
// checked before decoding. Both walks skip over segments/chunks by their lengths, so
// an EOI inside an embedded EXIF thumbnail does not count and trailing junk after the
// real end is accepted.

bool IsJpeg(const std::string& d) {
  return d.size() >= 3 && static_cast<unsigned char>(d[0]) == 0xFF &&
         static_cast<unsigned char>(d[1]) == 0xD8 && static_cast<unsigned char>(d[2]) == 0xFF;
}

bool IsPng(const std::string& d) {
  static const char kSig[8] = {'\x89', 'P', 'N', 'G', '\r', '\n', '\x1a', '\n'};
  return d.size() >= 8 && std::memcmp(d.data(), kSig, 8) == 0;
}

// True if the marker structure reaches an EOI (0xFFD9) outside any segment.
bool JpegReachesEoi(const std::string& d) {
  const auto* p = reinterpret_cast<const unsigned char*>(d.data());
  const size_t n = d.size();
  size_t pos = 2;  // after SOI
  while (pos < n) {
    if (p[pos] != 0xFF) {  // stray bytes between segments: libjpeg skips them too
      const void* ff = std::memchr(p + pos, 0xFF, n - pos);
      if (ff == nullptr) return false;
      pos = static_cast<const unsigned char*>(ff) - p;
    }
    while (pos < n && p[pos] == 0xFF) ++pos;  // fill bytes
    if (pos >= n) return false;
    const unsigned char marker = p[pos++];
    if (marker == 0xD9) return true;
    if (marker == 0xD8 || marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) continue;
    if (pos + 2 > n) return false;
    const size_t len = (static_cast<size_t>(p[pos]) << 8) | p[pos + 1];
    if (len < 2 || pos + len > n) return false;
    pos += len;
    if (marker == 0xDA) {
      // Entropy-coded data: runs until a marker that is neither a stuffed 0xFF00 nor
      // a restart marker.
      while (true) {
        const void* ff = std::memchr(p + pos, 0xFF, n - pos);
        if (ff == nullptr) return false;
        pos = static_cast<const unsigned char*>(ff) - p;
        if (pos + 1 >= n) return false;
        const unsigned char next = p[pos + 1];
        if (next == 0x00 || (next >= 0xD0 && next <= 0xD7)) {
          pos += 2;
        } else if (next == 0xFF) {
          pos += 1;
        } else {
          break;  // a real marker (EOI, or DHT/SOS of a progressive JPEG)
        }
      }
    }
  }
  return false;
}

uint32_t ReadBe32(const unsigned char* p) {
  return (uint32_t(p[0]) << 24) | (uint32_t(p[1]) << 16) | (uint32_t(p[2]) << 8) | p[3];
}

// True if the chunk sequence reaches IEND.
bool PngReachesIend(const std::string& d) {
  const auto* p = reinterpret_cast<const unsigned char*>(d.data());
  const size_t n = d.size();
  size_t pos = 8;
  while (pos + 12 <= n) {
    const size_t len = ReadBe32(p + pos);
    if (std::memcmp(p + pos + 4, "IEND", 4) == 0) return true;
    if (len > n - pos - 12) return false;
    pos += 12 + len;  // length, type, data, CRC
  }
  return false;
}

// The frame size a JPEG declares in its first SOF segment; false when none is found.
bool JpegDeclaredSize(const std::string& d, uint64_t* width, uint64_t* height) {
  const auto* p = reinterpret_cast<const unsigned char*>(d.data());
  const size_t n = d.size();
  size_t pos = 2;
  while (pos + 4 <= n) {
    if (p[pos] != 0xFF) return false;
    const unsigned char marker = p[pos + 1];
    if (marker == 0xFF) {
      ++pos;
      continue;
    }
    if (marker == 0xD8 || marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) {
      pos += 2;
      continue;
    }
    const size_t len = (static_cast<size_t>(p[pos + 2]) << 8) | p[pos + 3];
    const bool sof = marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 &&
                     marker != 0xCC;
    if (sof) {
      if (pos + 9 > n) return false;
      *height = (static_cast<uint64_t>(p[pos + 5]) << 8) | p[pos + 6];
      *width = (static_cast<uint64_t>(p[pos + 7]) << 8) | p[pos + 8];
      return true;
    }
    if (marker == 0xDA || len < 2) return false;  // scan data before any frame header
    pos += 2 + len;
  }
  return false;
}

// The size a PNM (P1..P6) header declares: magic, then width and height as decimal
// tokens separated by whitespace, '#' comments running to the end of their line.
bool PnmDeclaredSize(const std::string& d, uint64_t* width, uint64_t* height) {
  if (d.size() < 3 || d[0] != 'P' || d[1] < '1' || d[1] > '6') return false;
  size_t pos = 2;
  uint64_t values[2] = {0, 0};
  for (uint64_t& v : values) {
    while (pos < d.size() && (std::isspace(static_cast<unsigned char>(d[pos])) || d[pos] == '#')) {
      if (d[pos] == '#') {
        while (pos < d.size() && d[pos] != '\n') ++pos;
      } else {
        ++pos;
      }
    }
    if (pos >= d.size() || !std::isdigit(static_cast<unsigned char>(d[pos]))) return false;
    for (int digits = 0; pos < d.size() && std::isdigit(static_cast<unsigned char>(d[pos])); ++pos) {
      if (++digits > 12) return false;  // far beyond any limit; no overflow
      v = v * 10 + static_cast<uint64_t>(d[pos] - '0');
    }
  }
  *width = values[0];
  *height = values[1];
  return true;
}

// The size a BMP declares (BITMAPINFOHEADER and later: int32 width and height at 18, 22;
// a negative height means top-down).
bool BmpDeclaredSize(const std::string& d, uint64_t* width, uint64_t* height) {
  if (d.size() < 26 || d[0] != 'B' || d[1] != 'M') return false;
  int32_t w, h;
  std::memcpy(&w, d.data() + 18, 4);
  std::memcpy(&h, d.data() + 22, 4);
  *width = static_cast<uint64_t>(std::abs(static_cast<int64_t>(w)));
  *height = static_cast<uint64_t>(std::abs(static_cast<int64_t>(h)));
  return true;
}

// ---------------------------------------------------------------------------
// EXIF through libexif.

struct ExifDataUnref {
  void operator()(ExifData* d) const { exif_data_unref(d); }
};
using ExifPtr = std::unique_ptr<ExifData, ExifDataUnref>;

ExifPtr LoadExif(const std::string& path) {
  ExifLoader* loader = exif_loader_new();
  if (loader == nullptr) return nullptr;
  exif_loader_write_file(loader, path.c_str());  // silently does nothing if unreadable
  const unsigned char* buf = nullptr;
  unsigned int size = 0;
  exif_loader_get_buf(loader, &buf, &size);
  ExifPtr data;
  if (buf != nullptr && size > 0) {
    data.reset(exif_data_new());
    if (data) {
      // FOLLOW_SPECIFICATION would "fix" the data on load by inventing mandatory
      // tags with default values; we want only what the file says.
      exif_data_unset_option(data.get(), EXIF_DATA_OPTION_FOLLOW_SPECIFICATION);
      exif_data_load_data(data.get(), buf, size);
    }
  }
  exif_loader_unref(loader);
  return data;
}

const ExifEntry* FindEntry(const ExifData* data, ExifIfd ifd, ExifTag tag) {
  if (data == nullptr || data->ifd[ifd] == nullptr) return nullptr;
  const ExifEntry* e = exif_content_get_entry(data->ifd[ifd], tag);
  if (e == nullptr || e->data == nullptr || e->components < 1) return nullptr;
  return e;
}

// First value of an integer tag (SHORT or LONG).
bool GetUnsigned(const ExifData* data, const ExifEntry* e, uint32_t* value) {
  if (e == nullptr) return false;
  const ExifByteOrder order = exif_data_get_byte_order(const_cast<ExifData*>(data));
  if (e->format == EXIF_FORMAT_SHORT && e->size >= 2) {
    *value = exif_get_short(e->data, order);
    return true;
  }
  if (e->format == EXIF_FORMAT_LONG && e->size >= 4) {
    *value = exif_get_long(e->data, order);
    return true;
  }
  return false;
}

bool GetRational(const ExifData* data, const ExifEntry* e, int64_t* num, int64_t* den) {
  if (e == nullptr || e->size < 8) return false;
  const ExifByteOrder order = exif_data_get_byte_order(const_cast<ExifData*>(data));
  if (e->format == EXIF_FORMAT_RATIONAL) {
    const ExifRational r = exif_get_rational(e->data, order);
    *num = r.numerator;
    *den = r.denominator;
    return true;
  }
  if (e->format == EXIF_FORMAT_SRATIONAL) {
    const ExifSRational r = exif_get_srational(e->data, order);
    *num = r.numerator;
    *den = r.denominator;
    return true;
  }
  return false;
}

}  // namespace

Bitmap ReadBitmap(const std::string& path, bool apply_exif_orientation) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);
  HDDNET_CHECK(fs::exists(status), "image file '", path, "' does not exist");
  HDDNET_CHECK(!fs::is_directory(status), "image file '", path,
               "' is a directory, not an image");
  const std::string data = ReadFileToString(path);
  HDDNET_CHECK(!data.empty(), "image file '", path, "' is empty (0 bytes)");
  HDDNET_CHECK(data.size() < static_cast<size_t>(std::numeric_limits<int>::max()),
               "image file '", path, "' is too large (", data.size(), " bytes)");

  // A few bytes can declare a huge image, which the decoder allocates before finding the
  // data missing (a 20000 x 20000 16-bit PNG of 100 bytes took 17 s and 2.4 GB of address
  // space): the declared size is checked first.
  auto check_declared = [&](uint64_t w, uint64_t h) {
    HDDNET_CHECK(w * h <= kMaxImagePixels, "image file '", path, "' declares ", w, "x", h,
                 " pixels, more than the ", kMaxImagePixels, " this reader decodes");
  };
  if (IsJpeg(data)) {
    HDDNET_CHECK(JpegReachesEoi(data), "image file '", path,
                 "' is truncated or corrupt: JPEG without end-of-image marker (0xFFD9)");
    uint64_t w = 0, h = 0;
    if (JpegDeclaredSize(data, &w, &h)) check_declared(w, h);
  } else if (IsPng(data)) {
    HDDNET_CHECK(PngReachesIend(data), "image file '", path,
                 "' is truncated or corrupt: PNG without IEND chunk");
    // libpng refuses a 0-pixel IHDR; say so rather than "not decodable".
    const auto* p = reinterpret_cast<const unsigned char*>(data.data());
    HDDNET_CHECK(data.size() < 24 || std::memcmp(p + 12, "IHDR", 4) != 0 ||
                     (ReadBe32(p + 16) > 0 && ReadBe32(p + 20) > 0),
                 "image file '", path, "' has a zero-size image (", ReadBe32(p + 16), "x",
                 ReadBe32(p + 20), ")");
    if (data.size() >= 24 && std::memcmp(p + 12, "IHDR", 4) == 0)
      check_declared(ReadBe32(p + 16), ReadBe32(p + 20));
  } else {
    uint64_t w = 0, h = 0;
    if (PnmDeclaredSize(data, &w, &h) || BmpDeclaredSize(data, &w, &h)) check_declared(w, h);
  }

  cv::Mat image;
  try {
    const cv::Mat buffer(1, static_cast<int>(data.size()), CV_8UC1,
                         const_cast<char*>(data.data()));
    // IMREAD_UNCHANGED keeps 16-bit depth and never applies EXIF orientation.
    image = cv::imdecode(buffer, cv::IMREAD_UNCHANGED | cv::IMREAD_IGNORE_ORIENTATION);
  } catch (const cv::Exception& e) {
    throw Error(Msg("image file '", path, "' is not a decodable image (OpenCV: ", e.what(), ")"));
  }
  HDDNET_CHECK(!image.empty(), "image file '", path, "' is not a decodable image");
  HDDNET_CHECK(image.rows > 0 && image.cols > 0, "image file '", path,
               "' decoded to a zero-size image (", image.cols, "x", image.rows, ")");
  HDDNET_CHECK(image.depth() == CV_8U || image.depth() == CV_16U, "image file '", path,
               "': unsupported pixel type (only 8-bit and 16-bit images are supported)");

  switch (image.channels()) {
    case 1:
    case 3:
      break;
    case 4:
      cv::cvtColor(image, image, cv::COLOR_BGRA2BGR);
      break;
    case 2: {  // gray + alpha
      cv::Mat gray;
      cv::extractChannel(image, gray, 0);
      image = gray;
      break;
    }
    default:
      throw Error(Msg("image file '", path, "': unsupported number of channels (",
                      image.channels(), ")"));
  }

  if (apply_exif_orientation) {
    image = ApplyExifOrientation(image, ReadExifOrientation(path));
  }

  Bitmap bitmap;
  bitmap.image = image;
  bitmap.path = path;
  return bitmap;
}

cv::Mat ToGrayFloat(const Bitmap& bitmap) {
  const cv::Mat& image = bitmap.image;
  HDDNET_CHECK(!image.empty(), "image '", bitmap.path, "' is empty");
  HDDNET_CHECK(image.depth() == CV_8U || image.depth() == CV_16U, "image '", bitmap.path,
               "': unsupported pixel type (only 8-bit and 16-bit images are supported)");
  cv::Mat gray;
  switch (image.channels()) {
    case 1:
      gray = image;
      break;
    case 3:
      cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
      break;
    case 4:
      cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
      break;
    case 2:
      cv::extractChannel(image, gray, 0);
      break;
    default:
      throw Error(Msg("image '", bitmap.path, "': unsupported number of channels (",
                      image.channels(), ")"));
  }
  const double scale = image.depth() == CV_8U ? 1.0 / 255.0 : 1.0 / 65535.0;
  cv::Mat out;
  gray.convertTo(out, CV_32F, scale);
  return out;
}

bool ReadExifFocalLength(const std::string& path, int width, int height, double* focal_px) {
  const ExifPtr exif = LoadExif(path);
  if (!exif) return false;
  const ExifData* d = exif.get();
  const double max_size = std::max(width, height);

  // 1. 35 mm equivalent focal length.
  uint32_t f35 = 0;
  if (GetUnsigned(d, FindEntry(d, EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM), &f35) &&
      f35 > 0) {
    *focal_px = f35 / 35.0 * max_size;
    return true;
  }

  // 2. Focal length in mm plus the focal plane resolution.
  int64_t fnum = 0, fden = 0;
  if (!GetRational(d, FindEntry(d, EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH), &fnum, &fden)) {
    return false;
  }
  // FreeImage prints FocalLength as "%.1f mm" and COLMAP parses that string back.
  char text[64];
  std::snprintf(text, sizeof(text), "%.1f", fden != 0 ? double(fnum) / double(fden) : 0.0);
  const double focal_mm = std::strtod(text, nullptr);

  // (COLMAP's Make/Model sensor-width database lookup would come here; not mirrored.)

  uint32_t pixel_x_dim = 0, unit = 0;
  int64_t xnum = 0, xden = 0;
  if (!GetUnsigned(d, FindEntry(d, EXIF_IFD_EXIF, EXIF_TAG_PIXEL_X_DIMENSION), &pixel_x_dim) ||
      !GetRational(d, FindEntry(d, EXIF_IFD_EXIF, EXIF_TAG_FOCAL_PLANE_X_RESOLUTION), &xnum,
                   &xden) ||
      !GetUnsigned(d, FindEntry(d, EXIF_IFD_EXIF, EXIF_TAG_FOCAL_PLANE_RESOLUTION_UNIT),
                   &unit)) {
    return false;
  }
  // COLMAP would divide by zero for a zero numerator (and report a focal of 0).
  if (xnum <= 0 || xden <= 0) return false;
  // x_res is the size of one focal-plane pixel in `unit`s (den/num of the resolution).
  const double x_res = double(xden) / double(xnum);
  const double ccd_width = x_res * pixel_x_dim;
  if (!(ccd_width > 0 && focal_mm > 0)) return false;
  double unit_mm = 0;
  if (unit == 2) {
    unit_mm = 25.4;  // inches
  } else if (unit == 3) {
    unit_mm = 10.0;  // cm
  } else {
    return false;  // COLMAP handles only these two (FreeImage's "inches" and "cm")
  }
  *focal_px = focal_mm / (ccd_width * unit_mm) * max_size;
  return true;
}

int ReadExifOrientation(const std::string& path) {
  const ExifPtr exif = LoadExif(path);
  if (!exif) return 1;
  uint32_t value = 1;
  if (!GetUnsigned(exif.get(), FindEntry(exif.get(), EXIF_IFD_0, EXIF_TAG_ORIENTATION),
                   &value)) {
    return 1;
  }
  return (value >= 1 && value <= 8) ? static_cast<int>(value) : 1;
}

cv::Mat ApplyExifOrientation(const cv::Mat& image, int orientation) {
  cv::Mat out;
  switch (orientation) {
    case 2:  // mirrored horizontally
      cv::flip(image, out, 1);
      break;
    case 3:  // rotated 180
      cv::flip(image, out, -1);
      break;
    case 4:  // mirrored vertically
      cv::flip(image, out, 0);
      break;
    case 5:  // transposed
      cv::transpose(image, out);
      break;
    case 6:  // needs 90 degrees clockwise
      cv::transpose(image, out);
      cv::flip(out, out, 1);
      break;
    case 7:  // transversed
      cv::transpose(image, out);
      cv::flip(out, out, -1);
      break;
    case 8:  // needs 90 degrees counter-clockwise
      cv::transpose(image, out);
      cv::flip(out, out, 0);
      break;
    default:
      out = image;
      break;
  }
  return out;
}

}  // namespace hddnet
