#include "interop/hloc_format.h"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <filesystem>

#include "database/database.h"
#include "testing/error_text.h"
#include "testing/test_dir.h"
#include "util/misc.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

fs::path TestDir(const std::string& name) { return testing::FreshTestDir("interop_hloc/" + name); }

// h5py's float16 (numpy's half), which hloc writes by default (as_half).
hid_t Float16() {
  const hid_t t = H5Tcopy(H5T_IEEE_F32LE);
  H5Tset_fields(t, 15, 10, 5, 0, 10);
  H5Tset_size(t, 2);
  H5Tset_ebias(t, 15);
  return t;
}

// Writes a dataset as h5py does for hloc: intermediate groups from '/' in the path.
template <typename T>
void Put(hid_t file, const std::string& path, std::vector<hsize_t> dims, hid_t file_type,
         hid_t memory_type, const std::vector<T>& data) {
  const hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
  H5Pset_create_intermediate_group(lcpl, 1);
  const hid_t space = H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
  const hid_t ds = H5Dcreate2(file, path.c_str(), file_type, space, lcpl, H5P_DEFAULT, H5P_DEFAULT);
  ASSERT_GE(ds, 0) << path;
  ASSERT_GE(H5Dwrite(ds, memory_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()), 0);
  H5Dclose(ds);
  H5Sclose(space);
  H5Pclose(lcpl);
}

TEST(HlocFormat, PairKeysAreHlocs) {
  EXPECT_EQ(HlocPairKey("db/a.jpg", "query/b.jpg"), "db-a.jpg/query-b.jpg");
  EXPECT_EQ(HlocPairKeyOld("db/a.jpg", "b.jpg"), "db-a.jpg_b.jpg");
}

// A features.h5 and matches.h5 laid out as hloc writes them (float16, nested names,
// -1 for unmatched keypoints, a reversed pair), imported into a new database.
TEST(HlocFormat, ImportsFilesLaidOutAsHlocWritesThem) {
  const fs::path dir = TestDir("import");
  const std::string features = (dir / "features.h5").string();
  const std::string matches = (dir / "matches.h5").string();
  const hid_t half = Float16();
  {
    const hid_t f = H5Fcreate(features.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    // 3 keypoints, 4-d descriptors (D x N), in hloc's 0-based pixel convention.
    Put<float>(f, "db/a.jpg/keypoints", {3, 2}, half, H5T_NATIVE_FLOAT, {0, 0, 10, 5, 20.5f, 7});
    Put<float>(f, "db/a.jpg/descriptors", {4, 3}, half, H5T_NATIVE_FLOAT,
               {1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0});
    Put<float>(f, "db/a.jpg/scores", {3}, half, H5T_NATIVE_FLOAT, {0.9f, 0.5f, 0.25f});
    Put<int64_t>(f, "db/a.jpg/image_size", {2}, H5T_STD_I64LE, H5T_NATIVE_INT64, {640, 480});
    Put<float>(f, "b.jpg/keypoints", {2, 2}, half, H5T_NATIVE_FLOAT, {1, 1, 2, 2});
    Put<float>(f, "b.jpg/descriptors", {4, 2}, half, H5T_NATIVE_FLOAT, {1, 0, 0, 1, 0, 0, 0, 0});
    Put<int64_t>(f, "b.jpg/image_size", {2}, H5T_STD_I64LE, H5T_NATIVE_INT64, {320, 200});
    H5Fclose(f);
    const hid_t m = H5Fcreate(matches.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    // Stored as (b.jpg, db/a.jpg): the pairs file asks for the other order.
    Put<int32_t>(m, "b.jpg/db-a.jpg/matches0", {2}, H5T_STD_I32LE, H5T_NATIVE_INT32, {2, 0});
    Put<float>(m, "b.jpg/db-a.jpg/matching_scores0", {2}, half, H5T_NATIVE_FLOAT, {0.8f, 0.1f});
    H5Fclose(m);
  }
  H5Tclose(half);
  WriteFileAtomic((dir / "pairs.txt").string(), "db/a.jpg b.jpg\n");
  HlocImportOptions o;
  o.database_path = (dir / "db.db").string();
  o.features_path = features;
  o.matches_path = matches;
  o.pairs_path = (dir / "pairs.txt").string();
  o.min_match_score = 0.5;  // drops the second match
  const HlocSummary s = ImportHlocFiles(o);
  EXPECT_EQ(s.num_images, 2);
  EXPECT_EQ(s.num_pairs, 1);
  auto db = Database::Open(o.database_path);
  const auto a = db->ReadImageWithName("db/a.jpg");
  const auto b = db->ReadImageWithName("b.jpg");
  ASSERT_TRUE(a && b);
  EXPECT_EQ(db->ReadCamera(a->camera_id)->width, 640u);
  EXPECT_EQ(db->ReadCamera(b->camera_id)->height, 200u);
  const FeatureKeypoints k = db->ReadKeypoints(a->image_id);
  ASSERT_EQ(k.size(), 3u);
  EXPECT_FLOAT_EQ(k[1].x, 10.5f);  // COLMAP's convention: + 0.5
  EXPECT_FLOAT_EQ(k[2].x, 21.0f);  // 20.5 is exact in float16
  const FeatureDescriptors d = db->ReadDescriptorsFloat(a->image_id);
  ASSERT_EQ(d.cols(), 4);
  EXPECT_EQ(d(1, 1), 1.0f);  // row = keypoint after the D x N transpose
  EXPECT_EQ(d(1, 0), 0.0f);
  // b's keypoint 0 matches a's keypoint 2; the 0.1-scored match is dropped.
  EXPECT_EQ(db->ReadMatches(b->image_id, a->image_id), (FeatureMatches{{0, 2}}));
  // Imported again: everything is already there.
  EXPECT_EQ(ImportHlocFiles(o).num_skipped, 2);
}

TEST(HlocFormat, ExportImportRoundTripAndErrors) {
  const fs::path dir = TestDir("roundtrip");
  const std::string src = (dir / "src.db").string();
  {
    auto db = Database::Open(src);
    for (const std::string name : {"x/one.png", "two.png"}) {
      Camera camera;
      camera.width = 50;
      camera.height = 40;
      camera.params = {60, 60, 25, 20};
      ImageRecord image;
      image.name = name;
      image.camera_id = db->WriteCamera(camera);
      const image_t id = db->WriteImage(image);
      FeatureKeypoints k = {{3.5f, 4.5f, 1, 0}, {10.5f, 11.5f, 2, 0}, {20.5f, 1.5f, 1, 0}};
      FeatureDescriptors d(3, 2);
      d << 1, 0, 0, 1, 0.6f, 0.8f;
      db->WriteKeypoints(id, k);
      db->WriteDescriptors(id, d);
      FeatureRecord r;
      r.image_id = id;
      r.descriptor_dim = 2;
      r.model_hash = "m";
      r.options_text = "o";
      r.num_keypoints = 3;
      r.created_utc = "t";
      db->WriteFeatureRecord(r);
    }
    db->WriteMatches(1, 2, {{0, 1}, {2, 0}});
  }
  HlocExportOptions e;
  e.database_path = src;
  e.features_path = (dir / "f.h5").string();
  e.matches_path = (dir / "m.h5").string();
  EXPECT_EQ(ExportHlocFiles(e).num_pairs, 1);
  WriteFileAtomic((dir / "pairs.txt").string(), "x/one.png two.png\n");
  HlocImportOptions o;
  o.database_path = (dir / "dst.db").string();
  o.features_path = e.features_path;
  o.matches_path = e.matches_path;
  o.pairs_path = (dir / "pairs.txt").string();
  ImportHlocFiles(o);
  auto in = Database::Open(src);
  auto out = Database::Open(o.database_path);
  for (const std::string name : {"x/one.png", "two.png"}) {
    const image_t i = in->ReadImageWithName(name)->image_id;
    const image_t j = out->ReadImageWithName(name)->image_id;
    const auto ki = in->ReadKeypoints(i), kj = out->ReadKeypoints(j);
    ASSERT_EQ(ki.size(), kj.size());
    for (size_t n = 0; n < ki.size(); ++n) {
      EXPECT_EQ(ki[n].x, kj[n].x);
      EXPECT_EQ(ki[n].y, kj[n].y);
    }
    EXPECT_EQ(in->ReadDescriptorsFloat(i), out->ReadDescriptorsFloat(j));
  }
  // Ids may differ between the databases; names may not.
  EXPECT_EQ(out->ReadMatches(out->ReadImageWithName("x/one.png")->image_id,
                             out->ReadImageWithName("two.png")->image_id),
            (FeatureMatches{{0, 1}, {2, 0}}));

  // A pair the matches file does not have, a file that is not HDF5: named errors.
  WriteFileAtomic((dir / "pairs.txt").string(), "two.png x/one.png\nx/one.png x/one.png\n");
  HlocImportOptions bad = o;
  bad.database_path = (dir / "dst2.db").string();
  WriteFileAtomic((dir / "m2.h5").string(), "not hdf5");
  bad.matches_path = (dir / "m2.h5").string();
  std::string msg = testing::ErrorText([&] { ImportHlocFiles(bad); });
  EXPECT_NE(msg.find("m2.h5' is not an HDF5 file"), std::string::npos) << msg;
  EXPECT_FALSE(fs::exists(dir / "dst2.db")) << "checked before the database is created";
  HlocImportOptions missing = o;
  missing.database_path = (dir / "dst3.db").string();
  missing.features_path = (dir / "nope.h5").string();
  msg = testing::ErrorText([&] { ImportHlocFiles(missing); });
  EXPECT_NE(msg.find("nope.h5' does not exist"), std::string::npos) << msg;
  EXPECT_FALSE(fs::exists(dir / "dst3.db"));
}

}  // namespace
}  // namespace hddnet
