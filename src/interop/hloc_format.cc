#include "interop/hloc_format.h"

#include <hdf5.h>

#include <cmath>
#include <filesystem>
#include <map>
#include <functional>
#include <set>

#include "database/database.h"
#include "image/camera_models.h"
#include "util/error.h"
#include "util/hash.h"
#include "util/misc.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

constexpr const char* kFeatureSignature = "feature=hloc";

// An HDF5 handle closed by `close` on scope exit.
class Handle {
 public:
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  ~Handle() {
    if (id_ >= 0) close_(id_);
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  hid_t get() const { return id_; }
  bool ok() const { return id_ >= 0; }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

void Quiet() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }  // errors become ours

// True if every component of `path` exists (H5Lexists fails on a missing parent).
bool Exists(hid_t file, const std::string& path) {
  std::string prefix;
  for (const auto& part : Split(path, '/')) {
    if (part.empty()) continue;
    prefix += (prefix.empty() ? "" : "/") + part;
    if (H5Lexists(file, prefix.c_str(), H5P_DEFAULT) <= 0) return false;
  }
  return !prefix.empty();
}

void WriteDataset(hid_t file, const std::string& path, const std::vector<hsize_t>& dims,
                  hid_t file_type, hid_t memory_type, const void* data,
                  const std::string& h5_path) {
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  H5Pset_create_intermediate_group(lcpl.get(), 1);
  Handle space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose);
  Handle ds(H5Dcreate2(file, path.c_str(), file_type, space.get(), lcpl.get(), H5P_DEFAULT,
                       H5P_DEFAULT),
            H5Dclose);
  HDDNET_CHECK(ds.ok(), "HDF5 file '", h5_path, "': cannot create dataset '", path, "'");
  HDDNET_CHECK(H5Dwrite(ds.get(), memory_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) >= 0,
               "HDF5 file '", h5_path, "': cannot write dataset '", path, "'");
}

// A dataset's shape and values, converted to `memory_type` by HDF5 (float16 included).
template <typename T>
std::vector<T> ReadDataset(hid_t file, const std::string& path, hid_t memory_type,
                           std::vector<hsize_t>* dims, const std::string& h5_path) {
  Handle ds(H5Dopen2(file, path.c_str(), H5P_DEFAULT), H5Dclose);
  HDDNET_CHECK(ds.ok(), "HDF5 file '", h5_path, "': no dataset '", path, "'");
  Handle space(H5Dget_space(ds.get()), H5Sclose);
  const int ndims = H5Sget_simple_extent_ndims(space.get());
  HDDNET_CHECK(ndims >= 0 && ndims <= 4, "HDF5 file '", h5_path, "': dataset '", path,
               "' has ", ndims, " dimensions");
  dims->assign(static_cast<size_t>(ndims), 0);
  H5Sget_simple_extent_dims(space.get(), dims->data(), nullptr);
  size_t n = 1;
  for (hsize_t d : *dims) n *= static_cast<size_t>(d);
  std::vector<T> values(n);
  if (n > 0) {
    HDDNET_CHECK(H5Dread(ds.get(), memory_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()) >= 0,
                 "HDF5 file '", h5_path, "': cannot read dataset '", path,
                 "' as numbers of the expected kind");
  }
  return values;
}

std::string Dash(const std::string& name) {
  std::string s = name;
  for (char& c : s)
    if (c == '/') c = '-';
  return s;
}

// Image names in a features file: every group holding a `keypoints` dataset.
std::vector<std::string> FeatureGroups(hid_t file) {
  std::vector<std::string> names;
  auto visit = [](hid_t, const char* name, const H5O_info_t* info, void* data) -> herr_t {
    const std::string n = name;
    const std::string suffix = "/keypoints";
    if (info->type == H5O_TYPE_DATASET && n.size() > suffix.size() &&
        n.compare(n.size() - suffix.size(), suffix.size(), suffix) == 0)
      static_cast<std::vector<std::string>*>(data)->push_back(n.substr(0, n.size() - suffix.size()));
    return 0;
  };
  H5Ovisit(file, H5_INDEX_NAME, H5_ITER_INC, visit, &names);
  return names;
}

}  // namespace

std::string HlocPairKey(const std::string& a, const std::string& b) {
  return Dash(a) + "/" + Dash(b);
}
std::string HlocPairKeyOld(const std::string& a, const std::string& b) {
  return Dash(a) + "_" + Dash(b);
}

void HlocExportOptions::Check() const {
  HDDNET_CHECK(fs::is_regular_file(database_path), "database '", database_path,
               "' does not exist");
  HDDNET_CHECK(!features_path.empty() || !matches_path.empty(),
               "a features or a matches file to write is required");
}

void HlocImportOptions::Check() const {
  HDDNET_CHECK(!database_path.empty(), "--database_path is required");
  HDDNET_CHECK(!features_path.empty() || !matches_path.empty(),
               "a features or a matches file to read is required");
  HDDNET_CHECK(features_path.empty() || fs::is_regular_file(features_path), "features file '",
               features_path, "' does not exist");
  HDDNET_CHECK(matches_path.empty() || fs::is_regular_file(matches_path), "matches file '",
               matches_path, "' does not exist");
  HDDNET_CHECK(matches_path.empty() || fs::is_regular_file(pairs_path),
               "--pairs_path must name hloc's pairs file when --matches_path is given");
  CameraModelNameToId(camera_model);
  HDDNET_CHECK(default_focal_length_factor > 0, "default_focal_length_factor must be > 0");
}

HlocSummary ExportHlocFiles(const HlocExportOptions& options) {
  options.Check();
  Quiet();
  auto db = Database::Open(options.database_path);
  HlocSummary s;
  // Written next to the target and renamed: a failed export leaves no half file.
  const std::string tmp = options.features_path + ".tmp";
  if (!options.features_path.empty()) {
    Handle file(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
    HDDNET_CHECK(file.ok(), "cannot create HDF5 file '", tmp, "'");
    for (const auto& image : db->ReadAllImages()) {
      if (!db->ExistsDescriptors(image.image_id) || !db->ReadFeatureRecord(image.image_id))
        continue;
      const FeatureKeypoints k = db->ReadKeypoints(image.image_id);
      const FeatureDescriptors d = db->ReadDescriptorsFloat(image.image_id);
      const auto camera = db->ReadCamera(image.camera_id);
      std::vector<float> kp, scores, desc(static_cast<size_t>(d.size()));
      for (size_t i = 0; i < k.size(); ++i) {
        kp.insert(kp.end(), {k[i].x - static_cast<float>(kColmapPixelOffset),
                             k[i].y - static_cast<float>(kColmapPixelOffset)});
        scores.push_back(1.0f - static_cast<float>(i) / static_cast<float>(k.size()));
      }
      for (Eigen::Index r = 0; r < d.rows(); ++r)  // D x N
        for (Eigen::Index c = 0; c < d.cols(); ++c) desc[c * d.rows() + r] = d(r, c);
      const std::vector<int64_t> size = {static_cast<int64_t>(camera ? camera->width : 0),
                                         static_cast<int64_t>(camera ? camera->height : 0)};
      const std::string g = image.name + "/";
      WriteDataset(file.get(), g + "keypoints", {k.size(), 2}, H5T_IEEE_F32LE, H5T_NATIVE_FLOAT,
                   kp.data(), tmp);
      WriteDataset(file.get(), g + "descriptors",
                   {static_cast<hsize_t>(d.cols()), static_cast<hsize_t>(d.rows())},
                   H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, desc.data(), tmp);
      WriteDataset(file.get(), g + "scores", {k.size()}, H5T_IEEE_F32LE, H5T_NATIVE_FLOAT,
                   scores.data(), tmp);
      WriteDataset(file.get(), g + "image_size", {2}, H5T_STD_I64LE, H5T_NATIVE_INT64,
                   size.data(), tmp);
      ++s.num_images;
    }
  }
  if (!options.features_path.empty()) fs::rename(tmp, options.features_path);
  if (options.matches_path.empty()) return s;
  const std::string mtmp = options.matches_path + ".tmp";
  {
    Handle file(H5Fcreate(mtmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
    HDDNET_CHECK(file.ok(), "cannot create HDF5 file '", mtmp, "'");
    std::map<image_t, std::string> names;
    for (const auto& image : db->ReadAllImages()) names[image.image_id] = image.name;
    for (const auto& [a, b] : db->ReadMatchedPairs()) {  // (smaller id, larger id)
      const FeatureMatches m = db->ReadMatches(a, b);
      std::vector<int32_t> matches0(db->NumKeypoints(a), -1);
      std::vector<float> scores0(matches0.size(), 0.0f);
      for (const auto& [x, y] : m) {
        matches0.at(x) = static_cast<int32_t>(y);
        scores0.at(x) = 1.0f;  // the database keeps no match scores
      }
      const std::string g = HlocPairKey(names.at(a), names.at(b)) + "/";
      WriteDataset(file.get(), g + "matches0", {matches0.size()}, H5T_STD_I32LE,
                   H5T_NATIVE_INT32, matches0.data(), mtmp);
      WriteDataset(file.get(), g + "matching_scores0", {scores0.size()}, H5T_IEEE_F32LE,
                   H5T_NATIVE_FLOAT, scores0.data(), mtmp);
      ++s.num_pairs;
    }
  }
  fs::rename(mtmp, options.matches_path);
  return s;
}

namespace {
void ImportFeatures(const HlocImportOptions& options, Database* db, HlocSummary* summary) {
  HlocSummary& s = *summary;
  const int model_id = CameraModelNameToId(options.camera_model);
  Handle features(H5Fopen(options.features_path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  HDDNET_CHECK(features.ok(), "'", options.features_path, "' is not an HDF5 file");
  const std::vector<std::string> names = FeatureGroups(features.get());
  HDDNET_CHECK(!names.empty(), "HDF5 file '", options.features_path,
               "' has no group with a 'keypoints' dataset (not an hloc features file?)");
  const std::string model_hash = "hloc:" + HashFile(options.features_path);
  Database::Transaction txn(db);
  {
    for (const std::string& name : names) {
      auto image = db->ReadImageWithName(name);
      if (image && db->ExistsKeypoints(image->image_id)) {
        ++s.num_skipped;
        continue;
      }
      std::vector<hsize_t> kd, dd, sd;
      const auto kp = ReadDataset<float>(features.get(), name + "/keypoints", H5T_NATIVE_FLOAT,
                                         &kd, options.features_path);
      HDDNET_CHECK(kd.size() == 2 && kd[1] == 2, "HDF5 file '", options.features_path, "': '",
                   name, "/keypoints' is not N x 2");
      const size_t n = static_cast<size_t>(kd[0]);
      const auto desc = ReadDataset<float>(features.get(), name + "/descriptors",
                                           H5T_NATIVE_FLOAT, &dd, options.features_path);
      HDDNET_CHECK(dd.size() == 2 && dd[1] == n, "HDF5 file '", options.features_path, "': '",
                   name, "/descriptors' is not D x ", n);
      if (!image) {
        HDDNET_CHECK(Exists(features.get(), name + "/image_size"), "HDF5 file '",
                     options.features_path, "': '", name,
                     "' has no image_size, and the database has no such image to take it from");
        std::vector<hsize_t> id;
        const auto size = ReadDataset<int64_t>(features.get(), name + "/image_size",
                                               H5T_NATIVE_INT64, &id, options.features_path);
        HDDNET_CHECK(size.size() == 2 && size[0] > 0 && size[1] > 0, "HDF5 file '",
                     options.features_path, "': '", name, "/image_size' is not [w, h]");
        Camera camera;
        camera.model_id = model_id;
        camera.width = static_cast<uint64_t>(size[0]);
        camera.height = static_cast<uint64_t>(size[1]);
        camera.params = CameraModelInitialParams(
            model_id, options.default_focal_length_factor * std::max(size[0], size[1]),
            camera.width, camera.height);
        ImageRecord record;
        record.name = name;
        record.camera_id = db->WriteCamera(camera);
        record.image_id = db->WriteImage(record);
        image = record;
      }
      FeatureKeypoints k(n);
      for (size_t i = 0; i < n; ++i) {
        k[i].x = kp[2 * i] + static_cast<float>(kColmapPixelOffset);
        k[i].y = kp[2 * i + 1] + static_cast<float>(kColmapPixelOffset);
      }
      FeatureDescriptors d(static_cast<Eigen::Index>(n), static_cast<Eigen::Index>(dd[0]));
      for (Eigen::Index r = 0; r < d.rows(); ++r)
        for (Eigen::Index c = 0; c < d.cols(); ++c) d(r, c) = desc[c * d.rows() + r];
      db->WriteKeypoints(image->image_id, k);
      db->WriteDescriptors(image->image_id, d);
      FeatureRecord fr;
      fr.image_id = image->image_id;
      fr.descriptor_dim = static_cast<int>(d.cols());
      fr.model_hash = model_hash;
      fr.options_text = kFeatureSignature;
      fr.num_keypoints = static_cast<int>(n);
      fr.created_utc = "imported";
      db->WriteFeatureRecord(fr);
      ++s.num_images;
    }
  }
  txn.Commit();
}
}  // namespace

HlocSummary ImportHlocFiles(const HlocImportOptions& options) {
  options.Check();
  Quiet();
  HlocSummary s;
  // Both files are checked before the database is opened (or created).
  for (const std::string* path : {&options.features_path, &options.matches_path}) {
    HDDNET_CHECK(path->empty() || H5Fis_hdf5(path->c_str()) > 0, "'", *path,
                 "' is not an HDF5 file");
  }
  auto db = Database::Open(options.database_path);
  if (!options.features_path.empty()) ImportFeatures(options, db.get(), &s);
  if (options.matches_path.empty()) return s;
  Handle matches(H5Fopen(options.matches_path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  HDDNET_CHECK(matches.ok(), "'", options.matches_path, "' is not an HDF5 file");
  Database::Transaction txn(db.get());
  std::set<std::pair<image_t, image_t>> done;
  ForEachDataLine(options.pairs_path, [&](const std::string& line, int line_no) {
    const auto parts = Split(line, ' ');
    std::vector<std::string> words;
    for (const auto& p : parts)
      if (!p.empty()) words.push_back(p);
    HDDNET_CHECK(words.size() >= 2, options.pairs_path, ":", line_no,
                 ": expected two image names");
    const auto a = db->ReadImageWithName(words[0]);
    const auto b = db->ReadImageWithName(words[1]);
    HDDNET_CHECK(a && b, options.pairs_path, ":", line_no, ": image '",
                 a ? words[1] : words[0], "' is not in the database");
    if (a->image_id == b->image_id || db->ExistsMatches(a->image_id, b->image_id) ||
        !done.insert(std::minmax(a->image_id, b->image_id)).second)
      return;
    // hloc's find_pair: the new key, the reversed one, then the old naming.
    bool reversed = false;
    std::string key = HlocPairKey(a->name, b->name);
    if (!Exists(matches.get(), key + "/matches0")) {
      if (Exists(matches.get(), HlocPairKey(b->name, a->name) + "/matches0")) {
        key = HlocPairKey(b->name, a->name);
        reversed = true;
      } else if (Exists(matches.get(), HlocPairKeyOld(a->name, b->name) + "/matches0")) {
        key = HlocPairKeyOld(a->name, b->name);
      } else if (Exists(matches.get(), HlocPairKeyOld(b->name, a->name) + "/matches0")) {
        key = HlocPairKeyOld(b->name, a->name);
        reversed = true;
      } else {
        throw Error(Msg(options.matches_path, ": no matches for the pair '", a->name, "' '",
                        b->name, "' (", options.pairs_path, ":", line_no, ")"));
      }
    }
    const image_t first = reversed ? b->image_id : a->image_id;
    const image_t second = reversed ? a->image_id : b->image_id;
    std::vector<hsize_t> md, sd;
    const auto m0 = ReadDataset<int32_t>(matches.get(), key + "/matches0", H5T_NATIVE_INT32, &md,
                                         options.matches_path);
    std::vector<float> sc;
    if (Exists(matches.get(), key + "/matching_scores0"))
      sc = ReadDataset<float>(matches.get(), key + "/matching_scores0", H5T_NATIVE_FLOAT, &sd,
                              options.matches_path);
    const size_t n1 = db->NumKeypoints(first), n2 = db->NumKeypoints(second);
    HDDNET_CHECK(m0.size() == n1, options.matches_path, ": '", key, "/matches0' has ", m0.size(),
                 " entries, image '", reversed ? b->name : a->name, "' has ", n1, " keypoints");
    FeatureMatches pairs;
    for (size_t i = 0; i < m0.size(); ++i) {
      if (m0[i] < 0) continue;
      HDDNET_CHECK(static_cast<size_t>(m0[i]) < n2, options.matches_path, ": '", key,
                   "/matches0' has index ", m0[i], " for an image of ", n2, " keypoints");
      if (!sc.empty() && i < sc.size() && sc[i] < options.min_match_score) continue;
      pairs.emplace_back(static_cast<uint32_t>(i), static_cast<uint32_t>(m0[i]));
    }
    db->WriteMatches(first, second, pairs);
    ++s.num_pairs;
  });
  txn.Commit();
  return s;
}

}  // namespace hddnet
