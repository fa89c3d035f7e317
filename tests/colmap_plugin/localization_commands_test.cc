// The localisation commands end to end on a generated scene (images rendered from known
// cameras): localization_split, feature_extractor with the shipped model, matches_importer
// on retrieval pairs, point_triangulator, localizer and localization_evaluator -- and the
// errors a user meets with bad inputs.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "localization/reconstruction.h"
#include "testing/run_command.h"
#include "util/misc.h"
#include "testing/colmap.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;
using testing::RunHddnetColmap;

using testing::HaveColmap;

std::string Q(const fs::path& p) { return "'" + p.string() + "'"; }

TEST(LocalizationCommands, GeneratedSceneQueriesAreLocalisedNearTheTruth) {
  if (!HaveColmap()) GTEST_SKIP() << "colmap not found";
  const std::string model = FindDefaultModelFile("hddnet_default.hddnet");
  ASSERT_FALSE(model.empty()) << "models/hddnet_default.hddnet is missing";
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "localization_commands";
  fs::remove_all(dir);
  auto r = RunHddnetColmap("generate_scene --output_path " + Q(dir / "scene") + " --num_images 8");
  ASSERT_EQ(r.code, 0) << r.out;
  r = RunHddnetColmap("localization_split --ground_truth_path " + Q(dir / "scene" / "sparse_gt") +
                      " --output_path " + Q(dir / "split") + " --query_every 4");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("6 reference images, 2 queries"), std::string::npos) << r.out;
  const fs::path split = dir / "split", db = dir / "db.db";
  r = RunHddnetColmap("feature_extractor --database_path " + Q(db) + " --image_path " +
                      Q(dir / "scene" / "images") + " --HDDNetExtraction.model_path " + model +
                      " --HDDNetExtraction.max_num_features 2048");
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string lists = " --reference_list_path " + Q(split / "database_intrinsics.txt") +
                            " --database_path " + Q(db) + " --RetrievalMatching.num_neighbors 3";
  r = RunHddnetColmap("pairs_from_retrieval --query_list_path " + Q(split / "database_intrinsics.txt") +
                      lists + " --output_path " + Q(dir / "pairs_ref.txt"));
  ASSERT_EQ(r.code, 0) << r.out;
  r = RunHddnetColmap("pairs_from_retrieval --query_list_path " +
                      Q(split / "queries_with_intrinsics.txt") + lists + " --output_path " +
                      Q(dir / "pairs_query.txt"));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("6 pairs"), std::string::npos) << r.out;  // 2 queries x top 3
  WriteFileAtomic((dir / "pairs.txt").string(),
                  ReadFileToString((dir / "pairs_ref.txt").string()) +
                      ReadFileToString((dir / "pairs_query.txt").string()));
  r = RunHddnetColmap("matches_importer --database_path " + Q(db) + " --match_list_path " +
                      Q(dir / "pairs.txt"));
  ASSERT_EQ(r.code, 0) << r.out;
  r = RunHddnetColmap("point_triangulator --database_path " + Q(db) + " --image_path " +
                      Q(dir / "scene" / "images") + " --reference_path " + Q(split / "reference.nvm") +
                      " --intrinsics_path " + Q(split / "database_intrinsics.txt") +
                      " --output_path " + Q(dir / "reference"));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("6 of 6 reference images"), std::string::npos) << r.out;
  // A second triangulation into the same folder would mix models: refused.
  r = RunHddnetColmap("point_triangulator --database_path " + Q(db) + " --image_path " +
                      Q(dir / "scene" / "images") + " --reference_path " + Q(split / "reference.nvm") +
                      " --intrinsics_path " + Q(split / "database_intrinsics.txt") +
                      " --output_path " + Q(dir / "reference"));
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("already holds a model"), std::string::npos) << r.out;
  // --Mapper.* options go to colmap point_triangulator verbatim: COLMAP rejects a bad one.
  r = RunHddnetColmap("point_triangulator --database_path " + Q(db) + " --image_path " +
                      Q(dir / "scene" / "images") + " --reference_path " + Q(split / "reference.nvm") +
                      " --intrinsics_path " + Q(split / "database_intrinsics.txt") +
                      " --output_path " + Q(dir / "reference_bad") + " --Mapper.no_such_option 1");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("no_such_option"), std::string::npos) << r.out;

  const std::string loc = "localizer --database_path " + Q(db) + " --reference_path " +
                          Q(dir / "reference") + " --query_list_path " +
                          Q(split / "queries_with_intrinsics.txt");
  r = RunHddnetColmap(loc + " --pairs_path " + Q(dir / "pairs_query.txt") + " --output_path " +
                      Q(dir / "poses.txt"));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("Localised 2 of 2 queries"), std::string::npos) << r.out;
  const PoseList poses = ReadPoseFile((dir / "poses.txt").string());
  ASSERT_EQ(poses.size(), 2u);
  r = RunHddnetColmap("localization_evaluator --poses_path " + Q(dir / "poses.txt") +
                      " --ground_truth_path " + Q(split / "queries_ground_truth.txt") +
                      " --reference_path " + Q(dir / "reference") + " --thresholds 0.05,1 --output_json " +
                      Q(dir / "evaluation.json"));
  ASSERT_EQ(r.code, 0) << r.out;
  // Cameras 7 units from the scene: within 5 cm and 1 degree.
  EXPECT_NE(r.out.find("Within (0.05, 1 deg): 100 %"), std::string::npos) << r.out;

  // Bad inputs: named, non-zero, nothing written.
  WriteFileAtomic((dir / "bad_pairs.txt").string(), "# comment\n" + poses[0].first + " ghost.jpg\n");
  r = RunHddnetColmap(loc + " --pairs_path " + Q(dir / "bad_pairs.txt") + " --output_path " +
                      Q(dir / "bad_poses.txt"));
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("bad_pairs.txt:2"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("ghost.jpg"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir / "bad_poses.txt"));
  r = RunHddnetColmap(loc + " --pairs_path " + Q(dir / "pairs_query.txt") + " --output_path " +
                      Q(dir / "bad_poses.txt") + " --Localizer.loss squared");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("loss"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir / "bad_poses.txt"));
  // The empty model (no points yet) cannot localise anything.
  r = RunHddnetColmap("localizer --database_path " + Q(db) + " --reference_path " +
                      Q(dir / "reference" / "empty") + " --query_list_path " +
                      Q(split / "queries_with_intrinsics.txt") + " --pairs_path " +
                      Q(dir / "pairs_query.txt") + " --output_path " + Q(dir / "bad_poses.txt"));
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("no 3D points"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir / "bad_poses.txt"));
}

}  // namespace
}  // namespace hddnet
