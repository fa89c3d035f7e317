#pragma once
// Which images a run reads, named as COLMAP names them in the database: relative to
// --image_path, with '/' separators.
#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace hddnet {

// True for the extensions we read (case-insensitive): .jpg .jpeg .jpe .png .ppm .pgm
// .pbm .pnm .bmp .dib .tif .tiff .webp .jp2 .sr .ras.
bool HasImageExtension(const std::string& path);

// Without an image list (image_list_path empty): every file with an image extension
// under image_path, recursively (directory symlinks are not followed), sorted
// byte-wise like COLMAP's std::sort of its file list.
// With one: the names in it, in the file's order (COLMAP keeps that order), one per
// line, trimmed; blank lines and lines starting with '#' are ignored. Each must be an
// existing file under image_path (Error naming the list file, the line and the
// image); absolute names and duplicates are rejected too.
// Throws Error naming image_path if it is missing or not a directory.
std::vector<std::string> ListImages(const std::string& image_path,
                                    const std::string& image_list_path = "");

// COLMAP's mask convention: mask_path/<image_name>.png (e.g. "a/b.jpg" -> "a/b.jpg.png").
std::string MaskPathForImage(const std::string& mask_path, const std::string& image_name);

// Reads a mask as CV_8UC1; 0 = masked out (no features there), anything else = keep.
// Colour masks become gray (COLMAP reads masks as greyscale too); 16-bit masks are
// scaled to 8 bits with non-zero values kept non-zero. Throws Error naming the file if
// it is unreadable or not width x height.
cv::Mat ReadMask(const std::string& path, int width, int height);

}  // namespace hddnet
