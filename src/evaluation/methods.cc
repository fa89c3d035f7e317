#include "evaluation/methods.h"

#include <sqlite3.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "evaluation/process.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace fs = std::filesystem;

void LocalFeatureMethod::ExtractBatch(const std::vector<std::string>& image_paths,
                                      int max_features, std::vector<FeatureKeypoints>* keypoints,
                                      std::vector<FeatureDescriptors>* descriptors) {
  keypoints->assign(image_paths.size(), FeatureKeypoints());
  descriptors->assign(image_paths.size(), FeatureDescriptors());
  for (size_t i = 0; i < image_paths.size(); ++i) {
    Extract(image_paths[i], max_features, &(*keypoints)[i], &(*descriptors)[i]);
  }
}

FeatureDescriptors NormalizeUint8Descriptors(const std::vector<uint8_t>& data, int rows, int cols) {
  HDDNET_CHECK(rows >= 0 && cols >= 0 && data.size() == static_cast<size_t>(rows) * cols,
               "descriptor blob of ", data.size(), " bytes does not hold ", rows, "x", cols,
               " uint8 values");
  FeatureDescriptors d(rows, cols);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) d(r, c) = data[static_cast<size_t>(r) * cols + c];
    const float norm = d.row(r).norm();
    if (norm > 0) d.row(r) /= norm;
  }
  return d;
}

namespace {

// ---------------------------------------------------------------- OpenCV SIFT

class OpenCvSiftMethod : public LocalFeatureMethod {
 public:
  explicit OpenCvSiftMethod(const OpenCvSiftOptions& options) : options_(options) {}

  std::string name() const override { return "opencv_sift"; }
  std::string description() const override {
    return Msg("OpenCV ", CV_VERSION, " cv::SIFT (nfeatures = budget, other parameters default), ",
               options_.root_sift ? "RootSIFT" : "L2-normalised", " descriptors");
  }

  void Extract(const std::string& image_path, int max_features, FeatureKeypoints* keypoints,
               FeatureDescriptors* descriptors) override {
    HDDNET_CHECK(max_features >= 1, "opencv_sift: the budget must be >= 1, got ", max_features);
    const cv::Mat gray = cv::imread(image_path, cv::IMREAD_GRAYSCALE);
    HDDNET_CHECK(!gray.empty(), "opencv_sift: cannot read image '", image_path, "'");
    cv::Ptr<cv::SIFT> sift = cv::SIFT::create(max_features);
    std::vector<cv::KeyPoint> cv_keypoints;
    cv::Mat cv_descriptors;
    sift->detectAndCompute(gray, cv::noArray(), cv_keypoints, cv_descriptors);
    HDDNET_CHECK(cv_descriptors.empty() || (cv_descriptors.type() == CV_32F &&
                                           cv_descriptors.rows ==
                                               static_cast<int>(cv_keypoints.size())),
                 "opencv_sift: unexpected descriptor matrix for '", image_path, "'");

    // Strongest first, with a total order (response, then position) so that the
    // output never depends on OpenCV's internal ordering.
    std::vector<int> order(cv_keypoints.size());
    for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
    std::sort(order.begin(), order.end(), [&](int a, int b) {
      const cv::KeyPoint& ka = cv_keypoints[a];
      const cv::KeyPoint& kb = cv_keypoints[b];
      if (ka.response != kb.response) return ka.response > kb.response;
      if (ka.pt.y != kb.pt.y) return ka.pt.y < kb.pt.y;
      if (ka.pt.x != kb.pt.x) return ka.pt.x < kb.pt.x;
      if (ka.size != kb.size) return ka.size < kb.size;
      return ka.angle < kb.angle;
    });

    keypoints->clear();
    descriptors->resize(static_cast<Eigen::Index>(order.size()), 128);
    for (size_t r = 0; r < order.size(); ++r) {
      const cv::KeyPoint& k = cv_keypoints[order[r]];
      FeatureKeypoint kp;
      // OpenCV's keypoints have their origin at the first pixel centre.
      kp.x = k.pt.x + kColmapPixelOffset;
      kp.y = k.pt.y + kColmapPixelOffset;
      kp.scale = k.size;
      kp.orientation = static_cast<float>(k.angle * M_PI / 180.0);
      kp.score = k.response;
      keypoints->push_back(kp);
      Eigen::Map<const Eigen::RowVectorXf> row(cv_descriptors.ptr<float>(order[r]), 128);
      Eigen::RowVectorXf d = row;
      if (options_.root_sift) {
        const float l1 = d.cwiseAbs().sum();
        if (l1 > 0) d = (d / l1).cwiseSqrt();  // unit L2 norm by construction
      } else {
        const float l2 = d.norm();
        if (l2 > 0) d /= l2;
      }
      descriptors->row(r) = d;
    }
  }

 private:
  OpenCvSiftOptions options_;
};

// ---------------------------------------------------------------- COLMAP SIFT

// Features as COLMAP stored them, keyed by image name.
struct ColmapFeatures {
  FeatureKeypoints keypoints;
  FeatureDescriptors descriptors;
};

std::map<std::string, ColmapFeatures> ReadColmapDatabase(const std::string& path) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    const std::string msg = db ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    throw Error(Msg("cannot open COLMAP database '", path, "': ", msg));
  }
  const char* sql =
      "SELECT images.name, keypoints.rows, keypoints.cols, keypoints.data, descriptors.rows, "
      "descriptors.cols, descriptors.data FROM images "
      "LEFT JOIN keypoints ON keypoints.image_id = images.image_id "
      "LEFT JOIN descriptors ON descriptors.image_id = images.image_id";
  sqlite3_stmt* stmt = nullptr;
  if (sqlite3_prepare_v2(db, sql, -1, &stmt, nullptr) != SQLITE_OK) {
    const std::string msg = sqlite3_errmsg(db);
    sqlite3_close(db);
    throw Error(Msg("COLMAP database '", path, "': ", msg));
  }
  std::map<std::string, ColmapFeatures> out;
  std::string error;
  int rc;
  while ((rc = sqlite3_step(stmt)) == SQLITE_ROW) {
    const std::string name = reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0));
    ColmapFeatures& f = out[name];
    const int krows = sqlite3_column_int(stmt, 1), kcols = sqlite3_column_int(stmt, 2);
    const int drows = sqlite3_column_int(stmt, 4), dcols = sqlite3_column_int(stmt, 5);
    const int kbytes = sqlite3_column_bytes(stmt, 3), dbytes = sqlite3_column_bytes(stmt, 6);
    if (krows == 0 && drows == 0) continue;  // COLMAP found nothing (or no rows at all)
    if (!(kcols == 2 || kcols == 4 || kcols == 6) ||
        kbytes != static_cast<int>(krows * kcols * sizeof(float)) || drows != krows ||
        dbytes != drows * dcols) {
      error = Msg("image '", name, "' has malformed features (keypoints ", krows, "x", kcols, ", ",
                  kbytes, " bytes; descriptors ", drows, "x", dcols, ", ", dbytes, " bytes)");
      break;
    }
    std::vector<float> k(static_cast<size_t>(krows) * kcols);
    std::memcpy(k.data(), sqlite3_column_blob(stmt, 3), kbytes);
    std::vector<uint8_t> d(static_cast<size_t>(dbytes));
    std::memcpy(d.data(), sqlite3_column_blob(stmt, 6), dbytes);
    for (int r = 0; r < krows; ++r) {
      const float* row = &k[static_cast<size_t>(r) * kcols];
      FeatureKeypoint kp;
      kp.x = row[0];  // COLMAP convention already
      kp.y = row[1];
      if (kcols == 4) {
        kp.scale = row[2];
        kp.orientation = row[3];
      } else if (kcols == 6) {
        // As COLMAP's FeatureKeypoint::ComputeScale / ComputeOrientation.
        kp.scale = 0.5f * (std::hypot(row[2], row[4]) + std::hypot(row[3], row[5]));
        kp.orientation = std::atan2(row[4], row[2]);
      }
      // COLMAP stores no detector score; it ranks by scale itself (larger first).
      kp.score = kp.scale;
      f.keypoints.push_back(kp);
    }
    f.descriptors = NormalizeUint8Descriptors(d, drows, dcols);
  }
  if (error.empty() && rc != SQLITE_DONE) error = sqlite3_errmsg(db);
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  HDDNET_CHECK(error.empty(), "COLMAP database '", path, "': ", error);
  return out;
}

class ColmapSiftMethod : public LocalFeatureMethod {
 public:
  explicit ColmapSiftMethod(const ColmapSiftOptions& options) : options_(options) {
    HDDNET_CHECK(!options_.colmap_executable.empty(), "ColmapSiftOptions.colmap_executable is empty");
    HDDNET_CHECK(options_.num_threads == -1 || options_.num_threads >= 1,
                 "ColmapSiftOptions.num_threads must be -1 or >= 1, got ", options_.num_threads);
  }

  std::string name() const override { return "colmap_sift"; }
  std::string description() const override {
    return "COLMAP feature_extractor, CPU SIFT, COLMAP defaults except "
           "--SiftExtraction.max_num_features = budget; top-N by scale when COLMAP returns more";
  }

  void Extract(const std::string& image_path, int max_features, FeatureKeypoints* keypoints,
               FeatureDescriptors* descriptors) override {
    std::vector<FeatureKeypoints> k;
    std::vector<FeatureDescriptors> d;
    ExtractBatch({image_path}, max_features, &k, &d);
    *keypoints = std::move(k[0]);
    *descriptors = std::move(d[0]);
  }

  void ExtractBatch(const std::vector<std::string>& image_paths, int max_features,
                    std::vector<FeatureKeypoints>* keypoints,
                    std::vector<FeatureDescriptors>* descriptors) override {
    HDDNET_CHECK(max_features >= 1, "colmap_sift: the budget must be >= 1, got ", max_features);
    static std::atomic<int> counter{0};
    const fs::path base = options_.work_dir.empty() ? fs::temp_directory_path()
                                                    : fs::path(options_.work_dir);
    const fs::path work =
        base / Msg("hddnet_colmap_sift_", getpid(), "_", counter++);
    fs::remove_all(work);
    fs::create_directories(work / "images");
    struct Cleanup {
      fs::path dir;
      bool keep;
      ~Cleanup() {
        std::error_code ec;
        if (!keep) fs::remove_all(dir, ec);
      }
    } cleanup{work, options_.keep_work_dir};

    // Copies with unique names: COLMAP keys images by name, and paths of different
    // sequences share names ("1.ppm").
    std::vector<std::string> names;
    bool same_size = true;
    int width0 = -1, height0 = -1;
    for (size_t i = 0; i < image_paths.size(); ++i) {
      const fs::path src(image_paths[i]);
      HDDNET_CHECK(fs::is_regular_file(src), "colmap_sift: image '", image_paths[i],
                   "' does not exist");
      const std::string name = Msg("image", i, ToLower(src.extension().string()));
      fs::copy_file(src, work / "images" / name, fs::copy_options::overwrite_existing);
      names.push_back(name);
      const cv::Mat img = cv::imread(image_paths[i], cv::IMREAD_UNCHANGED);
      HDDNET_CHECK(!img.empty(), "colmap_sift: cannot read image '", image_paths[i], "'");
      if (width0 < 0) {
        width0 = img.cols;
        height0 = img.rows;
      }
      same_size = same_size && img.cols == width0 && img.rows == height0;
    }

    const std::string db_path = (work / "database.db").string();
    const std::string log_path = (work / "colmap.log").string();
    std::vector<std::string> args = {options_.colmap_executable,
                                     "feature_extractor",
                                     "--database_path",
                                     db_path,
                                     "--image_path",
                                     (work / "images").string(),
                                     "--SiftExtraction.use_gpu",
                                     "0",
                                     "--SiftExtraction.max_num_features",
                                     std::to_string(max_features)};
    // COLMAP refuses images of another size than the single camera's; the camera
    // plays no part in feature extraction, so only share it when sizes agree.
    if (same_size) {
      args.push_back("--ImageReader.single_camera");
      args.push_back("1");
    }
    if (options_.num_threads > 0) {
      args.push_back("--SiftExtraction.num_threads");
      args.push_back(std::to_string(options_.num_threads));
    }
    const int status = RunProgram(args, log_path);
    HDDNET_CHECK(status == 0, "colmap_sift: '", options_.colmap_executable,
                 " feature_extractor' failed with status ", status, " on ", image_paths.size(),
                 " images (first '", image_paths.empty() ? "" : image_paths[0], "'). Log:\n",
                 LogTail(log_path));

    std::map<std::string, ColmapFeatures> features = ReadColmapDatabase(db_path);
    keypoints->assign(image_paths.size(), FeatureKeypoints());
    descriptors->assign(image_paths.size(), FeatureDescriptors());
    for (size_t i = 0; i < image_paths.size(); ++i) {
      auto it = features.find(names[i]);
      HDDNET_CHECK(it != features.end(), "colmap_sift: COLMAP did not extract features for '",
                   image_paths[i], "'. Log:\n", LogTail(log_path));
      (*keypoints)[i] = std::move(it->second.keypoints);
      (*descriptors)[i] = std::move(it->second.descriptors);
    }
  }

 private:
  ColmapSiftOptions options_;
};

}  // namespace

std::unique_ptr<LocalFeatureMethod> CreateOpenCvSiftMethod(const OpenCvSiftOptions& options) {
  return std::make_unique<OpenCvSiftMethod>(options);
}

std::unique_ptr<LocalFeatureMethod> CreateColmapSiftMethod(const ColmapSiftOptions& options) {
  return std::make_unique<ColmapSiftMethod>(options);
}

#ifndef HDDNET_EVALUATION_WITH_HDDNET
// Built without hddnet_features: the method exists by name only.
bool HaveHDDNetMethod() { return false; }
std::unique_ptr<LocalFeatureMethod> CreateHDDNetMethod(const HDDNetMethodOptions&) {
  throw Error(
      "method 'hddnet' is not available: hddnet_evaluation was built without the HDD-Net "
      "extractor (target hddnet_features)");
}
#endif

}  // namespace hddnet
