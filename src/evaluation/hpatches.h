#pragma once
// Homography sequences in HPatches layout: a folder per sequence holding images
// 1..6 (any image extension) and text files H_1_k, the 3x3 homography that maps
// pixel coordinates of image 1 to image k. Pixel coordinates here are OpenCV's:
// the origin is the centre of the first pixel. The folder prefix before '_' gives
// the group (SequenceGroup).
#include <Eigen/Core>
#include <string>
#include <vector>

namespace hddnet {

struct HomographyDatasetOptions {
  // Images per sequence: 1..num_images, evaluated as pairs (1, k), k >= 2.
  int num_images = 6;
  // The D2-Net rule (also the HDD-Net paper's): skip sequences with an image that
  // does not fit in max_long_side x max_short_side (1600x1200, either orientation).
  bool skip_large_images = true;
  int max_long_side = 1600;
  int max_short_side = 1200;

  void Check() const;  // throws Error naming the bad option
};

struct HomographySequence {
  std::string name;   // folder name, e.g. "v_graf"
  std::string group;  // SequenceGroup(name)
  std::string dir;
  // Index k - 1 describes image k; homographies[0] is the identity.
  std::vector<std::string> image_paths;
  std::vector<int> widths, heights;
  std::vector<Eigen::Matrix3d> homographies;  // H_1_k

  int num_images() const { return static_cast<int>(image_paths.size()); }
};

struct SkippedSequence {
  std::string name;
  std::string reason;
};

struct HomographyDataset {
  std::string dir;
  std::vector<HomographySequence> sequences;  // sorted by name
  std::vector<SkippedSequence> skipped;       // sorted by name
};

// The groups named by a folder prefix (HPatches' v_ / i_, Oxford-affine's b_ / j_:
// ../shared/data/README.md), in the paper's order, which reports follow.
struct NamedSequenceGroup {
  const char* prefix;
  const char* name;
};
const std::vector<NamedSequenceGroup>& NamedSequenceGroups();

// "v_graf" -> "viewpoint", "i_leuven" -> "illumination", "b_bikes" -> "blur",
// "j_ubc" -> "JPEG"; another prefix is its own group ("x_y" -> "x"), as is a name
// without '_'.
std::string SequenceGroup(const std::string& sequence_name);

// A group's place in NamedSequenceGroups(); every other group ranks after them.
int SequenceGroupRank(const std::string& group);

// Reads a 3x3 homography (three lines of three numbers). Throws Error naming the
// file for a missing, unreadable, non-3x3 or singular matrix.
Eigen::Matrix3d ReadHomographyFile(const std::string& path);

// The path of image `index` in `dir`: the one file named "<index>.<image extension>".
// Throws Error if there is none or more than one.
std::string FindSequenceImage(const std::string& dir, int index);

// Reads one sequence folder (images, their sizes, homographies). Throws Error
// naming the file at fault.
HomographySequence ReadHomographySequence(const std::string& dir,
                                          const HomographyDatasetOptions& options);

// Every sub-folder of `dir` (hidden ones aside) is a sequence; sequences that fail
// the size rule go to `skipped`.
HomographyDataset ReadHomographyDataset(const std::string& dir,
                                        const HomographyDatasetOptions& options);

}  // namespace hddnet
