#include "sfm/model_analyzer.h"

#include <gtest/gtest.h>

#include "util/error.h"

namespace hddnet {
namespace {

// COLMAP 3.8's exact output (src/exe/model.cc), here with glog prefixes on some lines.
const char* kOutput =
    "Cameras: 1\n"
    "Images: 10\n"
    "I1212 20:00:00.000000 12345 model.cc:440] Registered images: 9\n"
    "Points: 3329\n"
    "Observations: 22951\n"
    "Mean track length: 6.894263\n"
    "Mean observations per image: 2295.100000\n"
    "Mean reprojection error: 0.294290px\n";

TEST(ModelAnalyzer, ParsesColmapOutput) {
  const ModelStatistics s = ParseModelAnalyzerOutput(kOutput);
  EXPECT_EQ(s.cameras, 1);
  EXPECT_EQ(s.images, 10);
  EXPECT_EQ(s.registered_images, 9);
  EXPECT_EQ(s.points, 3329);
  EXPECT_EQ(s.observations, 22951);
  EXPECT_DOUBLE_EQ(s.mean_track_length, 6.894263);
  EXPECT_DOUBLE_EQ(s.mean_observations_per_image, 2295.1);
  EXPECT_DOUBLE_EQ(s.mean_reprojection_error, 0.29429);
}

TEST(ModelAnalyzer, MissingOrBadFieldsAreErrors) {
  std::string text = kOutput;
  const std::string no_points = text.substr(0, text.find("Points")) + text.substr(text.find("Observations"));
  try {
    ParseModelAnalyzerOutput(no_points);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'Points:'"), std::string::npos) << e.what();
  }
  std::string bad = text;
  bad.replace(bad.find("3329"), 4, "lots");
  EXPECT_THROW(ParseModelAnalyzerOutput(bad), Error);
  EXPECT_THROW(ParseModelAnalyzerOutput(""), Error);
}

TEST(ModelAnalyzer, Json) {
  ModelStatistics s = ParseModelAnalyzerOutput(kOutput);
  s.path = "out/sparse/\"0\"";
  const std::string j = ModelStatisticsToJson(s);
  EXPECT_NE(j.find("\"registered_images\": 9,"), std::string::npos) << j;
  EXPECT_NE(j.find("\"mean_reprojection_error\": 0.29429\n"), std::string::npos) << j;
  EXPECT_NE(j.find("\"path\": \"out/sparse/\\\"0\\\"\""), std::string::npos) << j;
  EXPECT_EQ(JsonString("a\nb"), "\"a\\nb\"");
}

}  // namespace
}  // namespace hddnet
