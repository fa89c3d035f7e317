#pragma once
// Reports of a homography evaluation: JSON (everything, per pair), a Markdown table
// (per group, method and budget) and gnuplot PNG plots of both MMA definitions
// against the threshold, one panel per group, like Figure 5 of the HDD-Net paper.
// Nothing time- or machine-dependent goes in: the same inputs give the same files.
#include <iosfwd>
#include <string>
#include <vector>

#include "evaluation/homography_eval.h"

namespace hddnet {

std::string ResultsToJson(const HomographyEvalResult& result, const std::string& command_line);

// `plot_files`: file names (relative to the Markdown file) to show below the tables.
std::string ResultsToMarkdown(const HomographyEvalResult& result, const std::string& command_line,
                              const std::vector<std::string>& plot_files);

struct PlotOptions {
  std::string gnuplot_executable = "gnuplot";
  int panel_width = 560, panel_height = 420;  // pixels
  int max_columns = 3;                        // panels per row
};

// Writes <output_dir>/mma.png and paper_mma.png. Uses gnuplot's pngcairo terminal,
// or its png terminal when pngcairo is missing. Returns the file names written;
// throws Error when gnuplot fails (the log is in the message).
std::vector<std::string> WritePlots(const HomographyEvalResult& result,
                                    const std::string& output_dir, const PlotOptions& options);

// results.json, results.md and the plots into output_dir (created). Plot failures
// (e.g. no gnuplot) are reported on `log` and leave the tables in place.
void WriteReports(const HomographyEvalResult& result, const std::string& output_dir,
                  const std::string& command_line, const PlotOptions& plot_options,
                  std::ostream* log);

}  // namespace hddnet
