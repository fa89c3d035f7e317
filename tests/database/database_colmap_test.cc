// Interoperability with the real `colmap` 3.8 binary: databases it writes open fine, and
// databases we write are accepted by matches_importer and mapper.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <sys/wait.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <numeric>
#include <random>
#include <regex>
#include <set>

#include "database/database.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

const std::string kColmap = COLMAP_EXECUTABLE;

#define SKIP_WITHOUT_COLMAP() \
  if (kColmap.empty()) GTEST_SKIP() << "colmap executable not found at configure time"

std::string TestDir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "database_colmap_test" /
                       (std::string(info->test_suite_name()) + "." + info->name());
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir.string();
}

std::string Quote(const std::string& s) { return "'" + s + "'"; }

// Runs `colmap <args>` with its output in `log`; returns the exit code (128 + signal when
// killed, e.g. 134 for a CHECK abort). No core dumps: a CHECK abort is expected below.
int RunColmap(const std::string& args, const std::string& log) {
  const std::string cmd =
      "ulimit -c 0; " + Quote(kColmap) + " " + args + " > " + Quote(log) + " 2>&1";
  const int status = std::system(cmd.c_str());
  if (status == -1) return -1;
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return -1;
}

std::string Log(const std::string& log) {
  return fs::exists(log) ? "\n----- " + log + " -----\n" + ReadFileToString(log) : "(no log)";
}

std::map<std::string, std::string> SchemaSql(const std::string& path) {
  std::map<std::string, std::string> schema;
  sqlite3* db = nullptr;
  // Read-write only so that closing the last connection removes the WAL side files.
  EXPECT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, "SELECT name, sql FROM sqlite_master", -1, &stmt, nullptr),
            SQLITE_OK);
  while (stmt && sqlite3_step(stmt) == SQLITE_ROW) {
    const auto* sql = sqlite3_column_text(stmt, 1);
    schema[reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0))] =
        sql ? reinterpret_cast<const char*>(sql) : "NULL";
  }
  sqlite3_finalize(stmt);
  sqlite3_close_v2(db);
  return schema;
}

const char* const kColmapObjects[] = {"cameras",   "sqlite_sequence",     "images",
                                      "index_name", "keypoints",          "descriptors",
                                      "matches",   "two_view_geometries"};

TEST(ColmapInterop, DatabaseCreatorSchemaIsKeptAndEqualsOurs) {
  SKIP_WITHOUT_COLMAP();
  const std::string dir = TestDir();
  const std::string colmap_db = dir + "/colmap.db";
  const std::string log = dir + "/database_creator.log";
  ASSERT_EQ(RunColmap("database_creator --database_path " + Quote(colmap_db), log), 0)
      << Log(log);
  const auto created = SchemaSql(colmap_db);
  for (const char* name : kColmapObjects) ASSERT_TRUE(created.count(name)) << name;
  {
    auto db = Database::Open(colmap_db);
    EXPECT_EQ(db->NumImages(), 0u);
  }
  const auto after = SchemaSql(colmap_db);
  for (const char* name : kColmapObjects) EXPECT_EQ(after.at(name), created.at(name)) << name;
  EXPECT_TRUE(after.count("hddnet_features"));

  // A database we create from scratch has COLMAP's schema text, character for character.
  const std::string ours = dir + "/ours.db";
  { auto db = Database::Open(ours); }
  const auto our_schema = SchemaSql(ours);
  for (const char* name : kColmapObjects) EXPECT_EQ(our_schema.at(name), created.at(name)) << name;
}

// A grey PGM with smooth random blobs, so that SIFT finds features in it.
void WriteTexturePgm(const std::string& path, int width, int height, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  std::vector<float> img(static_cast<size_t>(width * height), 128);
  for (int b = 0; b < 150; ++b) {
    const float cx = u(rng) * width, cy = u(rng) * height, r = 3 + 12 * u(rng);
    const float a = (u(rng) - 0.5f) * 200;
    for (int y = std::max(0, int(cy - 3 * r)); y < std::min(height, int(cy + 3 * r)); ++y)
      for (int x = std::max(0, int(cx - 3 * r)); x < std::min(width, int(cx + 3 * r)); ++x)
        img[y * width + x] += a * std::exp(-((x - cx) * (x - cx) + (y - cy) * (y - cy)) / (r * r));
  }
  std::string data = "P5\n" + std::to_string(width) + " " + std::to_string(height) + "\n255\n";
  for (float v : img) data.push_back(static_cast<char>(std::clamp(v, 0.0f, 255.0f)));
  WriteFileAtomic(path, data);
}

TEST(ColmapInterop, FeatureExtractorDatabaseOpensAndSiftIsNotFloat) {
  SKIP_WITHOUT_COLMAP();
  const std::string dir = TestDir();
  fs::create_directories(dir + "/images");
  WriteTexturePgm(dir + "/images/tex.pgm", 320, 240, 1);
  const std::string path = dir + "/sift.db";
  const std::string log = dir + "/feature_extractor.log";
  ASSERT_EQ(RunColmap("feature_extractor --database_path " + Quote(path) + " --image_path " +
                          Quote(dir + "/images") + " --SiftExtraction.use_gpu 0" +
                          " --SiftExtraction.num_threads 1",
                      log),
            0)
      << Log(log);
  auto db = Database::Open(path);
  const auto image = db->ReadImageWithName("tex.pgm");
  ASSERT_TRUE(image.has_value());
  const auto camera = db->ReadCamera(image->camera_id);
  ASSERT_TRUE(camera.has_value());
  EXPECT_EQ(camera->width, 320u);
  EXPECT_EQ(static_cast<int>(camera->params.size()), CameraModelNumParams(camera->model_id));
  // COLMAP's SIFT keypoints are 6-column affine shapes.
  const FeatureKeypoints kps = db->ReadKeypoints(image->image_id);
  ASSERT_GT(kps.size(), 10u) << Log(log);
  for (const auto& kp : kps) {
    EXPECT_GT(kp.scale, 0.5f);
    EXPECT_GE(kp.x, 0.0f);
    EXPECT_LE(kp.x, 320.0f);
  }
  // Its descriptors are uint8 N x 128 and must not be read as float.
  EXPECT_TRUE(db->ExistsDescriptors(image->image_id));
  try {
    db->ReadDescriptorsFloat(image->image_id);
    ADD_FAILURE() << "SIFT descriptors read as float";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("uint8"), std::string::npos) << e.what();
  }
}

// ~300 points seen by 8 PINHOLE 640x480 f=500 cameras on an arc, with exact
// correspondences: everything COLMAP needs to verify pairs and reconstruct.
struct SyntheticScene {
  std::vector<std::string> names;
  std::vector<image_t> ids;
  std::vector<std::vector<int>> point_of_keypoint;  // per image: point index or -1
  std::vector<std::pair<image_t, image_t>> pairs;
  std::map<std::pair<image_t, image_t>, FeatureMatches> matches;  // in (first, second) order
};

SyntheticScene WriteSyntheticScene(const std::string& path) {
  constexpr int kNumImages = 8, kNumPoints = 300, kWidth = 640, kHeight = 480, kDim = 128;
  constexpr double kFocal = 500;
  std::mt19937 rng(2024);
  std::uniform_real_distribution<double> ux(-1.5, 1.5), uy(-1.0, 1.0), uz(-1.5, 1.5);
  std::normal_distribution<double> noise(0, 0.2);
  std::normal_distribution<float> g;
  std::vector<Eigen::Vector3d> points(kNumPoints);
  for (auto& p : points) p = Eigen::Vector3d(ux(rng), uy(rng), uz(rng));

  SyntheticScene scene;
  auto db = Database::Open(path);
  Database::Transaction transaction(db.get());
  for (int k = 0; k < kNumImages; ++k) {
    const double angle = (-35.0 + 10.0 * k) * M_PI / 180.0;
    const Eigen::Vector3d center(6 * std::sin(angle), 0.4 * ((k % 3) - 1), -6 * std::cos(angle));
    // World-to-camera rotation looking at the origin; camera y points down.
    const Eigen::Vector3d z = (-center).normalized();
    const Eigen::Vector3d x = Eigen::Vector3d::UnitY().cross(z).normalized();
    const Eigen::Vector3d y = z.cross(x);
    Eigen::Matrix3d R;
    R.row(0) = x;
    R.row(1) = y;
    R.row(2) = z;
    const Eigen::Vector3d t = -R * center;

    Camera camera;
    camera.model_id = kPinhole;
    camera.width = kWidth;
    camera.height = kHeight;
    // Principal point (320, 240) is the image centre in COLMAP's convention, so the
    // projections below already are COLMAP keypoint coordinates (no extra +0.5).
    camera.params = {kFocal, kFocal, kWidth / 2.0, kHeight / 2.0};
    camera.prior_focal_length = true;
    ImageRecord image;
    image.name = Msg("synthetic_", k, ".png");
    image.camera_id = db->WriteCamera(camera);
    const image_t id = db->WriteImage(image);

    FeatureKeypoints kps;
    std::vector<int> owner;
    for (int i = 0; i < kNumPoints; ++i) {
      const Eigen::Vector3d pc = R * points[i] + t;
      if (pc.z() <= 0.1) continue;
      const double u = kFocal * pc.x() / pc.z() + kWidth / 2.0 + noise(rng);
      const double v = kFocal * pc.y() / pc.z() + kHeight / 2.0 + noise(rng);
      if (u < 1 || v < 1 || u > kWidth - 1 || v > kHeight - 1) continue;
      FeatureKeypoint kp;
      kp.x = static_cast<float>(u);
      kp.y = static_cast<float>(v);
      kp.scale = 2.0f;
      kps.push_back(kp);
      owner.push_back(i);
    }
    // Distractors that match nothing, then a shuffle so indices differ between images.
    std::uniform_real_distribution<float> uu(1, kWidth - 1), uv(1, kHeight - 1);
    for (int i = 0; i < 30; ++i) {
      FeatureKeypoint kp;
      kp.x = uu(rng);
      kp.y = uv(rng);
      kp.scale = 2.0f;
      kps.push_back(kp);
      owner.push_back(-1);
    }
    std::vector<size_t> order(kps.size());
    std::iota(order.begin(), order.end(), 0);
    std::shuffle(order.begin(), order.end(), rng);
    FeatureKeypoints shuffled;
    std::vector<int> shuffled_owner;
    for (size_t o : order) {
      shuffled.push_back(kps[o]);
      shuffled_owner.push_back(owner[o]);
    }
    db->WriteKeypoints(id, shuffled);
    FeatureDescriptors desc(static_cast<int>(shuffled.size()), kDim);
    for (int r = 0; r < desc.rows(); ++r) {
      for (int c = 0; c < kDim; ++c) desc(r, c) = g(rng);
      desc.row(r).normalize();
    }
    db->WriteDescriptors(id, desc);
    FeatureRecord record;
    record.image_id = id;
    record.descriptor_dim = kDim;
    record.model_hash = "synthetic";
    record.options_text = "synthetic scene";
    record.num_keypoints = static_cast<int>(shuffled.size());
    record.created_utc = "2024-01-01T00:00:00Z";
    db->WriteFeatureRecord(record);
    scene.names.push_back(image.name);
    scene.ids.push_back(id);
    scene.point_of_keypoint.push_back(shuffled_owner);
  }
  for (int a = 0; a < kNumImages; ++a) {
    for (int b = a + 1; b < kNumImages; ++b) {
      // Half the pairs are written larger id first, to exercise the column swap.
      const bool reversed = (a + b) % 2 == 1;
      const int first = reversed ? b : a, second = reversed ? a : b;
      std::map<int, uint32_t> in_second;
      const auto& owners2 = scene.point_of_keypoint[second];
      for (size_t i = 0; i < owners2.size(); ++i)
        if (owners2[i] >= 0) in_second[owners2[i]] = static_cast<uint32_t>(i);
      FeatureMatches m;
      const auto& owners1 = scene.point_of_keypoint[first];
      for (size_t i = 0; i < owners1.size(); ++i) {
        const auto it = in_second.find(owners1[i]);
        if (owners1[i] >= 0 && it != in_second.end()) {
          m.emplace_back(static_cast<uint32_t>(i), it->second);
        }
      }
      const std::pair<image_t, image_t> key(scene.ids[first], scene.ids[second]);
      db->WriteMatches(key.first, key.second, m);
      scene.matches[key] = m;
      scene.pairs.push_back(key);
    }
  }
  transaction.Commit();
  return scene;
}

std::string ImageName(const SyntheticScene& scene, image_t id) {
  for (size_t i = 0; i < scene.ids.size(); ++i)
    if (scene.ids[i] == id) return scene.names[i];
  return "";
}

TEST(ColmapInterop, MatchesImporterAndMapperRegisterAllImages) {
  SKIP_WITHOUT_COLMAP();
  const std::string dir = TestDir();
  const std::string path = dir + "/scene.db";
  const SyntheticScene scene = WriteSyntheticScene(path);

  std::string pairs_text;
  for (const auto& p : scene.pairs)
    pairs_text += ImageName(scene, p.first) + " " + ImageName(scene, p.second) + "\n";
  WriteFileAtomic(dir + "/pairs.txt", pairs_text);
  const std::string log_import = dir + "/matches_importer.log";
  // Had it read our float32 descriptors, COLMAP's blob size CHECK would have aborted it.
  ASSERT_EQ(RunColmap("matches_importer --database_path " + Quote(path) + " --match_list_path " +
                          Quote(dir + "/pairs.txt") +
                          " --match_type pairs --SiftMatching.use_gpu 0"
                          " --SiftMatching.num_threads 2",
                      log_import),
            0)
      << Log(log_import);

  {
    auto db = Database::Open(path);  // after COLMAP rewrote it
    EXPECT_EQ(db->NumTwoViewGeometryRows(), scene.pairs.size()) << Log(log_import);
    EXPECT_EQ(db->NumMatchesRows(), scene.pairs.size());
    EXPECT_EQ(db->NumFeatureRecords(), scene.ids.size());  // our table survived COLMAP
    for (const auto& p : scene.pairs) {
      const auto g = db->ReadTwoViewGeometry(p.first, p.second);
      ASSERT_TRUE(g.has_value()) << p.first << "," << p.second;
      EXPECT_EQ(g->config, kTwoViewCalibrated) << p.first << "," << p.second;
      // The inliers are our own matches, read in the order we asked for.
      const FeatureMatches& ours = scene.matches.at(p);
      const std::set<FeatureMatch> ours_set(ours.begin(), ours.end());
      EXPECT_GE(g->inlier_matches.size(), ours.size() * 9 / 10) << p.first << "," << p.second;
      for (const auto& m : g->inlier_matches) EXPECT_TRUE(ours_set.count(m));
      EXPECT_EQ(db->ReadMatches(p.first, p.second), ours);
    }
    // The descriptors are still ours, untouched.
    EXPECT_EQ(db->ReadDescriptorsFloat(scene.ids[0]).cols(), 128);
  }

  // mapper reads cameras, images, keypoints and two_view_geometries; no image files.
  const std::string images = dir + "/no_images";
  const std::string out = dir + "/sparse";
  fs::create_directories(images);
  fs::create_directories(out);
  const std::string log_mapper = dir + "/mapper.log";
  ASSERT_EQ(RunColmap("mapper --database_path " + Quote(path) + " --image_path " + Quote(images) +
                          " --output_path " + Quote(out) + " --Mapper.num_threads 2",
                      log_mapper),
            0)
      << Log(log_mapper);
  ASSERT_TRUE(fs::exists(out + "/0")) << Log(log_mapper);
  const std::string log_analyzer = dir + "/model_analyzer.log";
  ASSERT_EQ(RunColmap("model_analyzer --path " + Quote(out + "/0"), log_analyzer), 0)
      << Log(log_analyzer);
  const std::string analysis = ReadFileToString(log_analyzer);
  std::smatch match;
  ASSERT_TRUE(std::regex_search(analysis, match, std::regex("Registered images: (\\d+)")))
      << Log(log_analyzer);
  EXPECT_EQ(std::stoul(match[1].str()), scene.ids.size()) << Log(log_analyzer);
  ASSERT_TRUE(std::regex_search(analysis, match, std::regex("Points: (\\d+)")));
  EXPECT_GT(std::stoul(match[1].str()), 200u) << Log(log_analyzer);
  // A model from exact geometry has a sub-pixel error.
  ASSERT_TRUE(std::regex_search(analysis, match,
                                std::regex("Mean reprojection error: ([0-9.]+)px")));
  EXPECT_LT(std::stod(match[1].str()), 1.0) << Log(log_analyzer);
}

TEST(ColmapInterop, DescriptorReadingCommandAbortsInsteadOfMatchingGarbage) {
  SKIP_WITHOUT_COLMAP();
  const std::string dir = TestDir();
  const std::string path = dir + "/scene.db";
  WriteSyntheticScene(path);
  {
    auto db = Database::Open(path);
    db->ClearMatches();
    db->ClearTwoViewGeometries();
  }
  const std::string log = dir + "/exhaustive_matcher.log";
  const int rc = RunColmap("exhaustive_matcher --database_path " + Quote(path) +
                               " --SiftMatching.use_gpu 0 --SiftMatching.num_threads 2",
                           log);
  EXPECT_NE(rc, 0) << "exhaustive_matcher accepted float32 descriptors" << Log(log);
  // COLMAP's ReadMatrixBlob size check: uint8 rows*cols bytes vs our 4*rows*cols.
  EXPECT_NE(ReadFileToString(log).find("Check failed: matrix.size()"), std::string::npos)
      << Log(log);
  // Nothing was matched, and the file is still a good database of ours.
  auto db = Database::Open(path);
  EXPECT_EQ(db->NumMatchesRows(), 0u);
  EXPECT_EQ(db->NumTwoViewGeometryRows(), 0u);
  EXPECT_EQ(db->NumImages(), 8u);
}

}  // namespace
}  // namespace hddnet
