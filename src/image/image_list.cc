#include "image/image_list.h"

#include <algorithm>
#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <unordered_map>

#include "image/bitmap.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace fs = std::filesystem;

bool HasImageExtension(const std::string& path) {
  static const char* const kExtensions[] = {".jpg", ".jpeg", ".jpe", ".png", ".ppm", ".pgm",
                                            ".pbm", ".pnm",  ".bmp", ".dib", ".tif", ".tiff",
                                            ".webp", ".jp2", ".sr",  ".ras"};
  for (const char* ext : kExtensions) {
    if (EndsWithCaseInsensitive(path, ext)) return true;
  }
  return false;
}

std::vector<std::string> ListImages(const std::string& image_path,
                                    const std::string& image_list_path) {
  std::error_code ec;
  HDDNET_CHECK(fs::exists(image_path, ec), "image_path '", image_path, "' does not exist");
  HDDNET_CHECK(fs::is_directory(image_path, ec), "image_path '", image_path,
               "' is not a directory");
  const fs::path root(image_path);
  std::vector<std::string> names;

  if (image_list_path.empty()) {
    fs::recursive_directory_iterator it(root, fs::directory_options::skip_permission_denied,
                                        ec);
    HDDNET_CHECK(!ec, "cannot list image_path '", image_path, "': ", ec.message());
    for (const fs::recursive_directory_iterator end; it != end; it.increment(ec)) {
      HDDNET_CHECK(!ec, "cannot list image_path '", image_path, "': ", ec.message());
      const fs::path& p = it->path();
      std::error_code fec;
      if (!fs::is_regular_file(p, fec)) continue;  // follows file symlinks
      if (!HasImageExtension(p.filename().string())) continue;
      names.push_back(p.lexically_relative(root).generic_string());
    }
    std::sort(names.begin(), names.end());
    return names;
  }

  const std::string text = ReadFileToString(image_list_path);
  std::unordered_map<std::string, int> seen;  // name -> line
  std::istringstream in(text);
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const std::string name = Trim(line);
    if (name.empty() || name[0] == '#') continue;
    HDDNET_CHECK(!fs::path(name).is_absolute(), "image list '", image_list_path, "' line ",
                 line_no, ": '", name, "' is absolute; names must be relative to image_path '",
                 image_path, "'");
    // The name is stored in the database as written: it must name a file inside
    // image_path, once ("sub//a.jpg" and "sub/./a.jpg" would be other names of sub/a.jpg).
    const std::string normal = fs::path(name).lexically_normal().generic_string();
    HDDNET_CHECK(normal.rfind("..", 0) != 0, "image list '", image_list_path, "' line ",
                 line_no, ": '", name, "' is outside image_path '", image_path, "'");
    HDDNET_CHECK(normal == name, "image list '", image_list_path, "' line ", line_no, ": '",
                 name, "' is not in normal form (write '", normal, "')");
    const fs::path full = root / name;
    std::error_code fec;
    HDDNET_CHECK(fs::is_regular_file(full, fec), "image list '", image_list_path, "' line ",
                 line_no, ": image '", name, "' not found in image_path '", image_path,
                 "' (no file '", full.string(), "')");
    const auto [where, inserted] = seen.emplace(name, line_no);
    HDDNET_CHECK(inserted, "image list '", image_list_path, "' line ", line_no, ": image '",
                 name, "' is listed twice (first on line ", where->second, ")");
    names.push_back(name);
  }
  return names;
}

std::string MaskPathForImage(const std::string& mask_path, const std::string& image_name) {
  return (fs::path(mask_path) / (image_name + ".png")).generic_string();
}

cv::Mat ReadMask(const std::string& path, int width, int height) {
  Bitmap bitmap;
  try {
    bitmap = ReadBitmap(path);
  } catch (const Error& e) {
    throw Error(Msg("cannot read mask: ", e.what()));
  }
  HDDNET_CHECK(bitmap.width() == width && bitmap.height() == height, "mask '", path, "' is ",
               bitmap.width(), "x", bitmap.height(), " but its image is ", width, "x", height);
  cv::Mat gray = bitmap.image;
  if (gray.channels() == 3) cv::cvtColor(gray, gray, cv::COLOR_BGR2GRAY);
  if (gray.depth() == CV_16U) {
    cv::Mat scaled;
    gray.convertTo(scaled, CV_8U, 1.0 / 257.0);
    scaled.setTo(1, (gray != 0) & (scaled == 0));  // 1..128 would round to 0
    gray = scaled;
  }
  return gray.clone();
}

}  // namespace hddnet
