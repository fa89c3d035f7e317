// A database written by the extractor is accepted by the stock colmap binary: its
// verifier (matches_importer, pairs mode) and its mapper reconstruct every image.
// Matches come from the synthetic scene's ground truth, so the test checks the
// database conventions (keypoint +0.5 convention, cameras, ids), not descriptor quality.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "controllers/feature_extraction.h"
#include "database/database.h"
#include "synth/scene.h"
#include "testing/blob_model.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

int RunCommand(const std::string& cmd, const std::string& log) {
  return std::system((cmd + " > " + log + " 2>&1").c_str());
}

TEST(FeatureExtractionColmap, MatchesImporterAndMapperAcceptTheDatabase) {
  if (std::string(COLMAP_EXECUTABLE).empty()) GTEST_SKIP() << "colmap not found";
  const fs::path root = fs::path(HDDNET_TEST_TMP_DIR) / "controllers_colmap";
  fs::remove_all(root);
  fs::create_directories(root);
  synth::SceneOptions so;
  so.num_images = 5;
  so.width = 480;  // small and few levels: this test is about the database, not speed
  so.height = 360;
  so.focal = 420;
  const synth::Scene scene = synth::BuildScene(so);
  const auto views = synth::RenderScene(scene);
  synth::WriteScene(views, root.string());
  const std::string model = (root / "blob.hddnet").string();
  testing::WriteBlobDetectorModel(model);

  FeatureExtractionOptions o;
  o.database_path = (root / "db.db").string();
  o.image_path = (root / "images").string();
  o.extraction.model_path = model;
  o.extraction.allow_untrained_model = true;
  o.extraction.max_num_features = 800;
  o.extraction.num_levels_up = 0;
  o.extraction.num_levels_down = 2;
  o.extraction.num_threads = 2;
  o.reader.single_camera = true;
  o.reader.camera_model = "PINHOLE";
  const auto& K = views[0].K;
  o.reader.camera_params = Msg(K(0, 0), ",", K(1, 1), ",", K(0, 2), ",", K(1, 2));
  std::ostringstream log;
  ASSERT_TRUE(RunFeatureExtraction(o, log).Complete()) << log.str();

  // Ground-truth matches between the stored keypoints: cast each keypoint's ray into the
  // scene, project the hit into the other view, accept the nearest keypoint within 1 px
  // that sees the same surface.
  auto db = Database::Open(o.database_path);
  std::map<std::string, size_t> view_index;
  for (size_t i = 0; i < views.size(); ++i) view_index[views[i].name] = i;
  const auto images = db->ReadAllImages();
  ASSERT_EQ(images.size(), views.size());
  std::vector<FeatureKeypoints> kps;
  for (const auto& img : images) kps.push_back(db->ReadKeypoints(img.image_id));
  std::ofstream pairs((root / "pairs.txt").string());
  size_t total = 0;
  {
    Database::Transaction txn(db.get());
    for (size_t a = 0; a < images.size(); ++a) {
      const auto& ca = scene.cameras[view_index[images[a].name]];
      for (size_t b = a + 1; b < images.size(); ++b) {
        const auto& cb = scene.cameras[view_index[images[b].name]];
        FeatureMatches m;
        for (size_t i = 0; i < kps[a].size(); ++i) {
          const auto hit = synth::CastRay(scene, ca, {kps[a][i].x, kps[a][i].y});
          if (hit.quad < 0 || synth::Depth(cb.R, cb.t, hit.point) <= 0) continue;
          const Eigen::Vector2d p = synth::Project(cb.K, cb.R, cb.t, hit.point);
          const auto back = synth::CastRay(scene, cb, p);
          if (back.quad < 0 || (back.point - hit.point).norm() > 1e-3 * hit.depth) continue;
          double best = 1.0;
          int best_j = -1;
          for (size_t j = 0; j < kps[b].size(); ++j) {
            const double d = std::hypot(kps[b][j].x - p.x(), kps[b][j].y - p.y());
            if (d < best) best = d, best_j = static_cast<int>(j);
          }
          if (best_j >= 0) m.emplace_back(static_cast<uint32_t>(i), static_cast<uint32_t>(best_j));
        }
        total += m.size();
        db->WriteMatches(images[a].image_id, images[b].image_id, m);
        pairs << images[a].name << " " << images[b].name << "\n";
      }
    }
    txn.Commit();
  }
  pairs.close();
  db.reset();
  ASSERT_GT(total, 300u) << "too few ground-truth matches among the keypoints";

  const std::string colmap = COLMAP_EXECUTABLE;
  const std::string verify_log = (root / "matches_importer.log").string();
  ASSERT_EQ(RunCommand(colmap + " matches_importer --database_path " + o.database_path +
                           " --match_list_path " + (root / "pairs.txt").string() +
                           " --match_type pairs --SiftMatching.use_gpu 0",
                       verify_log),
            0)
      << ReadFileToString(verify_log);
  fs::create_directories(root / "sparse");
  const std::string mapper_log = (root / "mapper.log").string();
  ASSERT_EQ(RunCommand(colmap + " mapper --database_path " + o.database_path + " --image_path " +
                           o.image_path + " --output_path " + (root / "sparse").string(),
                       mapper_log),
            0)
      << ReadFileToString(mapper_log);
  const std::string analyzer_log = (root / "analyzer.log").string();
  ASSERT_EQ(RunCommand(colmap + " model_analyzer --path " + (root / "sparse" / "0").string(),
                       analyzer_log),
            0)
      << ReadFileToString(analyzer_log);
  const std::string stats = ReadFileToString(analyzer_log);
  EXPECT_NE(stats.find("Registered images: 5"), std::string::npos) << stats;
}

}  // namespace
}  // namespace hddnet
