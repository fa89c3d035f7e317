#include "interop/eth_format.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "database/database.h"
#include "testing/error_text.h"
#include "testing/test_dir.h"
#include "util/misc.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

fs::path TestDir(const std::string& name) { return testing::FreshTestDir("interop/" + name); }

image_t AddImage(Database* db, const std::string& name, int n) {
  Camera camera;
  camera.width = 100;
  camera.height = 80;
  camera.params = {100, 100, 50, 40};
  ImageRecord image;
  image.name = name;
  image.camera_id = db->WriteCamera(camera);
  const image_t id = db->WriteImage(image);
  FeatureKeypoints k;
  FeatureDescriptors d(n, 3);
  for (int i = 0; i < n; ++i) {
    k.push_back({1.5f + i, 2.5f + 2 * i, 1.0f + i, 0.25f * i});
    d.row(i) << static_cast<float>(i), -1.0f, 0.5f;
  }
  db->WriteKeypoints(id, k);
  db->WriteDescriptors(id, d);
  FeatureRecord r;
  r.image_id = id;
  r.descriptor_dim = 3;
  r.model_hash = "h";
  r.options_text = "o";
  r.num_keypoints = n;
  r.created_utc = "2026-12-15T00:00:00Z";
  db->WriteFeatureRecord(r);
  return id;
}

TEST(EthFormat, ExportWritesTheBenchmarksFilesSmallerIdFirst) {
  const fs::path dir = TestDir("export");
  const std::string path = (dir / "db.db").string();
  {
    auto db = Database::Open(path);
    const image_t z = AddImage(db.get(), "z.png", 3);  // id 1, named last
    const image_t a = AddImage(db.get(), "a.png", 2);  // id 2
    AddImage(db.get(), "lonely.png", 1);               // no matches
    db->WriteMatches(a, z, {{0, 2}, {1, 0}});          // asked in (a, z) order
  }
  EthExportOptions o;
  o.database_path = path;
  o.output_path = (dir / "eth").string();
  const EthExportSummary s = ExportEthBenchmarkFiles(o);
  EXPECT_EQ(s.num_images, 3);
  EXPECT_EQ(s.num_pairs, 1);
  const EthMatrixFloat k = ReadEthMatrixFloat((dir / "eth/keypoints/a.png.bin").string());
  EXPECT_EQ(k.rows, 2);
  EXPECT_EQ(k.cols, 4);
  EXPECT_EQ(k.data, (std::vector<float>{1.5f, 2.5f, 1, 0, 2.5f, 4.5f, 2, 0.25f}));
  const EthMatrixFloat d = ReadEthMatrixFloat((dir / "eth/descriptors/z.png.bin").string());
  EXPECT_EQ(d.rows, 3);
  EXPECT_EQ(d.cols, 3);
  EXPECT_EQ(d.data[6], 2.0f);
  // z.png has the smaller id: it comes first, with the indices swapped accordingly.
  EXPECT_FALSE(fs::exists(dir / "eth/matches/a.png---z.png.bin"));
  const EthMatrixUint32 m = ReadEthMatrixUint32((dir / "eth/matches/z.png---a.png.bin").string());
  EXPECT_EQ(m.rows, 2);
  EXPECT_EQ(m.cols, 2);
  EXPECT_EQ(m.data, (std::vector<uint32_t>{2, 0, 0, 1}));
  // The header, byte for byte: int32 rows, int32 cols, then the values.
  const std::string bytes = ReadFileToString((dir / "eth/matches/z.png---a.png.bin").string());
  ASSERT_EQ(bytes.size(), 8u + 4 * 4);
  EXPECT_EQ(bytes.substr(0, 8), std::string("\x02\0\0\0\x02\0\0\0", 8));
}

TEST(EthFormat, ReadersNameTheFileAndTheMismatch) {
  const fs::path dir = TestDir("errors");
  const std::string path = (dir / "bad.bin").string();
  WriteFileAtomic(path, std::string("\x03\0\0\0\x02\0\0\0", 8) + std::string(20, '\0'));
  const std::string msg = testing::ErrorText([&] { ReadEthMatrixFloat(path); });
  EXPECT_NE(msg.find(path), std::string::npos) << msg;
  EXPECT_NE(msg.find("3 x 2"), std::string::npos) << msg;
  WriteFileAtomic(path, "abc");
  EXPECT_NE(testing::ErrorText([&] { ReadEthMatrixUint32(path); }).find("too short"),
            std::string::npos);
  EthExportOptions o;
  o.database_path = (dir / "none.db").string();
  o.output_path = (dir / "out").string();
  EXPECT_NE(testing::ErrorText([&] { ExportEthBenchmarkFiles(o); }).find("does not exist"),
            std::string::npos);
  EXPECT_FALSE(fs::exists(dir / "none.db"));
}

}  // namespace
}  // namespace hddnet
