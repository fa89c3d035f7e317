#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "database/database.h"
#include "nets/model_format.h"
#include "synth/texture.h"
#include "testing/blob_model.h"
#include "testing/run_command.h"
#include "util/hash.h"
#include "util/misc.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

using testing::RunHddnetColmap;

// A fresh root/images with two textured images (seeds seed, seed + 1) and the blob
// detector model beside it; returns the model's path.
std::string MakeImagesAndModel(const fs::path& root, int width, int height, int seed) {
  fs::remove_all(root);
  fs::create_directories(root / "images");
  for (int i = 0; i < 2; ++i)
    cv::imwrite((root / "images" / ("i" + std::to_string(i) + ".png")).string(),
                synth::MakeTexture(width, height, seed + i));
  const std::string model = (root / "blob.hddnet").string();
  testing::WriteBlobDetectorModel(model);
  return model;
}

TEST(HddnetColmapCommand, HelpListsCommandsAndOptionsWithDefaults) {
  const auto help = RunHddnetColmap("help");
  EXPECT_EQ(help.code, 0);
  EXPECT_NE(help.out.find("feature_extractor"), std::string::npos);
  const auto fe = RunHddnetColmap("feature_extractor -h");
  EXPECT_EQ(fe.code, 0);
  for (const char* opt : {"--database_path", "--image_path", "--image_list_path",
                          "--ImageReader.camera_model arg (=SIMPLE_RADIAL)",
                          "--ImageReader.single_camera arg (=0)",
                          "--HDDNetExtraction.max_num_features arg (=2048)",
                          "--HDDNetExtraction.max_image_size arg (=1600)",
                          "--HDDNetExtraction.model_path", "--HDDNetExtraction.num_threads arg (=-1)",
                          "--HDDNetExtraction.nms_size arg (=15)", "--overwrite arg (=0)"})
    EXPECT_NE(fe.out.find(opt), std::string::npos) << opt;
  EXPECT_EQ(RunHddnetColmap("no_such_command").code, 2);
  EXPECT_NE(RunHddnetColmap("feature_extractor --bogus 1").out.find("bogus"), std::string::npos);
}

// hddnet_colmap does not load LibTorch (0.65 s a process); the network commands run in
// its helper, found beside it, and fail with a clear error where the helper is missing.
TEST(HddnetColmapCommand, NetworkCommandsRunInTheHelperAndOthersWithoutLibTorch) {
  const fs::path exe = HDDNET_COLMAP_EXE;
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "nets_helper";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string ldd = (dir / "ldd.txt").string();
  ASSERT_EQ(std::system(("ldd " + exe.string() + " > " + ldd).c_str()), 0);
  EXPECT_EQ(ReadFileToString(ldd).find("libtorch"), std::string::npos) << ReadFileToString(ldd);
  ASSERT_EQ(std::system(("ldd " + (exe.parent_path() / "hddnet_colmap_nets").string() + " > " + ldd).c_str()), 0);
  EXPECT_NE(ReadFileToString(ldd).find("libtorch"), std::string::npos);

  // Through the helper: the extractor's options and the model's tensors.
  const auto info = RunHddnetColmap("model_info");
  EXPECT_EQ(info.code, 0) << info.out;
  EXPECT_NE(info.out.find("tensors: OK"), std::string::npos) << info.out;
  // The helper holds only the network commands.
  const auto wrong = testing::RunCommand((exe.parent_path() / "hddnet_colmap_nets").string() + " localizer");
  EXPECT_EQ(wrong.code, 2);
  EXPECT_NE(wrong.out.find("not of its network helper"), std::string::npos) << wrong.out;

  // A copy without its helper still runs the other commands, and names what is missing.
  fs::copy_file(exe, dir / "hddnet_colmap");
  const std::string alone = (dir / "hddnet_colmap").string();
  EXPECT_EQ(testing::RunCommand(alone + " localizer -h").code, 0);
  const auto missing = testing::RunCommand(alone + " feature_extractor -h");
  EXPECT_EQ(missing.code, 1);
  EXPECT_NE(missing.out.find("hddnet_colmap_nets"), std::string::npos) << missing.out;
  EXPECT_NE(missing.out.find((dir / "hddnet_colmap_nets").string()), std::string::npos) << missing.out;
}

// A preset sets the scheme options' defaults (shown by -h); explicit options override it,
// whatever their order; an unknown preset is a usage error naming the known ones.
TEST(HddnetColmapCommand, PresetSetsDefaultsAndExplicitOptionsWin) {
  const auto def = RunHddnetColmap("feature_extractor -h");
  EXPECT_NE(def.out.find("--HDDNetExtraction.preset arg (=default)"), std::string::npos);
  EXPECT_NE(def.out.find("--HDDNetExtraction.num_levels_up arg (=0)"), std::string::npos);
  EXPECT_NE(def.out.find("--HDDNetExtraction.precision arg (=auto)"), std::string::npos);
  const auto rel = RunHddnetColmap("feature_extractor -h --HDDNetExtraction.preset release");
  EXPECT_NE(rel.out.find("--HDDNetExtraction.num_levels_up arg (=1)"), std::string::npos) << rel.out;
  EXPECT_NE(rel.out.find("--HDDNetExtraction.precision arg (=fp32)"), std::string::npos);
  const auto fast = RunHddnetColmap(
      "feature_extractor --HDDNetExtraction.num_levels_up 2 -h --HDDNetExtraction.preset=fast");
  EXPECT_NE(fast.out.find("--HDDNetExtraction.max_image_size arg (=896)"), std::string::npos);
  // -h prints defaults; the explicit value is what the run would use (parsed, not shown):
  // check it through a run that fails on it instead.
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "preset_command";
  fs::remove_all(dir);
  fs::create_directories(dir / "images");
  const auto bad_levels = RunHddnetColmap(
      "feature_extractor --database_path " + (dir / "x.db").string() + " --image_path " +
      (dir / "images").string() + " --HDDNetExtraction.preset release "
      "--HDDNetExtraction.num_levels_up 9");
  EXPECT_NE(bad_levels.code, 0);
  EXPECT_NE(bad_levels.out.find("num_levels_up"), std::string::npos) << bad_levels.out;
  EXPECT_FALSE(fs::exists(dir / "x.db"));  // refused before any database is created
  const auto unknown = RunHddnetColmap("feature_extractor --HDDNetExtraction.preset quick");
  EXPECT_EQ(unknown.code, 2);
  EXPECT_NE(unknown.out.find("known: default, release, fast, sfm"), std::string::npos) << unknown.out;
}

TEST(HddnetColmapCommand, ExitStatusReflectsTheRun) {
  const fs::path root = fs::path(HDDNET_TEST_TMP_DIR) / "colmap_plugin";
  const std::string model = MakeImagesAndModel(root, 96, 80, 50);
  const std::string common = " --database_path " + (root / "db.db").string() +
                             " --HDDNetExtraction.model_path " + model +
                             " --HDDNetExtraction.allow_untrained_model 1"
                             " --HDDNetExtraction.num_levels_down 1";
  // Missing folder: non-zero, named, no database created.
  auto r = RunHddnetColmap("feature_extractor --image_path " + (root / "nope").string() + common);
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find((root / "nope").string()), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(root / "db.db"));
  // Untrained model without the flag: refused.
  r = RunHddnetColmap("feature_extractor --image_path " + (root / "images").string() + " --database_path " +
          (root / "db.db").string() + " --HDDNetExtraction.model_path " + model);
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("untrained"), std::string::npos) << r.out;
  // A good run, then a resumed one: both 0.
  r = RunHddnetColmap("feature_extractor --image_path " + (root / "images").string() + common);
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("[2/2]"), std::string::npos) << r.out;
  r = RunHddnetColmap("feature_extractor --image_path " + (root / "images").string() + common);
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("2 already done"), std::string::npos) << r.out;
  // One bad image: the others are written, the exit status says the run is incomplete.
  WriteFileAtomic((root / "images" / "bad.png").string(), "garbage");
  r = RunHddnetColmap("feature_extractor --image_path " + (root / "images").string() + common);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("bad.png"), std::string::npos) << r.out;
}

TEST(HddnetColmapCommand, VersionNamesTheVersionAndTheDefaultModelsHash) {
  const auto r = RunHddnetColmap("--version");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find(std::string("hddnet_colmap ") + HDDNET_VERSION + "\n"), std::string::npos) << r.out;
  const std::string model = FindDefaultModelFile(nets::kDefaultModelFileName);
  if (model.empty()) {
    EXPECT_NE(r.out.find("default model: none found"), std::string::npos) << r.out;
  } else {
    EXPECT_NE(r.out.find("(hash " + HashFile(model) + ")"), std::string::npos) << r.out;
  }
  EXPECT_EQ(RunHddnetColmap("version").out, r.out);
}

// HDDNET_MAX_ISA=avx2 runs the code path of an AVX2 machine (our kernels' AVX2 versions where
// the AVX-512 ones would run, LibTorch and oneDNN capped too): the same keypoints as the full
// path, in float. oneDNN capped below bf16 makes "precision auto" choose float: with bf16 it
// failed every image (issue 31), and "descriptor_int8 auto" then int8. A bad cap is refused
// before anything runs.
TEST(HddnetColmapCommand, IsaCapRunsTheCappedPathWithTheSameKeypoints) {
  const fs::path root = fs::path(HDDNET_TEST_TMP_DIR) / "colmap_plugin_isa";
  const std::string model = MakeImagesAndModel(root, 160, 120, 70);
  const auto run = [&](const std::string& env, const std::string& db, const std::string& extra) {
    return testing::RunCommand(env + " " + HDDNET_COLMAP_EXE + " feature_extractor --image_path " +
                               (root / "images").string() + " --database_path " +
                               (root / db).string() + " --HDDNetExtraction.model_path " + model +
                               " --HDDNetExtraction.allow_untrained_model 1 " + extra);
  };
  auto r = run("env", "full.db", "--HDDNetExtraction.precision fp32");
  ASSERT_EQ(r.code, 0) << r.out;
  r = run("env HDDNET_MAX_ISA=avx2", "capped.db", "--HDDNetExtraction.precision fp32");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(r.out.find("kernels up to avx2") != std::string::npos ||
              r.out.find("kernels up to generic") != std::string::npos) << r.out;
  {
    const auto full = Database::Open((root / "full.db").string());
    const auto capped = Database::Open((root / "capped.db").string());
    for (const char* name : {"i0.png", "i1.png"}) {
      SCOPED_TRACE(name);
      const FeatureKeypoints a = full->ReadKeypoints(full->ReadImageWithName(name)->image_id);
      const FeatureKeypoints b = capped->ReadKeypoints(capped->ReadImageWithName(name)->image_id);
      ASSERT_GT(a.size(), 10u);
      ASSERT_EQ(a.size(), b.size());
      size_t same = 0;
      for (size_t k = 0; k < a.size(); ++k)
        same += std::abs(a[k].x - b[k].x) < 1e-3f && std::abs(a[k].y - b[k].y) < 1e-3f;
      // Float rounding may reorder near-ties: 2 of 1976 here (the 160 px images are also
      // detected at twice their size). A wrong kernel moves most of them.
      EXPECT_GE(same, a.size() - std::max<size_t>(1, a.size() / 200))
          << "float rounding may reorder a few near-ties, not more";
    }
  }
  // ... and descriptor_int8 auto then runs the descriptor in int8 (in place of fp32).
  r = run("env ONEDNN_MAX_CPU_ISA=AVX2", "auto.db", "");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("; fp32, int8 descriptor, kernels up to"), std::string::npos) << r.out;
  r = run("env ONEDNN_MAX_CPU_ISA=AVX2", "float.db", "--HDDNetExtraction.descriptor_int8 0");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("; fp32, kernels up to"), std::string::npos) << r.out;
  // bf16 asked for explicitly under that cap: refused once, naming the cap, nothing written.
  r = run("env ONEDNN_MAX_CPU_ISA=AVX2", "bf16.db", "--HDDNetExtraction.precision bf16");
  EXPECT_NE(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("oneDNN is capped at 'AVX2'"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("could not create a primitive"), std::string::npos) << r.out;
  r = run("env HDDNET_MAX_ISA=sse9", "bad.db", "");
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("HDDNET_MAX_ISA"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(root / "bad.db"));
}

}  // namespace
}  // namespace hddnet
