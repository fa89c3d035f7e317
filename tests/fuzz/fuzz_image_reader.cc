// Image files as the extractor reads them: decoding (JPEG, PNG, PGM/PPM, TIFF, BMP, WebP,
// ... whatever the bytes are, OpenCV sniffs the content), the truncation and size checks
// before it, EXIF focal length and orientation, gray conversion and masks.
#include "fuzz_util.h"
#include "image/bitmap.h"
#include "image/image_list.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace hddnet;
  const std::string path = fuzz::WriteInput("input.jpg", data, size);
  for (const bool exif_orientation : {false, true}) {
    fuzz::Tolerating([&] {
      const Bitmap bitmap = ReadBitmap(path, exif_orientation);
      const cv::Mat gray = ToGrayFloat(bitmap);
      if (gray.rows != bitmap.height() || gray.cols != bitmap.width()) __builtin_trap();
      double focal = 0;
      ReadExifFocalLength(path, bitmap.width(), bitmap.height(), &focal);
    });
  }
  fuzz::Tolerating([&] { ReadMask(path, 16, 16); });
  return 0;
}
