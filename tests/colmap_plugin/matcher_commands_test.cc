// Runs the hddnet_colmap matcher and sfm commands themselves: options, exit statuses,
// names missing from a list, and model_analyzer's text and JSON output.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <random>

#include "database/database.h"
#include "testing/run_command.h"
#include "util/misc.h"
#include "testing/colmap.h"
#include "testing/colmap_schemas.h"

#include <sqlite3.h>

namespace hddnet {
namespace {

namespace fs = std::filesystem;

using testing::RunHddnetColmap;

using testing::HaveColmap;

TEST(MatcherCommands, HelpListsOptionsWithDefaults) {
  const auto help = RunHddnetColmap("help");
  for (const char* c : {"exhaustive_matcher", "matches_importer", "sequential_matcher",
                        "retrieval_matcher", "mapper", "model_analyzer"})
    EXPECT_NE(help.out.find(c), std::string::npos) << c;
  const auto em = RunHddnetColmap("exhaustive_matcher -h");
  EXPECT_EQ(em.code, 0);
  for (const char* opt : {"--HDDNetMatching.cross_check arg (=1)", "--HDDNetMatching.max_ratio arg (=0.8)",
                          "--HDDNetMatching.max_distance arg (=-1)",
                          "--HDDNetMatching.min_num_matches arg (=15)",
                          "--HDDNetMatching.num_threads arg (=-1)",
                          "--skip_geometric_verification arg (=0)",
                          "--HDDNetMatching.max_error arg (=4)"})
    EXPECT_NE(em.out.find(opt), std::string::npos) << opt << "\n" << em.out;
  EXPECT_NE(RunHddnetColmap("matches_importer -h").out.find("--match_list_path"), std::string::npos);
  EXPECT_NE(RunHddnetColmap("sequential_matcher -h").out.find("--SequentialMatching.overlap arg (=10)"), std::string::npos);
  EXPECT_NE(RunHddnetColmap("retrieval_matcher -h").out.find("--RetrievalMatching.num_neighbors arg (=20)"), std::string::npos);
  EXPECT_NE(RunHddnetColmap("mapper -h").out.find("--Mapper."), std::string::npos);
  EXPECT_EQ(RunHddnetColmap("exhaustive_matcher").code, 2);  // database_path is required
  EXPECT_EQ(RunHddnetColmap("exhaustive_matcher --database_path x --HDDNetMatching.bogus 1").code, 2);
}

TEST(MatcherCommands, MatchesAndReportsMissingNames) {
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "matcher_commands";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string db_path = (dir / "db.db").string();
  std::mt19937 rng(2);
  std::normal_distribution<float> g;
  FeatureDescriptors d(100, 32);
  for (int i = 0; i < 100; ++i) {
    for (int j = 0; j < 32; ++j) d(i, j) = g(rng);
    d.row(i).normalize();
  }
  image_t ids[2];
  {
    auto db = Database::Open(db_path);
    Camera cam;
    cam.model_id = kSimplePinhole;
    cam.width = cam.height = 100;
    cam.params = {100, 50, 50};
    const camera_t c = db->WriteCamera(cam);
    for (int k = 0; k < 2; ++k) {
      ImageRecord r;
      r.name = k ? "y.png" : "x.png";
      r.camera_id = c;
      ids[k] = db->WriteImage(r);
      FeatureKeypoints kps(100);
      for (int i = 0; i < 100; ++i) kps[i].x = kps[i].y = 1 + i;
      db->WriteKeypoints(ids[k], kps);
      // y's descriptor rows are x's in reverse order.
      db->WriteDescriptors(ids[k], k ? FeatureDescriptors(d.colwise().reverse()) : d);
      FeatureRecord rec;
      rec.image_id = ids[k];
      rec.descriptor_dim = 32;
      rec.num_keypoints = 100;
      db->WriteFeatureRecord(rec);
    }
  }
  std::ofstream(dir / "pairs.txt") << "x.png y.png\nx.png ghost.png\n";
  auto r = RunHddnetColmap("matches_importer --database_path " + db_path + " --match_list_path " +
                 (dir / "pairs.txt").string() + " --skip_geometric_verification 1");
  EXPECT_EQ(r.code, 1) << r.out;  // a missing name fails the run, after matching the rest
  EXPECT_NE(r.out.find("MISSING: image 'ghost.png'"), std::string::npos) << r.out;
  {
    auto db = Database::Open(db_path);
    const FeatureMatches m = db->ReadMatches(ids[0], ids[1]);
    ASSERT_EQ(m.size(), 100u);
    for (const auto& p : m) EXPECT_EQ(p.second, 99 - p.first);
  }
  r = RunHddnetColmap("exhaustive_matcher --database_path " + db_path + " --skip_geometric_verification 1");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("1 already done"), std::string::npos) << r.out;
  r = RunHddnetColmap("exhaustive_matcher --database_path " + (dir / "nope" / "db.db").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("ERROR"), std::string::npos) << r.out;
}

// A tiny COLMAP text model: 3 cameras seeing 4 points; its own images.txt as ground truth.
// A database COLMAP 4 created: the extractor writes into it in COLMAP 4's layout, the
// matchers match, and Debian's COLMAP 3.8 is not run on it for verification.
TEST(MatcherCommands, ExtractsAndMatchesIntoAColmap4Database) {
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "matcher_commands_colmap4";
  fs::remove_all(dir);
  fs::create_directories(dir);
  auto r = RunHddnetColmap("generate_scene --type homography --num_images 2 --width 320 "
                           "--height 240 --output_path " + (dir / "images").string());
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string db_path = (dir / "colmap4.db").string();
  {
    sqlite3* h = nullptr;
    ASSERT_EQ(sqlite3_open(db_path.c_str(), &h), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(h, testing::ColmapDdl40().c_str(), nullptr, nullptr, nullptr), SQLITE_OK);
    sqlite3_close(h);
  }
  r = RunHddnetColmap("feature_extractor --database_path " + db_path + " --image_path " +
                      (dir / "images").string() + " --HDDNetExtraction.max_num_features 300 "
                      "--HDDNetExtraction.num_threads 2");
  ASSERT_EQ(r.code, 0) << r.out;
  r = RunHddnetColmap("exhaustive_matcher --database_path " + db_path);
  EXPECT_NE(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("COLMAP 4.x"), std::string::npos) << r.out;
  {
    auto db = Database::Open(db_path);
    EXPECT_EQ(db->schema().version, "COLMAP 4.x");
    ASSERT_EQ(db->NumImages(), 2u);
    EXPECT_EQ(db->NumMatchesRows(), 0u);  // refused before matching
    for (const auto& image : db->ReadAllImages())
      EXPECT_EQ(db->ReadDescriptorsFloat(image.image_id).cols(), 128) << image.name;
  }
  r = RunHddnetColmap("exhaustive_matcher --database_path " + db_path +
                      " --skip_geometric_verification 1");
  EXPECT_EQ(r.code, 0) << r.out;
  auto db = Database::Open(db_path);
  const auto images = db->ReadAllImages();
  ASSERT_EQ(images.size(), 2u);
  // Two views of one texture by a homography: plenty of matches.
  EXPECT_GT(db->ReadMatches(images[0].image_id, images[1].image_id).size(), 50u);
}

// Features and matches by image name, for comparing databases whose ids differ.
struct ByName {
  std::map<std::string, std::pair<FeatureKeypoints, FeatureDescriptors>> features;
  std::map<std::pair<std::string, std::string>, FeatureMatches> matches;
  std::map<std::pair<std::string, std::string>, int> verified;  // config per pair
};

ByName ReadByName(const std::string& path) {
  ByName r;
  auto db = Database::OpenReadOnly(path);
  std::map<image_t, std::string> names;
  for (const auto& image : db->ReadAllImages()) {
    names[image.image_id] = image.name;
    r.features[image.name] = {db->ReadKeypoints(image.image_id),
                              db->ReadDescriptorsFloat(image.image_id)};
  }
  // In name order, so both databases list a pair the same way whatever their ids.
  auto key = [&](image_t a, image_t b) {
    return names[a] < names[b] ? std::make_pair(a, b) : std::make_pair(b, a);
  };
  for (const auto& p : db->ReadMatchedPairs()) {
    const auto [a, b] = key(p.first, p.second);
    r.matches[{names[a], names[b]}] = db->ReadMatches(a, b);
  }
  for (const auto& p : db->ReadTwoViewGeometryPairs()) {
    const auto [a, b] = key(p.first, p.second);
    r.verified[{names[a], names[b]}] = db->ReadTwoViewGeometry(a, b)->config;
  }
  return r;
}

bool SameKeypoints(const FeatureKeypoints& a, const FeatureKeypoints& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (a[i].x != b[i].x || a[i].y != b[i].y || a[i].scale != b[i].scale) return false;
  return true;
}

// Extraction in 3 shards, merged; matching in 2 shards, each on its own copy of the merged
// features, merged again: the same features and matches per name as one run over all.
TEST(MatcherCommands, ShardedRunsMergeToTheSingleRun) {
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "matcher_commands_shards";
  fs::remove_all(dir);
  fs::create_directories(dir);
  auto r = RunHddnetColmap("generate_scene --num_images 6 --width 320 --height 240 --output_path " +
                           (dir / "scene").string());
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string images = (dir / "scene" / "images").string();
  const std::string extract = " --image_path " + images +
                              " --HDDNetExtraction.max_num_features 300 --HDDNetExtraction.num_threads 2";
  const std::string verify = HaveColmap() ? " --HDDNetMatching.verification_num_threads 1"
                                          : " --skip_geometric_verification 1";
  const std::string single = (dir / "single.db").string();
  r = RunHddnetColmap("feature_extractor --database_path " + single + extract);
  ASSERT_EQ(r.code, 0) << r.out;
  r = RunHddnetColmap("exhaustive_matcher --database_path " + single + verify);
  ASSERT_EQ(r.code, 0) << r.out;

  std::string list;
  int total = 0;
  for (int k = 0; k < 3; ++k) {
    const std::string part = (dir / ("part" + std::to_string(k) + ".db")).string();
    r = RunHddnetColmap("feature_extractor --database_path " + part + extract + " --shard " +
                        std::to_string(k) + "/3");
    ASSERT_EQ(r.code, 0) << r.out;
    total += static_cast<int>(Database::OpenReadOnly(part)->NumImages());
    list += part + "\n";
  }
  EXPECT_EQ(total, 6);  // a partition: each image in exactly one part
  std::ofstream(dir / "parts.txt") << list;
  const std::string features = (dir / "features.db").string();
  r = RunHddnetColmap("database_merger --database_list_path " + (dir / "parts.txt").string() +
                      " --merged_database_path " + features);
  ASSERT_EQ(r.code, 0) << r.out;
  for (int k = 0; k < 2; ++k) {
    const std::string copy = (dir / ("match" + std::to_string(k) + ".db")).string();
    fs::copy_file(features, copy);
    r = RunHddnetColmap("exhaustive_matcher --database_path " + copy + verify + " --shard " +
                        std::to_string(k) + "/2");
    ASSERT_EQ(r.code, 0) << r.out;
  }
  const std::string merged = (dir / "merged.db").string();
  r = RunHddnetColmap("database_merger --database_path1 " + (dir / "match0.db").string() +
                      " --database_path2 " + (dir / "match1.db").string() +
                      " --merged_database_path " + merged);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("Merged: 6 images (6 found in several inputs)"), std::string::npos) << r.out;
  r = RunHddnetColmap("database_merger --database_path1 " + (dir / "match0.db").string() +
                      " --database_path2 " + (dir / "match1.db").string() +
                      " --merged_database_path " + merged);
  EXPECT_NE(r.code, 0);  // never overwrites
  EXPECT_NE(r.out.find("refusing to overwrite"), std::string::npos) << r.out;

  const ByName a = ReadByName(single), b = ReadByName(merged);
  ASSERT_EQ(a.features.size(), 6u);
  ASSERT_EQ(b.features.size(), 6u);
  for (const auto& [name, f] : a.features) {
    ASSERT_TRUE(b.features.count(name)) << name;
    EXPECT_TRUE(SameKeypoints(f.first, b.features.at(name).first)) << name;
    EXPECT_EQ(f.second, b.features.at(name).second) << name;
  }
  EXPECT_EQ(a.matches.size(), 15u);
  EXPECT_EQ(a.matches, b.matches);
  // RANSAC's samples depend on which pairs one verifier run sees: the same pairs are
  // verified, not necessarily with the same inliers.
  ASSERT_EQ(a.verified.size(), b.verified.size());
  for (const auto& [pair, config] : a.verified) EXPECT_TRUE(b.verified.count(pair));
}

// scripts/slurm/sharded_pipeline.sh on a private one-node cluster
// (scripts/slurm/local_cluster.sh): array jobs, dependencies, the two merges.
TEST(MatcherCommands, SlurmPipelineOnALocalClusterEqualsTheSingleRun) {
  for (const char* b : {"sbatch", "slurmctld", "slurmd", "munged"}) {
    if (std::system((std::string("command -v ") + b + " > /dev/null 2>&1").c_str()) != 0)
      GTEST_SKIP() << b << " not found (Debian packages slurm-wlm and munge)";
  }
  if (geteuid() != 0) GTEST_SKIP() << "a private Slurm cluster needs root";
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "slurm_pipeline";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string scripts = std::string(HDDNET_SOURCE_DIR) + "/scripts/slurm/";
  const std::string cluster = (dir / "cluster").string();
  const std::string log = (dir / "cluster.log").string();
  struct Stop {
    std::string cmd;
    ~Stop() { (void)std::system(cmd.c_str()); }
  } stop{"bash " + scripts + "local_cluster.sh stop " + cluster + " > /dev/null 2>&1"};
  // A machine that cannot host the daemons (e.g. a container without loopback) is not a
  // failure of the pipeline under test; once the cluster is up, everything must work.
  if (std::system(("bash " + scripts + "local_cluster.sh start " + cluster + " > " + log +
                   " 2>&1").c_str()) != 0)
    GTEST_SKIP() << "no private Slurm cluster on this machine:\n" << ReadFileToString(log);

  auto r = RunHddnetColmap("generate_scene --num_images 6 --width 320 --height 240 --output_path " +
                           (dir / "scene").string());
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string images = (dir / "scene" / "images").string();
  const std::string xargs = "--HDDNetExtraction.max_num_features 300 --HDDNetExtraction.num_threads 1";
  const std::string margs = HaveColmap() ? "--HDDNetMatching.verification_num_threads 1"
                                         : "--skip_geometric_verification 1";
  const std::string single = (dir / "single.db").string();
  r = RunHddnetColmap("feature_extractor --database_path " + single + " --image_path " + images +
                      " " + xargs);
  ASSERT_EQ(r.code, 0) << r.out;
  r = RunHddnetColmap("exhaustive_matcher --database_path " + single + " " + margs);
  ASSERT_EQ(r.code, 0) << r.out;

  const std::string out = (dir / "out").string();
  const std::string run_log = (dir / "pipeline.log").string();
  const int code = std::system(
      ("SLURM_CONF=" + cluster + "/slurm.conf timeout 480 bash " + scripts +
       "sharded_pipeline.sh --image_path " +
       images + " --output_path " + out + " --extract_shards 4 --match_shards 4 --hddnet_colmap " +
       HDDNET_COLMAP_EXE + " --extract_args '" + xargs + "' --match_args '" + margs +
       "' --wait > " + run_log + " 2>&1")
          .c_str());
  ASSERT_EQ(code, 0) << ReadFileToString(run_log) << ReadFileToString(out + "/logs/merge-matches.log");
  const ByName a = ReadByName(single), b = ReadByName(out + "/database.db");
  ASSERT_EQ(b.features.size(), 6u);
  for (const auto& [name, f] : a.features) {
    ASSERT_TRUE(b.features.count(name)) << name;
    EXPECT_TRUE(SameKeypoints(f.first, b.features.at(name).first)) << name;
    EXPECT_EQ(f.second, b.features.at(name).second) << name;
  }
  EXPECT_EQ(a.matches, b.matches);
  EXPECT_EQ(a.verified.size(), b.verified.size());
  int same_features = 0;
  for (const auto& [name, f] : a.features)
    same_features += b.features.count(name) && SameKeypoints(f.first, b.features.at(name).first) &&
                     f.second == b.features.at(name).second;
  // For the committed log (scripts/slurm/results/): what was compared and found equal.
  std::cout << "SLURM: 4 extraction + 4 matching array tasks; " << same_features << " of "
            << a.features.size() << " images with identical keypoints and descriptors, "
            << (a.matches == b.matches ? a.matches.size() : 0) << " of " << a.matches.size()
            << " pairs with identical raw matches, " << b.verified.size() << " of "
            << a.verified.size() << " pairs verified; logs in " << out << "/logs\n";
}

TEST(SfmCommands, ModelAnalyzerTextJsonAndPoseErrors) {
  if (!HaveColmap()) GTEST_SKIP() << "colmap not found";
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "sfm_commands" / "model";
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::ofstream(dir / "cameras.txt") << "1 PINHOLE 100 100 100 100 50 50\n";
  {
    std::ofstream f(dir / "images.txt");
    for (int i = 0; i < 3; ++i) {
      f << i + 1 << " 1 0 0 0 " << -i << " " << 0.1 * i * i << " 0 1 im" << i << ".png\n";
      for (int p = 0; p < 4; ++p) f << 10 + p << " " << 20 + p << " " << p + 1 << " ";
      f << "\n";
    }
  }
  {
    std::ofstream f(dir / "points3D.txt");
    for (int p = 0; p < 4; ++p)
      f << p + 1 << " " << p << " 0 5 128 128 128 0.5 1 " << p << " 2 " << p << " 3 " << p << "\n";
  }
  const std::string json = (dir / "stats.json").string();
  const auto r = RunHddnetColmap("model_analyzer --path " + dir.string() + " --output_json " + json +
                       " --ground_truth_path " + (dir / "images.txt").string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("Registered images: 3"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("Points: 4"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("Observations: 12"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("Median rotation error: 0 deg"), std::string::npos) << r.out;
  const std::string j = ReadFileToString(json);
  EXPECT_NE(j.find("\"registered_images\": 3"), std::string::npos) << j;
  EXPECT_NE(j.find("\"mean_track_length\": 3"), std::string::npos) << j;
  EXPECT_NE(j.find("\"num_compared\": 3"), std::string::npos) << j;
  // The same cameras as a NeRF transforms.json (camera-to-world, OpenGL axes: y and z
  // flipped), im2's turned by 180 degrees in the image plane (Middlebury-style): no error,
  // and im2 named as turned.
  std::ofstream(dir / "transforms.json")
      << R"({"fl_x": 100, "w": 100, "h": 100, "frames": [)"
      << R"({"file_path": "images/im0.png", "transform_matrix": [[1,0,0,0],[0,-1,0,0],[0,0,-1,0],[0,0,0,1]]},)"
      << R"({"file_path": "images/im1.png", "transform_matrix": [[1,0,0,1],[0,-1,0,-0.1],[0,0,-1,0],[0,0,0,1]]},)"
      << R"({"file_path": "images/im2.png", "transform_matrix": [[-1,0,0,2],[0,1,0,-0.4],[0,0,-1,0],[0,0,0,1]]}]})";
  const auto nerf = RunHddnetColmap("model_analyzer --path " + dir.string() +
                                    " --ground_truth_path " + (dir / "transforms.json").string());
  ASSERT_EQ(nerf.code, 0) << nerf.out;
  EXPECT_NE(nerf.out.find("Images with ground truth: 3 of 3"), std::string::npos) << nerf.out;
  EXPECT_NE(nerf.out.find("Median rotation error: 0 deg"), std::string::npos) << nerf.out;
  EXPECT_NE(nerf.out.find("compared turned (1): im2.png"), std::string::npos) << nerf.out;
  const auto bad = RunHddnetColmap("model_analyzer --path " + (dir / "missing").string());
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.out.find("model_analyzer --path"), std::string::npos) << bad.out;  // the failed command
}

}  // namespace
}  // namespace hddnet
