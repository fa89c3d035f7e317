#include "sfm/mapper.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

// A fake colmap (a shell script) that records its arguments and writes two models; its
// model_analyzer prints a model's registered count from a file. Tests the driver's own
// logic (arguments, model choice, errors) without a reconstruction; the real mapper runs
// in tests/controllers/feature_matching_test.cc.
class MapperTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(HDDNET_TEST_TMP_DIR) / "sfm" / ::testing::UnitTest::GetInstance()->current_test_info()->name();
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "images");
    std::ofstream(dir_ / "db.db") << "x";
    fake_ = (dir_ / "fake_colmap.sh").string();
    std::ofstream f(fake_);
    f << "#!/bin/sh\n"
         "echo \"$@\" >> " << (dir_ / "args.txt").string() << "\n"
         "if [ \"$1\" = mapper ]; then\n"
         "  [ -n \"$FAKE_FAIL\" ] && { echo 'mapper exploded'; exit 1; }\n"
         "  [ -n \"$FAKE_NO_PAIR\" ] && { echo '  => No good initial image pair found.'; exit $FAKE_NO_PAIR; }\n"
         "  while [ $# -gt 0 ]; do [ \"$1\" = --output_path ] && out=$2; shift; done\n"
         "  mkdir -p $out/0 $out/1; echo 3 > $out/0/n; echo 7 > $out/1/n; exit 0\n"
         "fi\n"
         "if [ \"$1\" = model_analyzer ]; then\n"
         "  n=$(cat $3/n)\n"
         "  printf 'Cameras: 1\\nImages: 9\\nRegistered images: %s\\nPoints: 10\\nObservations: 30\\n"
         "Mean track length: 3\\nMean observations per image: 3.3\\nMean reprojection error: 0.5px\\n' $n\n"
         "fi\n";
    f.close();
    fs::permissions(fake_, fs::perms::owner_all);
    o_.database_path = (dir_ / "db.db").string();
    o_.image_path = (dir_ / "images").string();
    o_.output_path = (dir_ / "sparse").string();
    o_.colmap_executable = fake_;
    o_.num_threads = 2;
    o_.extra_args = {"--Mapper.ba_refine_focal_length", "0"};
  }
  fs::path dir_;
  std::string fake_;
  MapperOptions o_;
};

TEST_F(MapperTest, PicksTheModelWithMostRegisteredImages) {
  const MapperResult r = RunMapper(o_);
  ASSERT_EQ(r.models.size(), 2u);
  ASSERT_NE(r.Best(), nullptr);
  EXPECT_EQ(r.Best()->registered_images, 7);
  EXPECT_EQ(r.Best()->path, (dir_ / "sparse" / "1").string());
  const std::string args = ReadFileToString((dir_ / "args.txt").string());
  EXPECT_NE(args.find("mapper --database_path " + o_.database_path), std::string::npos) << args;
  EXPECT_NE(args.find("--Mapper.num_threads 2 --random_seed 0 --Mapper.ba_refine_focal_length 0"),
            std::string::npos)
      << args;
  // A second run into the same folder would mix models: refused.
  EXPECT_THROW(RunMapper(o_), Error);
}

TEST_F(MapperTest, FailureNamesTheCommand) {
  ::setenv("FAKE_FAIL", "1", 1);
  try {
    RunMapper(o_);
    ::unsetenv("FAKE_FAIL");
    FAIL() << "no exception";
  } catch (const Error& e) {
    ::unsetenv("FAKE_FAIL");
    const std::string m = e.what();
    EXPECT_NE(m.find("mapper --database_path"), std::string::npos) << m;
    EXPECT_NE(m.find("mapper exploded"), std::string::npos) << m;
  }
}

// COLMAP exits 0 without a model when no pair can start one: the error says why and how out.
// (COLMAP 3.8 exits 1, "failed to create sparse model"; the fake also tries exit 0.)
TEST_F(MapperTest, NoInitialPairIsNamedWithTheWayOut) {
  for (const char* status : {"0", "1"}) {
    SCOPED_TRACE(status);
    ::setenv("FAKE_NO_PAIR", status, 1);
    std::string m;
    try {
      RunMapper(o_);
    } catch (const Error& e) {
      m = e.what();
    }
    ::unsetenv("FAKE_NO_PAIR");
    EXPECT_NE(m.find("no good initial image pair"), std::string::npos) << m;
    EXPECT_NE(m.find("--Mapper.init_min_num_inliers"), std::string::npos) << m;
  }
  // With models, the flag alone (the driver reports it beside the models).
  const MapperResult r = RunMapper(o_);
  EXPECT_FALSE(r.no_initial_pair);
}

TEST_F(MapperTest, BadOptions) {
  MapperOptions o = o_;
  o.image_path = (dir_ / "nope").string();
  EXPECT_THROW(RunMapper(o), Error);
  o = o_;
  o.num_threads = 0;
  EXPECT_THROW(RunMapper(o), Error);
  o = o_;
  o.random_seed = -1;
  EXPECT_THROW(RunMapper(o), Error);
}

TEST_F(MapperTest, PassesTheRandomSeed) {
  MapperOptions o = o_;
  o.random_seed = 7;
  RunMapper(o);
  const std::string args = ReadFileToString((dir_ / "args.txt").string());
  EXPECT_NE(args.find("--random_seed 7 "), std::string::npos) << args;
}

}  // namespace
}  // namespace hddnet
