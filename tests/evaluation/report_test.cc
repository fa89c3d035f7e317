#include "evaluation/report.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <sstream>

#include "evaluation/process.h"
#include "synthetic_sequence.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;
const std::string kTmp = HDDNET_TEST_TMP_DIR "/report";

// Two groups, two runs: "perfect" (all correct) and "shifted" (3.5 px off).
HomographyEvalResult MakeResult() {
  HomographyEvalResult r;
  r.dataset_dir = "/data/my \"set\"";
  for (const char* name : {"i_a", "v_b"}) {
    HomographySequence s;
    s.name = name;
    s.group = SequenceGroup(name);
    s.image_paths = {"1.ppm", "2.ppm"};
    s.widths = {100, 100};
    s.heights = {80, 80};
    r.sequences.push_back(s);
  }
  r.skipped.push_back({"v_huge", "image 1 is 2000x1500, larger than 1600x1200"});
  const int n = 20;
  for (const double shift : {0.0, 3.5}) {
    std::vector<FeaturesPair> pairs;
    for (const auto& seq : r.sequences) {
      FeaturesPair p;
      p.sequence = seq.name;
      p.group = seq.group;
      p.features1.width = p.features2.width = 100;
      p.features1.height = p.features2.height = 80;
      const FeatureDescriptors d = testing::RandomDescriptors(n, 16, 3);
      p.features1.descriptors = p.features2.descriptors = d;
      for (int i = 0; i < n; ++i) {
        const Eigen::Vector2d q(5 + 9 * (i % 10), 20 + 30 * (i / 10));  // 9 px apart
        p.features1.keypoints.push_back(testing::ColmapKeypoint(q, 1));
        p.features2.keypoints.push_back(testing::ColmapKeypoint(q + Eigen::Vector2d(shift, 0), 1));
      }
      pairs.push_back(p);
    }
    MethodRun run;
    run.method = shift == 0 ? "perfect" : "shifted";
    run.description = "synthetic";
    run.budget = n;
    run.summary = EvaluateHomographyPairs(pairs, n, r.options.eval);
    r.runs.push_back(run);
  }
  return r;
}

size_t Count(const std::string& s, const std::string& what) {
  size_t n = 0;
  for (size_t p = s.find(what); p != std::string::npos; p = s.find(what, p + 1)) ++n;
  return n;
}

TEST(Report, JsonHoldsEveryRunGroupAndPair) {
  const HomographyEvalResult r = MakeResult();
  const std::string json = ResultsToJson(r, "hddnet_eval homography --x \"y\"");
  EXPECT_EQ(Count(json, "{"), Count(json, "}"));
  EXPECT_EQ(Count(json, "["), Count(json, "]"));
  EXPECT_NE(json.find("\"dataset\": \"/data/my \\\"set\\\"\""), std::string::npos);
  EXPECT_NE(json.find("\"command\": \"hddnet_eval homography --x \\\"y\\\"\""), std::string::npos);
  EXPECT_NE(json.find("\"thresholds_px\": [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]"), std::string::npos);
  EXPECT_EQ(Count(json, "\"method\": "), 2u);
  EXPECT_EQ(Count(json, "\"sequence\": "), 4u);  // 2 runs x 2 pairs
  EXPECT_NE(json.find("\"group\": \"overall\", \"num_pairs\": 2, \"mma\": [1, 1, 1"),
            std::string::npos);
  EXPECT_NE(json.find("\"mma\": [0, 0, 0, 1, 1, 1, 1, 1, 1, 1]"), std::string::npos);
  EXPECT_NE(json.find("\"v_huge\""), std::string::npos);
  EXPECT_EQ(json, ResultsToJson(MakeResult(), "hddnet_eval homography --x \"y\""));
}

TEST(Report, MarkdownTablePerGroup) {
  const std::string md = ResultsToMarkdown(MakeResult(), "cmd", {"mma.png"});
  EXPECT_NE(md.find("## viewpoint (1 sequences, 1 pairs)"), std::string::npos) << md;
  EXPECT_NE(md.find("## illumination (1 sequences, 1 pairs)"), std::string::npos);
  EXPECT_NE(md.find("## overall (2 sequences, 2 pairs)"), std::string::npos);
  EXPECT_LT(md.find("## viewpoint"), md.find("## illumination"));
  EXPECT_NE(md.find("| method | N | MMA@1 | MMA@3 | MMA@5 | MMA@10 | paper-MMA@5 | rep@3px |"),
            std::string::npos);
  // perfect: 1 at every threshold; shifted by 3.5 px: 0 at 1 and 3 px, 1 at 5 and 10.
  EXPECT_NE(md.find("| perfect | 20 | 1.000 | 1.000 | 1.000 | 1.000 | 1.000 | 1.000 | 20.0 | 20.0 |"),
            std::string::npos) << md;
  EXPECT_NE(md.find("| shifted | 20 | 0.000 | 0.000 | 1.000 | 1.000 | 1.000 | 0.000 | 20.0 | 20.0 |"),
            std::string::npos) << md;
  EXPECT_NE(md.find("![mma.png](mma.png)"), std::string::npos);
  EXPECT_NE(md.find("v_huge: image 1 is 2000x1500"), std::string::npos);
  EXPECT_NE(md.find("- `perfect`: synthetic"), std::string::npos);
}

bool HaveGnuplot() {
  fs::create_directories(kTmp);
  try {
    return RunProgram({"gnuplot", "--version"}, kTmp + "/gnuplot_version.log") == 0;
  } catch (const Error&) {
    return false;
  }
}

TEST(Report, PlotsAreDeterministicPngs) {
  if (!HaveGnuplot()) GTEST_SKIP() << "gnuplot not installed";
  const HomographyEvalResult r = MakeResult();
  const std::string a = kTmp + "/plots_a", b = kTmp + "/plots_b";
  fs::remove_all(a);
  fs::remove_all(b);
  const std::vector<std::string> files = WritePlots(r, a, PlotOptions());
  EXPECT_EQ(files, (std::vector<std::string>{"mma.png", "paper_mma.png"}));
  WritePlots(r, b, PlotOptions());
  for (const auto& f : files) {
    const std::string png = ReadFileToString(a + "/" + f);
    ASSERT_GT(png.size(), 1000u);
    EXPECT_EQ(png.substr(1, 3), "PNG");
    EXPECT_EQ(png, ReadFileToString(b + "/" + f)) << f << " differs between two runs";
  }
  EXPECT_FALSE(fs::exists(a + "/.plot_tmp"));
}

TEST(Report, WriteReportsSurvivesAMissingGnuplot) {
  const std::string dir = kTmp + "/no_gnuplot";
  fs::remove_all(dir);
  PlotOptions options;
  options.gnuplot_executable = "hddnet-no-gnuplot-here";
  EXPECT_THROW(WritePlots(MakeResult(), dir, options), Error);
  std::ostringstream log;
  WriteReports(MakeResult(), dir, "cmd", options, &log);
  EXPECT_TRUE(fs::exists(dir + "/results.json"));
  EXPECT_TRUE(fs::exists(dir + "/results.md"));
  EXPECT_FALSE(fs::exists(dir + "/mma.png"));
  EXPECT_NE(log.str().find("WARNING"), std::string::npos);
}

}  // namespace
}  // namespace hddnet
