#include "controllers/feature_extraction.h"

#include <algorithm>

#include <ctime>
#include <filesystem>
#include <future>
#include <iomanip>
#include <map>
#include <optional>
#include <ostream>

#include "database/database.h"
#include "database/write_lock.h"
#include "image/bitmap.h"
#include "image/camera_models.h"
#include "image/image_list.h"
#include "nets/model_file.h"
#include "util/cpu_isa.h"
#include "util/error.h"
#include "util/misc.h"
#include "util/timer.h"

namespace hddnet {

namespace fs = std::filesystem;

void ImageReaderOptions::Check() const {
  CameraModelNameToId(camera_model);  // throws, listing the valid names
  HDDNET_CHECK(!(single_camera && single_camera_per_folder),
               "--ImageReader.single_camera and --ImageReader.single_camera_per_folder are "
               "exclusive");
  HDDNET_CHECK(default_focal_length_factor > 0,
               "--ImageReader.default_focal_length_factor must be > 0");
  if (!camera_params.empty()) ParseCameraParams(CameraModelNameToId(camera_model), camera_params);
  HDDNET_CHECK(mask_path.empty() || fs::is_directory(mask_path), "--ImageReader.mask_path '",
               mask_path, "' is not a folder");
}

void FeatureExtractionOptions::Check() const {
  HDDNET_CHECK(!database_path.empty(), "--database_path is required");
  HDDNET_CHECK(!image_path.empty(), "--image_path is required");
  HDDNET_CHECK(fs::is_directory(image_path), "--image_path '", image_path,
               "' does not exist or is not a folder");
  const fs::path parent = fs::absolute(database_path).parent_path();
  HDDNET_CHECK(fs::is_directory(parent), "--database_path '", database_path, "': folder '",
               parent.string(), "' does not exist");
  HDDNET_CHECK(batch_size > 0, "batch_size must be > 0");
  Shard::Parse(shard, "--shard");
  reader.Check();
  extraction.Check();
}

namespace {

std::string NowUtc() {
  std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

// An image read from disk, ready for the networks.
struct LoadedImage {
  std::string name;
  int width = 0, height = 0;
  cv::Mat gray, mask;
  std::optional<double> exif_focal;
  std::string error;  // non-empty when it could not be read
};

LoadedImage LoadImage(const FeatureExtractionOptions& o, const std::string& name) {
  LoadedImage li;
  li.name = name;
  try {
    const std::string path = (fs::path(o.image_path) / name).string();
    const Bitmap bitmap = ReadBitmap(path, o.reader.apply_exif_orientation);
    li.width = bitmap.width();
    li.height = bitmap.height();
    li.gray = ToGrayFloat(bitmap);
    double focal = 0;
    if (ReadExifFocalLength(path, li.width, li.height, &focal)) li.exif_focal = focal;
    if (!o.reader.mask_path.empty()) {
      // As COLMAP: a missing mask file means no mask; an unreadable one is an error.
      const std::string mask_file = MaskPathForImage(o.reader.mask_path, name);
      if (fs::exists(mask_file)) li.mask = ReadMask(mask_file, li.width, li.height);
    }
  } catch (const std::exception& e) {
    li.error = e.what();
  }
  return li;
}

// What to do with one listed image, decided before any extraction.
struct Plan {
  std::string name;
  std::optional<ImageRecord> existing;
  bool delete_old = false;  // --overwrite on an image that has features
};

// Features ready to be written in the next transaction.
struct Pending {
  Plan plan;
  std::string camera_key;  // non-empty: camera created in this batch under this key
  Camera camera;           // for a new camera
  camera_t camera_id = 0;  // for an existing camera
  FeatureKeypoints keypoints;
  FeatureDescriptors descriptors;
};

class Extraction {
 public:
  Extraction(const FeatureExtractionOptions& o, std::ostream& log, const std::atomic<bool>* stop)
      : o_(o), log_(log), stop_(stop) {}

  FeatureExtractionSummary Run() {
    o_.Check();
    std::vector<std::string> names = ListImages(o_.image_path, o_.image_list_path);
    HDDNET_CHECK(!names.empty(), "no images found in '", o_.image_path, "'",
                 o_.image_list_path.empty() ? "" : " for list '" + o_.image_list_path + "'");
    const Shard shard = Shard::Parse(o_.shard, "--shard");
    if (shard.Active()) {
      const size_t all = names.size();
      names.erase(std::remove_if(names.begin(), names.end(),
                                 [&](const std::string& n) { return !shard.OwnsImage(n); }),
                  names.end());
      log_ << "Shard " << shard.ToString() << ": " << names.size() << " of " << all
           << " images\n";
      // An empty part is a valid outcome of the split, not an error.
      if (names.empty()) {
        lock_ = DatabaseWriteLock::Acquire(o_.database_path, "feature_extractor",
                                           o_.wait_for_lock, log_, stop_);
        db_ = Database::Open(o_.database_path);
        return summary_;
      }
    }
    summary_.num_images = static_cast<int>(names.size());
    model_id_ = CameraModelNameToId(o_.reader.camera_model);

    // The model is loaded before the database is opened: a bad model file must not
    // even create the database.
    extractor_ = FeatureExtractor::Create(o_.extraction);
    signature_ = "feature=" + extractor_->descriptor_type() + ";" +
                 o_.extraction.FeatureAffectingText();
    lock_ = DatabaseWriteLock::Acquire(o_.database_path, "feature_extractor", o_.wait_for_lock,
                                       log_, stop_);
    db_ = Database::Open(o_.database_path);
    if (o_.reader.existing_camera_id >= 0) {
      HDDNET_CHECK(db_->ExistsCamera(static_cast<camera_t>(o_.reader.existing_camera_id)),
                   "--ImageReader.existing_camera_id ", o_.reader.existing_camera_id,
                   " does not exist in '", o_.database_path, "'");
    }

    const std::vector<Plan> plans = MakePlans(names);
    log_ << "Extracting " << plans.size() << " of " << names.size() << " images with "
         << extractor_->descriptor_type() << " (model " << extractor_->model_info().path << "; "
         << o_.extraction.ResolvedPrecision() << (o_.extraction.use_gpu ? " on the GPU" : "")
         << (o_.extraction.ResolvedDescriptorInt8() ? ", int8 descriptor" : "")
         << ", kernels up to " << CpuIsaName(MaxCpuIsa()) << ")\n";
    Timer timer;
    std::vector<Pending> batch;
    std::future<LoadedImage> next;
    if (!plans.empty()) next = std::async(std::launch::async, LoadImage, std::cref(o_), plans[0].name);
    for (size_t i = 0; i < plans.size(); ++i) {
      if (stop_ && stop_->load()) {
        summary_.interrupted = true;
        break;
      }
      LoadedImage img = next.get();
      // Read the next image while the networks run on this one.
      if (i + 1 < plans.size())
        next = std::async(std::launch::async, LoadImage, std::cref(o_), plans[i + 1].name);
      Timer t;
      std::optional<Pending> p;
      try {
        HDDNET_CHECK(img.error.empty(), img.error);
        p = Prepare(plans[i], img);
      } catch (const std::exception& e) {
        Fail(plans[i].name, e.what());
      }
      const int num_keypoints = p ? static_cast<int>(p->keypoints.size()) : -1;
      if (p) {
        batch.push_back(std::move(*p));
        if (static_cast<int>(batch.size()) >= o_.batch_size) Flush(&batch);
      }
      Progress(i + 1, plans.size(), img.name, num_keypoints, t.ElapsedSeconds(),
               timer.ElapsedSeconds());
    }
    if (next.valid()) next.wait();
    Flush(&batch);
    return summary_;
  }

 private:
  // Classifies every listed image: done already, features of another kind, stale
  // HDD-Net features, or to extract. Stale features without --overwrite stop the run
  // here, before anything is written.
  std::vector<Plan> MakePlans(const std::vector<std::string>& names) {
    std::vector<Plan> plans;
    std::vector<std::string> stale;
    for (const auto& name : names) {
      Plan plan;
      plan.name = name;
      plan.existing = db_->ReadImageWithName(name);
      if (plan.existing) {
        // Single-camera runs keep using the cameras of images already in the database.
        RememberCamera(name, plan.existing->camera_id);
        const image_t id = plan.existing->image_id;
        const auto rec = db_->ReadFeatureRecord(id);
        const bool has_keypoints = db_->ExistsKeypoints(id) || db_->ExistsDescriptors(id);
        if (rec && rec->model_hash == extractor_->model_info().hash &&
            rec->options_text == signature_ && has_keypoints) {
          ++summary_.num_already_done;
          continue;
        }
        if (rec || has_keypoints) {
          if (!o_.overwrite) {
            if (rec) {
              stale.push_back(name);
            } else {
              ++summary_.num_other_features;
              log_ << "Skipping '" << name
                   << "': it has features of another kind (e.g. SIFT); --overwrite 1 replaces "
                      "them\n";
            }
            continue;
          }
          plan.delete_old = true;
        }
      }
      plans.push_back(plan);
    }
    if (!stale.empty()) {
      throw Error(Msg("database '", o_.database_path, "': ", stale.size(),
                      " image(s) already have HDD-Net features from another model or other "
                      "extraction options (first: '",
                      stale.front(),
                      "'); nothing was changed. Use the same model and options to resume, or "
                      "--overwrite 1 to re-extract them"));
    }
    return plans;
  }

  std::string CameraKey(const std::string& name) const {
    if (o_.reader.single_camera) return "*";
    if (o_.reader.single_camera_per_folder) return fs::path(name).parent_path().string() + "/";
    return "";
  }

  void RememberCamera(const std::string& name, camera_t id) {
    const std::string key = CameraKey(name);
    if (!key.empty() && !shared_cameras_.count(key)) shared_cameras_[key] = id;
  }

  Pending Prepare(const Plan& plan, const LoadedImage& img) {
    Pending p;
    p.plan = plan;
    if (plan.existing) {
      // Images already in the database keep their camera (COLMAP does the same).
      p.camera_id = plan.existing->camera_id;
      CheckSize(p.camera_id, img);
    } else if (o_.reader.existing_camera_id >= 0) {
      p.camera_id = static_cast<camera_t>(o_.reader.existing_camera_id);
      CheckSize(p.camera_id, img);
    } else {
      const std::string key = CameraKey(plan.name);
      auto it = key.empty() ? shared_cameras_.end() : shared_cameras_.find(key);
      if (it != shared_cameras_.end()) {
        p.camera_id = it->second;
        CheckSize(p.camera_id, img);
      } else if (!key.empty() && pending_cameras_.count(key)) {
        const Camera& c = pending_cameras_[key];
        HDDNET_CHECK(c.width == static_cast<uint64_t>(img.width) &&
                         c.height == static_cast<uint64_t>(img.height),
                     "image is ", img.width, "x", img.height, " but its shared camera is ",
                     c.width, "x", c.height);
        p.camera_key = key;
      } else {
        p.camera = NewCamera(img);
        p.camera_key = key.empty() ? "#" + plan.name : key;
        if (!key.empty()) pending_cameras_[key] = p.camera;
      }
    }
    extractor_->Extract(img.gray, img.mask, &p.keypoints, &p.descriptors);
    return p;
  }

  void CheckSize(camera_t id, const LoadedImage& img) {
    auto it = camera_cache_.find(id);
    if (it == camera_cache_.end()) {
      auto c = db_->ReadCamera(id);
      HDDNET_CHECK(c.has_value(), "camera ", id, " does not exist");
      it = camera_cache_.emplace(id, *c).first;
    }
    HDDNET_CHECK(it->second.width == static_cast<uint64_t>(img.width) &&
                     it->second.height == static_cast<uint64_t>(img.height),
                 "image is ", img.width, "x", img.height, " but its camera ", id, " is ",
                 it->second.width, "x", it->second.height);
  }

  Camera NewCamera(const LoadedImage& img) const {
    Camera c;
    c.model_id = model_id_;
    c.width = static_cast<uint64_t>(img.width);
    c.height = static_cast<uint64_t>(img.height);
    if (!o_.reader.camera_params.empty()) {
      c.params = ParseCameraParams(model_id_, o_.reader.camera_params);
      c.prior_focal_length = true;
    } else {
      const double focal =
          img.exif_focal ? *img.exif_focal
                         : o_.reader.default_focal_length_factor * std::max(img.width, img.height);
      c.params = CameraModelInitialParams(model_id_, focal, c.width, c.height);
      c.prior_focal_length = img.exif_focal.has_value();
    }
    return c;
  }

  // One transaction per batch: either every image of it is written completely, or none.
  void Flush(std::vector<Pending>* batch) {
    if (batch->empty()) return;
    std::map<std::string, camera_t> created;
    {
      Database::Transaction txn(db_.get());
      for (auto& p : *batch) {
        camera_t camera_id = p.camera_id;
        if (!p.camera_key.empty()) {
          auto it = created.find(p.camera_key);
          if (it == created.end()) {
            const Camera& c = p.camera.width ? p.camera : pending_cameras_.at(p.camera_key);
            it = created.emplace(p.camera_key, db_->WriteCamera(c)).first;
          }
          camera_id = it->second;
        }
        image_t image_id;
        if (p.plan.existing) {
          image_id = p.plan.existing->image_id;
          if (p.plan.delete_old) db_->DeleteFeatures(image_id);
        } else {
          ImageRecord rec;
          rec.name = p.plan.name;
          rec.camera_id = camera_id;
          image_id = db_->WriteImage(rec);
        }
        db_->WriteKeypoints(image_id, p.keypoints);
        db_->WriteDescriptors(image_id, p.descriptors);
        FeatureRecord fr;
        fr.image_id = image_id;
        fr.descriptor_dim = static_cast<int>(p.descriptors.cols());
        fr.model_hash = extractor_->model_info().hash;
        fr.options_text = signature_;
        fr.num_keypoints = static_cast<int>(p.keypoints.size());
        fr.created_utc = NowUtc();
        db_->WriteFeatureRecord(fr);
      }
      txn.Commit();
    }
    for (const auto& [key, id] : created) {
      if (key[0] != '#') {
        shared_cameras_[key] = id;
        pending_cameras_.erase(key);
      }
    }
    summary_.num_extracted += static_cast<int>(batch->size());
    batch->clear();
  }

  void Fail(const std::string& name, const std::string& why) {
    summary_.failures.push_back(name + ": " + why);
    log_ << "ERROR: image '" << (fs::path(o_.image_path) / name).string() << "': " << why << "\n";
  }

  void Progress(size_t done, size_t total, const std::string& name, int num_keypoints,
                double seconds, double elapsed) {
    const double rate = done / std::max(elapsed, 1e-9);
    log_ << "[" << done << "/" << total << "] " << name << ": ";
    if (num_keypoints >= 0) {
      log_ << num_keypoints << " keypoints";
    } else {
      log_ << "failed";
    }
    log_ << std::fixed << std::setprecision(2) << " in " << seconds << " s | " << rate
         << " images/s, " << FormatDuration(elapsed) << " elapsed, "
         << FormatDuration((total - done) / std::max(rate, 1e-9)) << " left" << std::endl
         << std::defaultfloat;
    // max_num_features is an upper bound: an image without detail gets none, which is
    // not an error (the line format above stays as scripts parse it).
    if (num_keypoints == 0)
      log_ << "  " << name << ": no keypoints: no peak passes the contrast, edge and border "
           << "tests (a blank, constant or flat image)" << std::endl;
  }

  const FeatureExtractionOptions& o_;
  std::ostream& log_;
  const std::atomic<bool>* stop_;
  FeatureExtractionSummary summary_;
  std::unique_ptr<FeatureExtractor> extractor_;
  std::unique_ptr<DatabaseWriteLock> lock_;  // outlives db_: declared first
  std::unique_ptr<Database> db_;
  std::string signature_;
  int model_id_ = 0;
  std::map<std::string, camera_t> shared_cameras_;  // key -> camera in the database
  std::map<std::string, Camera> pending_cameras_;   // key -> camera not yet written
  std::map<camera_t, Camera> camera_cache_;
};

}  // namespace

FeatureExtractionSummary RunFeatureExtraction(const FeatureExtractionOptions& options,
                                              std::ostream& log, const std::atomic<bool>* stop) {
  return Extraction(options, log, stop).Run();
}

}  // namespace hddnet
