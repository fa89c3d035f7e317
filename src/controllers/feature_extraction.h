#pragma once
// The feature_extractor pipeline: list images, assign cameras as COLMAP's ImageReader
// does, extract HDD-Net features, and write everything into a COLMAP 3.8 database in
// per-batch transactions, resuming where an earlier run stopped.
#include <atomic>
#include <iosfwd>
#include <string>
#include <vector>

#include "features/extractor.h"
#include "util/shard.h"

namespace hddnet {

// COLMAP 3.8's ImageReaderOptions (same names and defaults).
struct ImageReaderOptions {
  std::string camera_model = "SIMPLE_RADIAL";
  bool single_camera = false;
  bool single_camera_per_folder = false;
  int existing_camera_id = -1;
  // Comma-separated; when given, the focal length counts as a prior.
  std::string camera_params;
  // Focal length = factor * max(width, height) when EXIF has none.
  double default_focal_length_factor = 1.2;
  // Masks: mask_path/<image name>.png, 0 = no keypoints there.
  std::string mask_path;
  // COLMAP 3.8 ignores EXIF orientation; keypoints must agree with the stored size.
  bool apply_exif_orientation = false;
  void Check() const;
};

struct FeatureExtractionOptions {
  std::string database_path;
  std::string image_path;
  std::string image_list_path;
  ImageReaderOptions reader;
  HDDNetExtractionOptions extraction;
  // Re-extract images that already have features (ours with other settings, or another
  // kind, e.g. COLMAP's SIFT). Their matches are deleted with them.
  bool overwrite = false;
  // Images per database transaction.
  int batch_size = 4;
  // Another run writing the database (DatabaseWriteLock): wait for it, or refuse.
  bool wait_for_lock = true;
  // "K/N": only this part of the images (util/shard.h), each part into its own database,
  // joined by database_merger; "" = all.
  std::string shard;
  void Check() const;
};

struct FeatureExtractionSummary {
  int num_images = 0;            // in the list
  int num_extracted = 0;         // written by this run
  int num_already_done = 0;      // resumed: same model and options
  int num_other_features = 0;    // left untouched: features of another kind
  std::vector<std::string> failures;  // "name: reason"
  bool interrupted = false;
  // 0 only when every image has HDD-Net features of these settings afterwards.
  bool Complete() const {
    return !interrupted && failures.empty() && num_other_features == 0 &&
           num_extracted + num_already_done == num_images;
  }
};

// Throws Error before touching the database for problems of the whole run (bad
// options, missing folder, unreadable model, a database that is not COLMAP's, images
// extracted with other settings without overwrite). Problems of single images are
// reported in the summary and leave no rows for them. `stop` (e.g. set by SIGINT)
// ends the run after the current image, with everything finished so far committed.
FeatureExtractionSummary RunFeatureExtraction(const FeatureExtractionOptions& options,
                                              std::ostream& log,
                                              const std::atomic<bool>* stop = nullptr);

}  // namespace hddnet
