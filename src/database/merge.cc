#include "database/merge.h"

#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <tuple>

#include "database/database.h"
#include "util/error.h"

namespace hddnet {
namespace fs = std::filesystem;

void DatabaseMergeOptions::Check() const {
  HDDNET_CHECK(!input_paths.empty(), "database_merger: no input databases");
  HDDNET_CHECK(!output_path.empty(), "database_merger: the merged database path is required");
  std::set<std::string> seen;
  std::error_code ec;
  for (const auto& p : input_paths) {
    HDDNET_CHECK(fs::is_regular_file(p, ec), "database_merger: input '", p, "' does not exist");
    HDDNET_CHECK(seen.insert(fs::weakly_canonical(p, ec).string()).second,
                 "database_merger: input '", p, "' is given twice");
  }
  HDDNET_CHECK(!fs::exists(output_path, ec), "database_merger: '", output_path,
               "' exists; refusing to overwrite it (merge into a new file)");
  const fs::path parent = fs::absolute(output_path).parent_path();
  HDDNET_CHECK(fs::is_directory(parent, ec), "database_merger: folder '", parent.string(),
               "' of the merged database does not exist");
}

namespace {

using CameraKey = std::tuple<int, uint64_t, uint64_t, std::vector<double>, bool>;
CameraKey KeyOf(const Camera& c) {
  return {c.model_id, c.width, c.height, c.params, c.prior_focal_length};
}

bool SameKeypoints(const FeatureKeypoints& a, const FeatureKeypoints& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (a[i].x != b[i].x || a[i].y != b[i].y || a[i].scale != b[i].scale ||
        a[i].orientation != b[i].orientation)
      return false;
  }
  return true;
}

struct Source {
  size_t input = 0;  // index into the inputs
  ImageRecord image;
};

void Merge(const DatabaseMergeOptions& o, const std::vector<std::unique_ptr<Database>>& in,
           Database* out, DatabaseMergeSummary* s, std::ostream& log) {
  // Every image by name, from the first input that has it with features (or at all).
  std::map<std::string, Source> sources;
  std::map<std::string, int> copies;
  std::vector<std::vector<ImageRecord>> images(in.size());  // each input's, read once
  for (size_t i = 0; i < in.size(); ++i) images[i] = in[i]->ReadAllImages();
  for (size_t i = 0; i < in.size(); ++i) {
    for (const ImageRecord& image : images[i]) {
      ++copies[image.name];
      auto it = sources.find(image.name);
      if (it == sources.end() ||
          (!in[it->second.input]->ExistsKeypoints(it->second.image.image_id) &&
           in[i]->ExistsKeypoints(image.image_id))) {
        sources[image.name] = {i, image};
      }
    }
  }
  // Copies elsewhere must agree with the source.
  for (size_t i = 0; i < in.size(); ++i) {
    for (const ImageRecord& image : images[i]) {
      const Source& src = sources.at(image.name);
      if (src.input == i) continue;
      const Database& a = *in[src.input];
      const Database& b = *in[i];
      const std::string what = Msg("database_merger: image '", image.name, "' differs between '",
                                   a.path(), "' and '", b.path(), "': ");
      HDDNET_CHECK(KeyOf(*a.ReadCamera(src.image.camera_id)) == KeyOf(*b.ReadCamera(image.camera_id)),
                   what, "camera");
      if (!b.ExistsKeypoints(image.image_id)) continue;
      HDDNET_CHECK(SameKeypoints(a.ReadKeypoints(src.image.image_id), b.ReadKeypoints(image.image_id)),
                   what, "keypoints");
      HDDNET_CHECK(a.ExistsDescriptors(src.image.image_id) == b.ExistsDescriptors(image.image_id),
                   what, "descriptors in one only");
      if (b.ExistsDescriptors(image.image_id)) {
        HDDNET_CHECK(a.ReadDescriptorsFloat(src.image.image_id) == b.ReadDescriptorsFloat(image.image_id),
                     what, "descriptors");
      }
    }
  }
  for (const auto& [name, n] : copies) s->num_shared_images += n > 1;

  Database::Transaction transaction(out);
  std::map<std::pair<size_t, camera_t>, camera_t> camera_ids;
  std::map<CameraKey, camera_t> camera_by_key;
  std::vector<std::map<image_t, image_t>> image_ids(in.size());  // per input: old -> new
  std::map<std::string, image_t> new_id_of;
  image_t next_id = 1;
  for (const auto& [name, src] : sources) {
    const Database& db = *in[src.input];
    const auto cam_key = std::make_pair(src.input, src.image.camera_id);
    auto c = camera_ids.find(cam_key);
    if (c == camera_ids.end()) {
      Camera camera = *db.ReadCamera(src.image.camera_id);
      camera_t id = 0;
      if (o.merge_identical_cameras) {
        auto k = camera_by_key.find(KeyOf(camera));
        if (k != camera_by_key.end()) id = k->second;
      }
      if (id == 0) {
        camera.camera_id = static_cast<camera_t>(s->num_cameras + 1);
        id = out->WriteCamera(camera, true);
        ++s->num_cameras;
        camera_by_key[KeyOf(camera)] = id;
      }
      c = camera_ids.emplace(cam_key, id).first;
    }
    ImageRecord image = src.image;
    image.image_id = next_id++;
    image.camera_id = c->second;
    out->WriteImage(image, true);
    new_id_of[name] = image.image_id;
    ++s->num_images;
    if (db.ExistsKeypoints(src.image.image_id)) {
      out->WriteKeypoints(image.image_id, db.ReadKeypoints(src.image.image_id));
      ++s->num_features;
    }
    if (db.ExistsDescriptors(src.image.image_id)) {
      // Only ours: COLMAP's uint8 SIFT rows are refused by ReadDescriptorsFloat.
      out->WriteDescriptors(image.image_id, db.ReadDescriptorsFloat(src.image.image_id));
    }
    if (db.HasFeatureRecordsTable()) {
      if (auto record = db.ReadFeatureRecord(src.image.image_id)) {
        record->image_id = image.image_id;
        out->WriteFeatureRecord(*record);
      }
    }
  }
  for (size_t i = 0; i < in.size(); ++i)
    for (const ImageRecord& image : images[i])
      image_ids[i][image.image_id] = new_id_of.at(image.name);

  for (size_t i = 0; i < in.size(); ++i) {
    const Database& db = *in[i];
    int n_matches = 0, n_geometries = 0;
    for (const auto& [a, b] : db.ReadMatchedPairs()) {
      const image_t na = image_ids[i].at(a), nb = image_ids[i].at(b);
      const FeatureMatches m = db.ReadMatches(a, b);  // in (a, b) order, as written below
      if (out->ExistsMatches(na, nb)) {
        HDDNET_CHECK(out->ReadMatches(na, nb) == m, "database_merger: the matches of pair (",
                     db.ReadImage(a)->name, ", ", db.ReadImage(b)->name, ") in '", db.path(),
                     "' differ from those of an earlier input");
        ++s->num_shared_pairs;
        continue;
      }
      out->WriteMatches(na, nb, m);
      ++s->num_matches_rows;
      ++n_matches;
    }
    for (const auto& [a, b] : db.ReadTwoViewGeometryPairs()) {
      const image_t na = image_ids[i].at(a), nb = image_ids[i].at(b);
      const TwoViewGeometry g = *db.ReadTwoViewGeometry(a, b);
      if (out->ExistsTwoViewGeometry(na, nb)) {
        const TwoViewGeometry e = *out->ReadTwoViewGeometry(na, nb);
        HDDNET_CHECK(e.config == g.config && e.inlier_matches == g.inlier_matches,
                     "database_merger: the two-view geometry of pair (", db.ReadImage(a)->name,
                     ", ", db.ReadImage(b)->name, ") in '", db.path(),
                     "' differs from that of an earlier input");
        ++s->num_shared_pairs;
        continue;
      }
      out->WriteTwoViewGeometry(na, nb, g);
      ++s->num_two_view_rows;
      ++n_geometries;
    }
    log << "  " << db.path() << ": " << db.NumImages() << " images, " << n_matches
        << " matches rows, " << n_geometries << " two-view geometries taken" << std::endl;
  }
  transaction.Commit();
}

}  // namespace

DatabaseMergeSummary MergeDatabases(const DatabaseMergeOptions& options, std::ostream& log) {
  options.Check();
  std::vector<std::unique_ptr<Database>> inputs;
  for (const auto& p : options.input_paths) inputs.push_back(Database::OpenReadOnly(p));
  log << "Merging " << inputs.size() << " databases into " << options.output_path << std::endl;

  const std::string partial = Msg(options.output_path, ".partial-", getpid());
  auto remove_partial = [&] {
    std::error_code ec;
    for (const char* suffix : {"", "-wal", "-shm", "-journal"}) fs::remove(partial + suffix, ec);
  };
  remove_partial();
  DatabaseMergeSummary summary;
  try {
    {
      auto out = Database::Open(partial);
      Merge(options, inputs, out.get(), &summary, log);
    }  // closed: the WAL is checkpointed into the file
    // link(2) fails if the output appeared meanwhile: never overwrite.
    HDDNET_CHECK(::link(partial.c_str(), options.output_path.c_str()) == 0, "database_merger: "
                 "cannot create '", options.output_path, "': ", std::strerror(errno));
  } catch (...) {
    remove_partial();
    throw;
  }
  remove_partial();
  return summary;
}

}  // namespace hddnet
