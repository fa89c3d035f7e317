// draw_keypoints and draw_matches: PNG pictures of what a database holds.
#include <filesystem>
#include <functional>
#include <iostream>
#include <opencv2/imgcodecs.hpp>

#include "colmap_plugin/commands.h"
#include "colmap_plugin/option_manager.h"
#include "database/database.h"
#include "image/bitmap.h"
#include "util/error.h"
#include "util/misc.h"
#include "visualization/drawing.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

void AddDrawingOptions(OptionManager* opts, DrawingOptions* o) {
  opts->Add("Drawing.radius_per_scale", &o->radius_per_scale,
            "circle radius in pixels per unit of keypoint scale");
  opts->Add("Drawing.max_size", &o->max_size, "longer side of the picture at most (pixels)");
  opts->Add("Drawing.max_inlier_lines", &o->max_inlier_lines,
            "verified inlier matches drawn at most (a fixed random subset)");
  opts->Add("Drawing.max_outlier_lines", &o->max_outlier_lines,
            "raw matches that failed verification drawn at most");
}

ImageRecord FindImage(const Database& db, const std::string& name) {
  const auto image = db.ReadImageWithName(name);
  HDDNET_CHECK(image, "database ", db.path(), ": no image named '", name, "'");
  HDDNET_CHECK(db.ExistsKeypoints(image->image_id), "database ", db.path(), ": image '", name,
               "' has no keypoints");
  return *image;
}

void WritePng(const std::string& path, const cv::Mat& picture) {
  const fs::path parent = fs::path(path).parent_path();
  if (!parent.empty()) fs::create_directories(parent);
  HDDNET_CHECK(cv::imwrite(path, picture), "cannot write '", path, "'");
}

// Drawing never creates a database (Open would make an empty one).
std::unique_ptr<Database> OpenExisting(const std::string& path) {
  HDDNET_CHECK(fs::is_regular_file(path), "database '", path, "' does not exist");
  return Database::Open(path);
}

}  // namespace

int RunDrawKeypoints(int argc, char** argv) {
  std::string database_path, image_path, output_path, names;
  DrawingOptions o;
  OptionManager opts("draw_keypoints");
  opts.AddRequired("database_path", &database_path, "COLMAP database");
  opts.AddRequired("image_path", &image_path, "the images' folder");
  opts.AddRequired("output_path", &output_path, "folder for <image name>.png");
  opts.Add("image_names", &names, "comma-separated image names (default: every image)");
  AddDrawingOptions(&opts, &o);
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  return ReportErrors([&] {
    o.Check();
    auto db = OpenExisting(database_path);
    std::vector<std::string> list;
    if (names.empty()) {
      for (const auto& image : db->ReadAllImages())
        if (db->ExistsKeypoints(image.image_id)) list.push_back(image.name);
    } else {
      for (const auto& n : Split(names, ',')) list.push_back(Trim(n));
    }
    for (const std::string& name : list) {
      const ImageRecord image = FindImage(*db, name);
      const Bitmap bitmap = ReadBitmap((fs::path(image_path) / name).string());
      const std::string out = (fs::path(output_path) / (name + ".png")).string();
      WritePng(out, DrawKeypoints(bitmap.image, db->ReadKeypoints(image.image_id), o));
      std::cout << out << "\n";
    }
    return 0;
  });
}

int RunDrawMatches(int argc, char** argv) {
  std::string database_path, image_path, output_path, name1, name2;
  DrawingOptions o;
  OptionManager opts("draw_matches");
  opts.AddRequired("database_path", &database_path, "COLMAP database");
  opts.AddRequired("image_path", &image_path, "the images' folder");
  opts.AddRequired("output_path", &output_path, "PNG file to write");
  opts.AddRequired("image_name1", &name1, "first image");
  opts.AddRequired("image_name2", &name2, "second image");
  AddDrawingOptions(&opts, &o);
  int code = 0;
  if (!opts.Parse(argc, argv, &code)) return code;
  return ReportErrors([&] {
    o.Check();
    auto db = OpenExisting(database_path);
    const ImageRecord a = FindImage(*db, name1), b = FindImage(*db, name2);
    const FeatureKeypoints k1 = db->ReadKeypoints(a.image_id), k2 = db->ReadKeypoints(b.image_id);
    const FeatureMatches raw = db->ReadMatches(a.image_id, b.image_id);
    const auto geometry = db->ReadTwoViewGeometry(a.image_id, b.image_id);
    PairCounts counts;
    counts.num_keypoints1 = k1.size();
    counts.num_keypoints2 = k2.size();
    counts.num_raw = raw.size();
    FeatureMatches inliers;
    if (geometry) {
      inliers = geometry->inlier_matches;
      counts.config = geometry->config;
    }
    counts.num_inliers = inliers.size();
    const Bitmap i1 = ReadBitmap((fs::path(image_path) / name1).string());
    const Bitmap i2 = ReadBitmap((fs::path(image_path) / name2).string());
    WritePng(output_path, DrawMatches(i1.image, k1, i2.image, k2, raw, inliers, counts, o));
    std::cout << output_path << ": " << counts.num_inliers << " inliers of " << counts.num_raw
              << " raw matches (" << TwoViewConfigName(counts.config) << ")"
              << (geometry ? "" : "; the pair is not verified") << "\n";
    return 0;
  });
}

}  // namespace hddnet
