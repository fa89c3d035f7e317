#include "evaluation/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <ostream>
#include <sstream>

#include "evaluation/process.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace fs = std::filesystem;

namespace {

std::string JsonString(const std::string& s) {
  std::string out = "\"";
  for (const char ch : s) {
    const unsigned char c = static_cast<unsigned char>(ch);
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      case '\r': out += "\\r"; break;
      default:
        if (c < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof(buf), "\\u%04x", c);
          out += buf;
        } else {
          out += ch;
        }
    }
  }
  return out + "\"";
}

// Fixed formatting, so that the same numbers always print the same.
std::string Num(double v) {
  if (!std::isfinite(v)) return "null";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.6g", v);
  return buf;
}

template <typename T>
std::string Array(const std::vector<T>& values) {
  std::string out = "[";
  for (size_t i = 0; i < values.size(); ++i) {
    if (i) out += ", ";
    out += Num(static_cast<double>(values[i]));
  }
  return out + "]";
}

std::string Fixed(double v, int decimals) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.*f", decimals, v);
  return buf;
}

std::string ThresholdLabel(double t) {
  std::ostringstream os;
  os << t;
  return os.str();
}

std::string RunLabel(const MethodRun& run) { return Msg(run.method, "@", run.budget); }

// Group names in report order (as in any run's summary; all runs share the pairs).
std::vector<std::string> GroupNames(const HomographyEvalResult& result) {
  std::vector<std::string> names;
  if (!result.runs.empty()) {
    for (const auto& g : result.runs[0].summary.groups) names.push_back(g.group);
  }
  return names;
}

int FindThreshold(const std::vector<double>& thresholds, double t) {
  for (size_t i = 0; i < thresholds.size(); ++i) {
    if (std::abs(thresholds[i] - t) < 1e-9) return static_cast<int>(i);
  }
  return -1;
}

std::string ProtocolText(const HomographyEvalResult& result) {
  const auto& e = result.options.eval;
  const auto& d = result.options.dataset;
  std::ostringstream os;
  os << "Pairs (1, k), k = 2.." << d.num_images << " of every sequence. Each method's keypoints are "
     << "cut to the top N by score (COLMAP SIFT: by scale, COLMAP's own ranking) and matched by "
     << (e.matching.cross_check ? "mutual nearest neighbours" : "nearest neighbours")
     << " on L2 descriptor distance"
     << (e.matching.max_ratio < 1 ? Msg(", ratio test ", e.matching.max_ratio) : "")
     << (e.matching.max_distance >= 0 ? Msg(", max distance ", e.matching.max_distance) : "")
     << ". A match is correct at threshold t when the keypoint of image 1, mapped by H_1_k, lies "
     << "within t px of its match in image k (OpenCV pixel coordinates; COLMAP-convention "
     << "keypoints are shifted by -0.5 first). MMA = correct / matches (D2-Net; 0 for a pair "
     << "without matches); paper-MMA = correct / N (HDD-Net paper). Repeatability: keypoints "
     << "whose projection lies inside the other image, paired one-to-one within "
     << e.repeatability_threshold << " px (in image k), divided by the smaller of the two counts. "
     << "Every number is a mean over the pairs of its group.";
  if (d.skip_large_images) {
    os << " Sequences with an image larger than " << d.max_long_side << "x" << d.max_short_side
       << " are skipped (D2-Net rule).";
  }
  return os.str();
}

}  // namespace

std::string ResultsToJson(const HomographyEvalResult& result, const std::string& command_line) {
  const auto& e = result.options.eval;
  const auto& d = result.options.dataset;
  std::ostringstream os;
  os << "{\n";
  os << "  \"dataset\": " << JsonString(result.dataset_dir) << ",\n";
  os << "  \"command\": " << JsonString(command_line) << ",\n";
  os << "  \"protocol\": {\n";
  os << "    \"description\": " << JsonString(ProtocolText(result)) << ",\n";
  os << "    \"thresholds_px\": " << Array(e.thresholds) << ",\n";
  os << "    \"repeatability_threshold_px\": " << Num(e.repeatability_threshold) << ",\n";
  os << "    \"matcher\": {\"cross_check\": " << (e.matching.cross_check ? "true" : "false")
     << ", \"max_ratio\": " << Num(e.matching.max_ratio)
     << ", \"max_distance\": " << Num(e.matching.max_distance) << "},\n";
  os << "    \"num_images\": " << d.num_images << ",\n";
  os << "    \"skip_large_images\": " << (d.skip_large_images ? "true" : "false") << ",\n";
  os << "    \"max_image_size\": [" << d.max_long_side << ", " << d.max_short_side << "]\n";
  os << "  },\n";

  os << "  \"sequences\": [";
  for (size_t s = 0; s < result.sequences.size(); ++s) {
    const auto& seq = result.sequences[s];
    os << (s ? ",\n" : "\n") << "    {\"name\": " << JsonString(seq.name)
       << ", \"group\": " << JsonString(seq.group) << ", \"images\": [";
    for (int i = 0; i < seq.num_images(); ++i) {
      os << (i ? ", " : "") << "{\"file\": "
         << JsonString(fs::path(seq.image_paths[i]).filename().string())
         << ", \"width\": " << seq.widths[i] << ", \"height\": " << seq.heights[i] << "}";
    }
    os << "]}";
  }
  os << "\n  ],\n";

  os << "  \"skipped_sequences\": [";
  for (size_t s = 0; s < result.skipped.size(); ++s) {
    os << (s ? ",\n" : "\n") << "    {\"name\": " << JsonString(result.skipped[s].name)
       << ", \"reason\": " << JsonString(result.skipped[s].reason) << "}";
  }
  os << (result.skipped.empty() ? "],\n" : "\n  ],\n");

  os << "  \"runs\": [";
  for (size_t r = 0; r < result.runs.size(); ++r) {
    const MethodRun& run = result.runs[r];
    os << (r ? ",\n" : "\n") << "    {\n";
    os << "      \"method\": " << JsonString(run.method) << ",\n";
    os << "      \"description\": " << JsonString(run.description) << ",\n";
    os << "      \"budget\": " << run.budget << ",\n";
    os << "      \"groups\": [";
    for (size_t g = 0; g < run.summary.groups.size(); ++g) {
      const GroupMetrics& m = run.summary.groups[g];
      os << (g ? ",\n" : "\n") << "        {\"group\": " << JsonString(m.group)
         << ", \"num_pairs\": " << m.num_pairs << ", \"mma\": " << Array(m.mma)
         << ", \"paper_mma\": " << Array(m.paper_mma) << ", \"num_correct\": "
         << Array(m.num_correct) << ", \"repeatability\": " << Num(m.repeatability)
         << ", \"num_matches\": " << Num(m.num_matches)
         << ", \"num_keypoints\": " << Num(m.num_keypoints)
         << ", \"num_returned\": " << Num(m.num_returned) << "}";
    }
    os << "\n      ],\n";
    os << "      \"pairs\": [";
    for (size_t p = 0; p < run.summary.pairs.size(); ++p) {
      const PairMetrics& m = run.summary.pairs[p];
      os << (p ? ",\n" : "\n") << "        {\"sequence\": " << JsonString(m.sequence)
         << ", \"images\": [" << m.image1 << ", " << m.image2 << "], \"num_returned\": ["
         << m.num_returned1 << ", " << m.num_returned2 << "], \"num_keypoints\": ["
         << m.num_keypoints1 << ", " << m.num_keypoints2 << "], \"num_matches\": "
         << m.num_matches << ", \"num_correct\": " << Array(m.num_correct)
         << ", \"num_common\": [" << m.num_common1 << ", " << m.num_common2
         << "], \"num_repeated\": " << m.num_repeated
         << ", \"repeatability\": " << Num(m.repeatability) << "}";
    }
    os << "\n      ]\n    }";
  }
  os << "\n  ]\n}\n";
  return os.str();
}

std::string ResultsToMarkdown(const HomographyEvalResult& result, const std::string& command_line,
                              const std::vector<std::string>& plot_files) {
  const std::vector<double>& thresholds = result.options.eval.thresholds;
  std::vector<int> mma_columns;
  for (double t : {1.0, 3.0, 5.0, 10.0}) {
    const int i = FindThreshold(thresholds, t);
    if (i >= 0) mma_columns.push_back(i);
  }
  if (mma_columns.empty()) {
    for (size_t i = 0; i < thresholds.size(); ++i) mma_columns.push_back(static_cast<int>(i));
  }
  int t5 = FindThreshold(thresholds, 5.0);
  if (t5 < 0) t5 = static_cast<int>(thresholds.size()) - 1;
  const std::string t5_label = ThresholdLabel(thresholds[t5]);
  const std::string rep_label = ThresholdLabel(result.options.eval.repeatability_threshold);

  std::ostringstream os;
  os << "# Homography evaluation: `" << result.dataset_dir << "`\n\n";
  if (!command_line.empty()) os << "Command:\n\n```\n" << command_line << "\n```\n\n";
  os << ProtocolText(result) << "\n\n";
  os << "Columns: MMA@t (correct / matches), paper-MMA@" << t5_label << " (correct / N), rep@"
     << rep_label << "px (repeatability), #matches, #correct@" << t5_label
     << "px, #kpts (keypoints per image after the top-N cut), #returned (keypoints per image "
     << "the method returned before it).\n\n";

  for (const std::string& group : GroupNames(result)) {
    const GroupMetrics* first = result.runs[0].summary.FindGroup(group);
    std::vector<std::string> members;
    for (const auto& seq : result.sequences) {
      if (group == "overall" || seq.group == group) members.push_back(seq.name);
    }
    os << "## " << group << " (" << members.size() << " sequences, " << first->num_pairs
       << " pairs)\n\n";
    os << "| method | N |";
    for (int c : mma_columns) os << " MMA@" << ThresholdLabel(thresholds[c]) << " |";
    os << " paper-MMA@" << t5_label << " | rep@" << rep_label << "px | #matches | #correct@"
       << t5_label << "px | #kpts | #returned |\n";
    os << "|---|---:|";
    for (size_t c = 0; c < mma_columns.size(); ++c) os << "---:|";
    os << "---:|---:|---:|---:|---:|---:|\n";
    for (const MethodRun& run : result.runs) {
      const GroupMetrics* m = run.summary.FindGroup(group);
      if (!m) continue;
      os << "| " << run.method << " | " << run.budget << " |";
      for (int c : mma_columns) os << " " << Fixed(m->mma[c], 3) << " |";
      os << " " << Fixed(m->paper_mma[t5], 3) << " | " << Fixed(m->repeatability, 3) << " | "
         << Fixed(m->num_matches, 1) << " | " << Fixed(m->num_correct[t5], 1) << " | "
         << Fixed(m->num_keypoints, 1) << " | " << Fixed(m->num_returned, 1) << " |\n";
    }
    os << "\n";
  }

  if (!plot_files.empty()) {
    os << "## Plots\n\n";
    for (const auto& f : plot_files) os << "![" << f << "](" << f << ")\n\n";
  }

  os << "## Sequences\n\n| group | sequences |\n|---|---|\n";
  for (const std::string& group : GroupNames(result)) {
    if (group == "overall") continue;
    os << "| " << group << " |";
    std::string sep = " ";
    for (const auto& seq : result.sequences) {
      if (seq.group != group) continue;
      os << sep << seq.name;
      sep = ", ";
    }
    os << " |\n";
  }
  if (!result.skipped.empty()) {
    os << "\nSkipped:\n\n";
    for (const auto& s : result.skipped) os << "- " << s.name << ": " << s.reason << "\n";
  }
  os << "\n## Methods\n\n";
  std::vector<std::string> seen;
  for (const MethodRun& run : result.runs) {
    if (std::find(seen.begin(), seen.end(), run.method) != seen.end()) continue;
    seen.push_back(run.method);
    os << "- `" << run.method << "`: " << run.description << "\n";
  }
  return os.str();
}

std::vector<std::string> WritePlots(const HomographyEvalResult& result,
                                    const std::string& output_dir, const PlotOptions& options) {
  HDDNET_CHECK(!result.runs.empty(), "WritePlots: no results to plot");
  fs::create_directories(output_dir);
  const std::vector<double>& thresholds = result.options.eval.thresholds;
  const std::vector<std::string> groups = GroupNames(result);
  const size_t num_runs = result.runs.size();

  // Colour per method, dash and point type per budget.
  std::vector<std::string> methods;
  std::vector<int> budgets;
  for (const auto& run : result.runs) {
    if (std::find(methods.begin(), methods.end(), run.method) == methods.end())
      methods.push_back(run.method);
    if (std::find(budgets.begin(), budgets.end(), run.budget) == budgets.end())
      budgets.push_back(run.budget);
  }
  const char* const colours[] = {"#d62728", "#1f77b4", "#2ca02c", "#9467bd",
                                 "#ff7f0e", "#8c564b", "#e377c2", "#17becf"};
  const int point_types[] = {7, 5, 9, 11, 13, 1, 2, 3};

  const fs::path tmp = fs::path(output_dir) / ".plot_tmp";
  fs::remove_all(tmp);
  fs::create_directories(tmp);
  struct Cleanup {
    fs::path dir;
    ~Cleanup() {
      std::error_code ec;
      fs::remove_all(dir, ec);
    }
  } cleanup{tmp};

  std::vector<std::string> written;
  for (const bool paper : {false, true}) {
    const std::string stem = paper ? "paper_mma" : "mma";
    // Columns: threshold, then for each group every run.
    std::ostringstream data;
    for (size_t t = 0; t < thresholds.size(); ++t) {
      data << Num(thresholds[t]);
      for (const auto& group : groups) {
        for (const auto& run : result.runs) {
          const GroupMetrics* m = run.summary.FindGroup(group);
          data << " " << (m ? Num(paper ? m->paper_mma[t] : m->mma[t]) : "NaN");
        }
      }
      data << "\n";
    }
    const std::string data_path = (tmp / (stem + ".dat")).string();
    WriteFileAtomic(data_path, data.str());

    const int columns = std::min<int>(options.max_columns, static_cast<int>(groups.size()));
    const int rows = (static_cast<int>(groups.size()) + columns - 1) / columns;
    const std::string png = stem + ".png";
    auto script = [&](const std::string& terminal) {
      std::ostringstream gp;
      // noenhanced: '_' in method names is not a subscript.
      gp << "set terminal " << terminal << " noenhanced size " << columns * options.panel_width << ","
         << rows * options.panel_height + 40 << (terminal == "pngcairo" ? " font 'sans,10'" : "")
         << "\n";
      gp << "set output '" << (fs::path(output_dir) / png).string() << "'\n";
      gp << "set multiplot layout " << rows << "," << columns << " title '"
         << (paper ? "paper-MMA = correct matches / N (HDD-Net paper)"
                   : "MMA = correct matches / matches (D2-Net)")
         << "'\n";
      gp << "set xrange [" << Num(thresholds.front()) << ":" << Num(thresholds.back()) << "]\n";
      gp << "set yrange [0:1]\nset grid\nset xlabel 'threshold [px]'\n";
      gp << "set ylabel '" << (paper ? "paper-MMA" : "MMA") << "'\n";
      gp << "set key top left font ',8'\n";
      for (size_t g = 0; g < groups.size(); ++g) {
        const GroupMetrics* first = result.runs[0].summary.FindGroup(groups[g]);
        gp << "set title '" << groups[g] << " (" << (first ? first->num_pairs : 0)
           << " pairs)'\n";
        gp << "plot ";
        for (size_t r = 0; r < num_runs; ++r) {
          const MethodRun& run = result.runs[r];
          const size_t mi = std::find(methods.begin(), methods.end(), run.method) - methods.begin();
          const size_t bi = std::find(budgets.begin(), budgets.end(), run.budget) - budgets.begin();
          gp << (r ? ", \\\n     " : "") << "'" << data_path << "' using 1:"
             << 2 + g * num_runs + r << " with linespoints lw 2 lc rgb '" << colours[mi % 8]
             << "' dt " << 1 + bi % 5 << " pt " << point_types[bi % 8] << " ps 0.8 title '"
             << RunLabel(run) << "'";
        }
        gp << "\n";
      }
      gp << "unset multiplot\n";
      return gp.str();
    };

    const std::string log_path = (tmp / (stem + ".log")).string();
    const std::string gp_path = (tmp / (stem + ".gp")).string();
    int status = -1;
    for (const std::string terminal : {"pngcairo", "png"}) {
      WriteFileAtomic(gp_path, script(terminal));
      status = RunProgram({options.gnuplot_executable, gp_path}, log_path);
      if (status == 0) break;
    }
    HDDNET_CHECK(status == 0, "gnuplot failed (status ", status, ") on '", gp_path, "':\n",
                 LogTail(log_path));
    written.push_back(png);
  }
  return written;
}

void WriteReports(const HomographyEvalResult& result, const std::string& output_dir,
                  const std::string& command_line, const PlotOptions& plot_options,
                  std::ostream* log) {
  fs::create_directories(output_dir);
  std::vector<std::string> plots;
  try {
    plots = WritePlots(result, output_dir, plot_options);
  } catch (const Error& e) {
    if (log) *log << "WARNING: no plots: " << e.what() << std::endl;
  }
  WriteFileAtomic((fs::path(output_dir) / "results.json").string(),
                  ResultsToJson(result, command_line));
  WriteFileAtomic((fs::path(output_dir) / "results.md").string(),
                  ResultsToMarkdown(result, command_line, plots));
  if (log) {
    *log << "Wrote " << (fs::path(output_dir) / "results.json").string() << ", results.md";
    for (const auto& p : plots) *log << ", " << p;
    *log << std::endl;
  }
}

}  // namespace hddnet
