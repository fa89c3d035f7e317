#include "image/bitmap.h"

#include <gtest/gtest.h>
#include <libexif/exif-data.h>
#include <sqlite3.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <map>
#include <opencv2/imgcodecs.hpp>

#include "util/error.h"
#include "util/misc.h"
#include "testing/error_text.h"

namespace hddnet {
namespace {
namespace fs = std::filesystem;

std::string TestDir(const std::string& name) {
  const std::string dir = std::string(HDDNET_TEST_TMP_DIR) + "/image_bitmap/" + name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::string Encode(const cv::Mat& image, const std::string& ext) {
  std::vector<uchar> buf;
  EXPECT_TRUE(cv::imencode(ext, image, buf));
  return std::string(buf.begin(), buf.end());
}

using testing::ErrorText;

// A colour test pattern with large features, so that JPEG keeps it recognisable.
cv::Mat Pattern(int width, int height) {
  cv::Mat image(height, width, CV_8UC3);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      image.at<cv::Vec3b>(y, x) = cv::Vec3b(static_cast<uchar>(x * 255 / width),
                                            static_cast<uchar>(y * 255 / height),
                                            static_cast<uchar>((x / 8 + y / 8) % 2 * 200));
    }
  }
  return image;
}

TEST(Bitmap, Gray8PngRoundTrip) {
  const std::string path = TestDir("gray8") + "/g.png";
  cv::Mat image(5, 7, CV_8UC1);
  for (int i = 0; i < 35; ++i) image.data[i] = static_cast<uchar>(i * 7);
  WriteFileAtomic(path, Encode(image, ".png"));
  const Bitmap bitmap = ReadBitmap(path);
  EXPECT_EQ(bitmap.path, path);
  EXPECT_EQ(bitmap.width(), 7);
  EXPECT_EQ(bitmap.height(), 5);
  EXPECT_EQ(bitmap.image.type(), CV_8UC1);
  const cv::Mat gray = ToGrayFloat(bitmap);
  ASSERT_EQ(gray.type(), CV_32FC1);
  for (int y = 0; y < 5; ++y) {
    for (int x = 0; x < 7; ++x) {
      EXPECT_FLOAT_EQ(gray.at<float>(y, x), image.at<uchar>(y, x) / 255.0f) << x << "," << y;
    }
  }
}

TEST(Bitmap, Gray16PngKeepsDepth) {
  const std::string path = TestDir("gray16") + "/g16.png";
  cv::Mat image(3, 4, CV_16UC1);
  const uint16_t values[12] = {0, 1, 255, 256, 1000, 30000, 40000, 65534, 65535, 12345, 7, 9};
  for (int i = 0; i < 12; ++i) image.at<uint16_t>(i / 4, i % 4) = values[i];
  WriteFileAtomic(path, Encode(image, ".png"));
  const Bitmap bitmap = ReadBitmap(path);
  EXPECT_EQ(bitmap.image.type(), CV_16UC1);
  const cv::Mat gray = ToGrayFloat(bitmap);
  for (int i = 0; i < 12; ++i) {
    EXPECT_FLOAT_EQ(gray.at<float>(i / 4, i % 4), values[i] / 65535.0f) << values[i];
  }
}

TEST(Bitmap, ColourPngGrayUsesBgrLuminance) {
  const std::string dir = TestDir("colour");
  // BGR order: pure blue, green, red, white, black, and a mixed pixel.
  const cv::Vec3b px[6] = {{255, 0, 0}, {0, 255, 0}, {0, 0, 255},
                           {255, 255, 255}, {0, 0, 0}, {10, 100, 200}};
  cv::Mat image(2, 3, CV_8UC3);
  for (int i = 0; i < 6; ++i) image.at<cv::Vec3b>(i / 3, i % 3) = px[i];
  WriteFileAtomic(dir + "/c.png", Encode(image, ".png"));
  const Bitmap bitmap = ReadBitmap(dir + "/c.png");
  ASSERT_EQ(bitmap.image.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(bitmap.image, image, cv::NORM_INF), 0);
  const cv::Mat gray = ToGrayFloat(bitmap);
  for (int i = 0; i < 6; ++i) {
    const double expected = (0.114 * px[i][0] + 0.587 * px[i][1] + 0.299 * px[i][2]) / 255.0;
    // Rounded to 8 bits before scaling, like cv2.cvtColor on a uint8 image.
    EXPECT_NEAR(gray.at<float>(i / 3, i % 3), expected, 0.5 / 255 + 1e-6) << i;
  }
  // Alpha is dropped, colour kept.
  cv::Mat bgra;
  cv::Mat alpha(2, 3, CV_8UC1, cv::Scalar(17));
  cv::merge(std::vector<cv::Mat>{image, alpha}, bgra);
  WriteFileAtomic(dir + "/a.png", Encode(bgra, ".png"));
  const Bitmap no_alpha = ReadBitmap(dir + "/a.png");
  ASSERT_EQ(no_alpha.image.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(no_alpha.image, image, cv::NORM_INF), 0);
}

TEST(Bitmap, RejectsTruncatedJpegAndPng) {
  const std::string dir = TestDir("truncated");
  const std::string jpeg = Encode(Pattern(64, 48), ".jpg");
  WriteFileAtomic(dir + "/ok.jpg", jpeg);
  EXPECT_EQ(ReadBitmap(dir + "/ok.jpg").width(), 64);
  // Trailing junk after EOI is accepted (some cameras append data).
  WriteFileAtomic(dir + "/trailing.jpg", jpeg + std::string(100, '\0') + "junk");
  EXPECT_EQ(ReadBitmap(dir + "/trailing.jpg").height(), 48);

  // Progressive (several scans) and restart-marker JPEGs are complete too.
  std::vector<uchar> buf;
  ASSERT_TRUE(cv::imencode(".jpg", Pattern(64, 48), buf, {cv::IMWRITE_JPEG_PROGRESSIVE, 1}));
  const std::string progressive(buf.begin(), buf.end());
  WriteFileAtomic(dir + "/progressive.jpg", progressive);
  EXPECT_EQ(ReadBitmap(dir + "/progressive.jpg").width(), 64);
  WriteFileAtomic(dir + "/progressive_cut.jpg", progressive.substr(0, progressive.size() * 2 / 3));
  EXPECT_THROW(ReadBitmap(dir + "/progressive_cut.jpg"), Error);
  ASSERT_TRUE(cv::imencode(".jpg", Pattern(64, 48), buf, {cv::IMWRITE_JPEG_RST_INTERVAL, 1}));
  WriteFileAtomic(dir + "/restart.jpg", std::string(buf.begin(), buf.end()));
  EXPECT_EQ(ReadBitmap(dir + "/restart.jpg").width(), 64);

  for (const size_t keep : {jpeg.size() / 2, jpeg.size() - 2, size_t(20)}) {
    const std::string path = dir + "/cut" + std::to_string(keep) + ".jpg";
    WriteFileAtomic(path, jpeg.substr(0, keep));
    const std::string msg = ErrorText([&] { ReadBitmap(path); });
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find("truncated"), std::string::npos) << msg;
  }

  const std::string png = Encode(Pattern(64, 48), ".png");
  for (const size_t keep : {png.size() / 2, png.size() - 12}) {  // mid-IDAT, no IEND
    const std::string path = dir + "/cut" + std::to_string(keep) + ".png";
    WriteFileAtomic(path, png.substr(0, keep));
    const std::string msg = ErrorText([&] { ReadBitmap(path); });
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find("truncated"), std::string::npos) << msg;
    EXPECT_NE(msg.find("PNG"), std::string::npos) << msg;
  }
}

TEST(Bitmap, RejectsNonImages) {
  const std::string dir = TestDir("bad");
  WriteFileAtomic(dir + "/text.jpg", "this is not an image\n");
  std::string msg = ErrorText([&] { ReadBitmap(dir + "/text.jpg"); });
  EXPECT_NE(msg.find(dir + "/text.jpg"), std::string::npos) << msg;
  EXPECT_NE(msg.find("not a decodable image"), std::string::npos) << msg;

  WriteFileAtomic(dir + "/empty.png", "");
  msg = ErrorText([&] { ReadBitmap(dir + "/empty.png"); });
  EXPECT_NE(msg.find(dir + "/empty.png"), std::string::npos) << msg;
  EXPECT_NE(msg.find("empty"), std::string::npos) << msg;

  msg = ErrorText([&] { ReadBitmap(dir + "/missing.png"); });
  EXPECT_NE(msg.find("missing.png' does not exist"), std::string::npos) << msg;

  fs::create_directories(dir + "/folder.jpg");
  msg = ErrorText([&] { ReadBitmap(dir + "/folder.jpg"); });
  EXPECT_NE(msg.find("directory"), std::string::npos) << msg;

  // A structurally complete PNG whose header says 0 x 0 pixels.
  std::string zero("\x89PNG\r\n\x1a\n", 8);
  zero += std::string("\0\0\0\x0d", 4) + "IHDR" + std::string(8, '\0') +
          std::string("\x08\0\0\0\0", 5) + std::string(4, '\0');
  zero += std::string(4, '\0') + "IEND" + std::string("\xae\x42\x60\x82", 4);
  WriteFileAtomic(dir + "/zero.png", zero);
  msg = ErrorText([&] { ReadBitmap(dir + "/zero.png"); });
  EXPECT_NE(msg.find("zero.png"), std::string::npos) << msg;
  EXPECT_NE(msg.find("zero-size"), std::string::npos) << msg;

  // A few bytes declaring 20000 x 20000: refused before the decoder allocates it. The
  // PNG header is the zero-size one with the size patched in; the JPEG is SOI, SOF0, EOI.
  std::string huge_png = zero;
  const char big[8] = {0, 0, 0x4e, 0x20, 0, 0, 0x4e, 0x20};  // 20000, 20000 big-endian
  huge_png.replace(16, 8, big, 8);
  WriteFileAtomic(dir + "/huge.png", huge_png);
  const std::string huge_jpg = std::string("\xff\xd8\xff\xc0\x00\x0b\x08\x4e\x20\x4e\x20\x01\x01\x11\x00"
                                           "\xff\xd9", 17);
  WriteFileAtomic(dir + "/huge.jpg", huge_jpg);
  WriteFileAtomic(dir + "/huge.pgm", "P5\n# a comment\n20000 20000\n255\n" + std::string(64, '\0'));
  std::string huge_bmp = "BM" + std::string(24, '\0');
  const int32_t side = 20000;
  std::memcpy(&huge_bmp[18], &side, 4);
  std::memcpy(&huge_bmp[22], &side, 4);
  WriteFileAtomic(dir + "/huge.bmp", huge_bmp + std::string(64, '\0'));
  for (const char* name : {"/huge.png", "/huge.jpg", "/huge.pgm", "/huge.bmp"}) {
    msg = ErrorText([&] { ReadBitmap(dir + name); });
    EXPECT_NE(msg.find("declares 20000x20000 pixels"), std::string::npos) << name << ": " << msg;
  }
}

// ---------------------------------------------------------------------------
// EXIF: an APP1 segment built with libexif, spliced into an OpenCV JPEG after SOI.

class ExifBuilder {
 public:
  ExifBuilder() : data_(exif_data_new()) {
    exif_data_unset_option(data_, EXIF_DATA_OPTION_FOLLOW_SPECIFICATION);
    exif_data_set_byte_order(data_, EXIF_BYTE_ORDER_INTEL);
  }
  ~ExifBuilder() { exif_data_unref(data_); }

  void Short(ExifIfd ifd, ExifTag tag, uint16_t v) {
    exif_set_short(Add(ifd, tag, EXIF_FORMAT_SHORT, 2)->data, Order(), v);
  }
  void Long(ExifIfd ifd, ExifTag tag, uint32_t v) {
    exif_set_long(Add(ifd, tag, EXIF_FORMAT_LONG, 4)->data, Order(), v);
  }
  void Rational(ExifIfd ifd, ExifTag tag, uint32_t num, uint32_t den) {
    exif_set_rational(Add(ifd, tag, EXIF_FORMAT_RATIONAL, 8)->data, Order(), {num, den});
  }

  // `jpeg` with the EXIF APP1 segment inserted right after its SOI marker.
  std::string Splice(const std::string& jpeg) const {
    unsigned char* buf = nullptr;
    unsigned int size = 0;
    exif_data_save_data(data_, &buf, &size);
    EXPECT_TRUE(buf != nullptr && size > 6);
    const unsigned int len = size + 2;
    std::string app1 = {'\xFF', '\xE1', static_cast<char>(len >> 8), static_cast<char>(len & 0xFF)};
    app1.append(reinterpret_cast<const char*>(buf), size);
    std::free(buf);
    return jpeg.substr(0, 2) + app1 + jpeg.substr(2);
  }

 private:
  ExifByteOrder Order() const { return exif_data_get_byte_order(data_); }
  ExifEntry* Add(ExifIfd ifd, ExifTag tag, ExifFormat format, unsigned int size) {
    ExifEntry* e = exif_entry_new();
    e->tag = tag;
    e->format = format;
    e->components = 1;
    e->size = size;
    e->data = static_cast<unsigned char*>(calloc(1, size));  // freed by exif_entry_unref
    exif_content_add_entry(data_->ifd[ifd], e);
    exif_entry_unref(e);  // the content holds the reference now
    return e;
  }
  ExifData* data_;
};

TEST(Bitmap, ExifFocal35mmAndOrientationNotAppliedByDefault) {
  const std::string path = TestDir("exif35") + "/e.jpg";
  ExifBuilder exif;
  exif.Short(EXIF_IFD_0, EXIF_TAG_ORIENTATION, 6);
  exif.Short(EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM, 50);
  exif.Rational(EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH, 10, 1);  // 35 mm one wins
  const cv::Mat stored = Pattern(40, 24);
  WriteFileAtomic(path, exif.Splice(Encode(stored, ".jpg")));

  EXPECT_EQ(ReadExifOrientation(path), 6);
  double focal = 0;
  ASSERT_TRUE(ReadExifFocalLength(path, 40, 24, &focal));
  EXPECT_DOUBLE_EQ(focal, 50.0 / 35.0 * 40);
  ASSERT_TRUE(ReadExifFocalLength(path, 24, 40, &focal));  // max(width, height)
  EXPECT_DOUBLE_EQ(focal, 50.0 / 35.0 * 40);

  const Bitmap raw = ReadBitmap(path);  // COLMAP 3.8: as stored
  EXPECT_EQ(raw.width(), 40);
  EXPECT_EQ(raw.height(), 24);
  const Bitmap upright = ReadBitmap(path, /*apply_exif_orientation=*/true);
  EXPECT_EQ(upright.width(), 24);
  EXPECT_EQ(upright.height(), 40);
  // Orientation 6 = rotate 90 degrees clockwise: stored top-left goes to top-right.
  EXPECT_EQ(upright.image.at<cv::Vec3b>(0, 23), raw.image.at<cv::Vec3b>(0, 0));
  EXPECT_EQ(upright.image.at<cv::Vec3b>(39, 23), raw.image.at<cv::Vec3b>(0, 39));
}

TEST(Bitmap, ExifOrientationMatchesOpenCv) {
  const std::string dir = TestDir("orient");
  const std::string jpeg = Encode(Pattern(40, 24), ".jpg");
  for (int orientation = 1; orientation <= 8; ++orientation) {
    const std::string path = dir + "/o" + std::to_string(orientation) + ".jpg";
    ExifBuilder exif;
    exif.Short(EXIF_IFD_0, EXIF_TAG_ORIENTATION, static_cast<uint16_t>(orientation));
    WriteFileAtomic(path, exif.Splice(jpeg));
    ASSERT_EQ(ReadExifOrientation(path), orientation);
    // OpenCV's imread applies EXIF orientation by default: an independent reference.
    const cv::Mat reference = cv::imread(path, cv::IMREAD_COLOR);
    const Bitmap upright = ReadBitmap(path, true);
    ASSERT_EQ(upright.image.size(), reference.size()) << orientation;
    EXPECT_EQ(cv::norm(upright.image, reference, cv::NORM_INF), 0) << orientation;
  }
}

TEST(Bitmap, ExifFocalFromFocalPlaneResolution) {
  const std::string dir = TestDir("exifplane");
  const std::string jpeg = Encode(Pattern(40, 30), ".jpg");
  auto write = [&](const std::string& name, uint32_t xres_num, uint32_t xres_den,
                   uint16_t unit, uint16_t f35) {
    ExifBuilder exif;
    exif.Short(EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM, f35);
    exif.Rational(EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH, 415, 100);  // 4.15 mm
    exif.Long(EXIF_IFD_EXIF, EXIF_TAG_PIXEL_X_DIMENSION, 4000);
    exif.Rational(EXIF_IFD_EXIF, EXIF_TAG_FOCAL_PLANE_X_RESOLUTION, xres_num, xres_den);
    exif.Short(EXIF_IFD_EXIF, EXIF_TAG_FOCAL_PLANE_RESOLUTION_UNIT, unit);
    const std::string path = dir + "/" + name + ".jpg";
    WriteFileAtomic(path, exif.Splice(jpeg));
    return path;
  };
  double focal = 0;
  // 10000/3 pixels per inch: 4000 pixels = 1.2 inch. FocalLength prints as "4.2 mm".
  // A zero FocalLengthIn35mmFilm falls through to this path.
  ASSERT_TRUE(ReadExifFocalLength(write("inch", 10000, 3, 2, 0), 40, 30, &focal));
  EXPECT_NEAR(focal, 4.2 / (1.2 * 25.4) * 40, 1e-9);
  // Same in cm: 40000/3 pixels per cm -> 0.3 cm wide.
  ASSERT_TRUE(ReadExifFocalLength(write("cm", 40000, 3, 3, 0), 30, 40, &focal));
  EXPECT_NEAR(focal, 4.2 / (0.3 * 10) * 40, 1e-9);
  // An integer-valued resolution (6000/2 = 3000 per inch: 4/3 inch wide).
  ASSERT_TRUE(ReadExifFocalLength(write("integer", 6000, 2, 2, 0), 40, 30, &focal));
  EXPECT_NEAR(focal, 4.2 / (4000.0 / 3000 * 25.4) * 40, 1e-9);
  // 35 mm equivalent first.
  ASSERT_TRUE(ReadExifFocalLength(write("f35", 10000, 3, 2, 28), 40, 30, &focal));
  EXPECT_DOUBLE_EQ(focal, 28.0 / 35 * 40);
  // Units other than inches and cm are not used.
  EXPECT_FALSE(ReadExifFocalLength(write("mm", 10000, 3, 4, 0), 40, 30, &focal));
}

TEST(Bitmap, NoExif) {
  const std::string dir = TestDir("noexif");
  WriteFileAtomic(dir + "/plain.jpg", Encode(Pattern(16, 16), ".jpg"));
  WriteFileAtomic(dir + "/plain.png", Encode(Pattern(16, 16), ".png"));
  double focal = -1;
  for (const std::string name : {"plain.jpg", "plain.png", "missing.jpg"}) {
    EXPECT_FALSE(ReadExifFocalLength(dir + "/" + name, 16, 16, &focal)) << name;
    EXPECT_EQ(ReadExifOrientation(dir + "/" + name), 1) << name;
  }
  EXPECT_EQ(focal, -1);
  // Only FocalLength, without the focal plane tags: nothing usable.
  ExifBuilder exif;
  exif.Rational(EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH, 35, 1);
  WriteFileAtomic(dir + "/mm_only.jpg", exif.Splice(Encode(Pattern(16, 16), ".jpg")));
  EXPECT_FALSE(ReadExifFocalLength(dir + "/mm_only.jpg", 16, 16, &focal));
}

TEST(Bitmap, ApplyExifOrientationTransforms) {
  // 2x3 image with distinct values: check two corners for every orientation.
  cv::Mat m = (cv::Mat_<uchar>(2, 3) << 1, 2, 3, 4, 5, 6);
  EXPECT_EQ(cv::norm(ApplyExifOrientation(m, 1), m, cv::NORM_INF), 0);
  const cv::Mat r6 = ApplyExifOrientation(m, 6);
  ASSERT_EQ(r6.size(), cv::Size(2, 3));
  EXPECT_EQ(r6.at<uchar>(0, 0), 4);  // clockwise: bottom-left comes to top-left
  EXPECT_EQ(r6.at<uchar>(0, 1), 1);
  const cv::Mat r8 = ApplyExifOrientation(m, 8);
  EXPECT_EQ(r8.at<uchar>(0, 0), 3);
  EXPECT_EQ(r8.at<uchar>(2, 0), 1);
  EXPECT_EQ(ApplyExifOrientation(m, 3).at<uchar>(0, 0), 6);
  EXPECT_EQ(ApplyExifOrientation(m, 2).at<uchar>(0, 0), 3);
  EXPECT_EQ(ApplyExifOrientation(m, 4).at<uchar>(0, 0), 4);
}

// Cross-check with the stock colmap binary: its cameras table holds the EXIF focal
// with prior_focal_length = 1, or 1.2 * max(width, height) with 0 when it found none,
// and the image size as stored (orientation not applied).
TEST(Bitmap, ExifFocalAgreesWithColmap) {
  const std::string colmap = COLMAP_EXECUTABLE;
  if (colmap.empty()) GTEST_SKIP() << "colmap executable not found";
  const std::string dir = TestDir("colmap");
  fs::create_directories(dir + "/images");
  const std::string jpeg = Encode(Pattern(40, 30), ".jpg");
  auto write = [&](const std::string& name, const std::function<void(ExifBuilder&)>& tags) {
    ExifBuilder exif;
    tags(exif);
    WriteFileAtomic(dir + "/images/" + name, exif.Splice(jpeg));
  };
  auto plane = [](uint32_t num, uint32_t den, uint16_t unit, uint16_t f35) {
    return [=](ExifBuilder& e) {
      e.Short(EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM, f35);
      e.Rational(EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH, 415, 100);
      e.Long(EXIF_IFD_EXIF, EXIF_TAG_PIXEL_X_DIMENSION, 4000);
      e.Rational(EXIF_IFD_EXIF, EXIF_TAG_FOCAL_PLANE_X_RESOLUTION, num, den);
      e.Short(EXIF_IFD_EXIF, EXIF_TAG_FOCAL_PLANE_RESOLUTION_UNIT, unit);
    };
  };
  write("f35.jpg", [](ExifBuilder& e) {
    e.Short(EXIF_IFD_0, EXIF_TAG_ORIENTATION, 6);
    e.Short(EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM, 50);
  });
  write("inch.jpg", plane(10000, 3, 2, 0));
  write("cm.jpg", plane(40000, 3, 3, 0));
  write("integer.jpg", plane(6000, 2, 2, 0));
  write("unit4.jpg", plane(10000, 3, 4, 0));
  write("mm_only.jpg", [](ExifBuilder& e) {
    e.Rational(EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH, 35, 1);
  });
  WriteFileAtomic(dir + "/images/plain.jpg", jpeg);

  const std::string db = dir + "/db.db";
  const std::string cmd = "QT_QPA_PLATFORM=offscreen '" + colmap +
                          "' feature_extractor --database_path '" + db + "' --image_path '" +
                          dir + "/images' --SiftExtraction.use_gpu 0 > '" + dir +
                          "/log.txt' 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << ReadFileToString(dir + "/log.txt");

  sqlite3* handle = nullptr;
  ASSERT_EQ(sqlite3_open_v2(db.c_str(), &handle, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(handle,
                               "SELECT images.name, cameras.width, cameras.height, "
                               "cameras.params, cameras.prior_focal_length FROM images "
                               "JOIN cameras ON images.camera_id = cameras.camera_id",
                               -1, &stmt, nullptr),
            SQLITE_OK);
  int rows = 0;
  while (sqlite3_step(stmt) == SQLITE_ROW) {
    ++rows;
    const std::string name = reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0));
    const int width = sqlite3_column_int(stmt, 1);
    const int height = sqlite3_column_int(stmt, 2);
    ASSERT_GE(sqlite3_column_bytes(stmt, 3), 8);
    double colmap_focal = 0;
    std::memcpy(&colmap_focal, sqlite3_column_blob(stmt, 3), sizeof(double));
    const bool colmap_prior = sqlite3_column_int(stmt, 4) != 0;

    const std::string path = dir + "/images/" + name;
    const Bitmap bitmap = ReadBitmap(path);
    EXPECT_EQ(bitmap.width(), width) << name;
    EXPECT_EQ(bitmap.height(), height) << name;
    double focal = 0;
    const bool found = ReadExifFocalLength(path, width, height, &focal);
    EXPECT_EQ(found, colmap_prior) << name;
    const double expected = found ? focal : 1.2 * std::max(width, height);
    EXPECT_NEAR(colmap_focal, expected, 1e-9 * expected) << name;
  }
  sqlite3_finalize(stmt);
  sqlite3_close(handle);
  EXPECT_EQ(rows, 7);
}

}  // namespace
}  // namespace hddnet
