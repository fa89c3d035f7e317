#include "training/trainer_impl.h"

#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "util/error.h"
#include "util/misc.h"

namespace hddnet::training {
namespace fs = std::filesystem;
using torch::Tensor;
using namespace trainer_internal;  // NOLINT: the helpers the trainer's files share

namespace trainer_internal {

std::string NowIso() {
  const std::time_t t = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

std::string Fixed(double v, int precision) {
  std::ostringstream os;
  os << std::fixed << std::setprecision(precision) << v;
  return os.str();
}

// Keeps the CSV's header and the rows whose first field (the step) is <= max_step.
void TruncateCsv(const std::string& path, int64_t max_step) {
  if (!fs::exists(path)) return;
  std::istringstream in(ReadFileToString(path));
  std::string line, out;
  bool header = true;
  while (std::getline(in, line)) {
    if (header || (!line.empty() && std::stoll(line.substr(0, line.find(','))) <= max_step)) {
      out += line + "\n";
    }
    header = false;
  }
  WriteFileAtomic(path, out);
}

void AppendLine(const std::string& path, const std::string& header, const std::string& line) {
  const bool fresh = !fs::exists(path) || fs::file_size(path) == 0;
  std::ofstream out(path, std::ios::app);
  HDDNET_CHECK(out, "cannot write '", path, "'");
  if (fresh) out << header << "\n";
  out << line << "\n";
}

}  // namespace trainer_internal

void Trainer::Impl::Plot() {
  if (!o.plot) return;
  if (std::system("command -v gnuplot > /dev/null 2>&1") != 0) {
    std::cout << "Note: gnuplot not found, no curves.png" << std::endl;
    return;
  }
  const fs::path dir = o.output_dir;
  const bool have_val = fs::exists(dir / "validation.csv");
  const int panels = (o.TrainsDetector() ? 1 : 0) + (o.TrainsDescriptor() ? 1 : 0) + (have_val ? 1 : 0);
  std::ostringstream gp;
  // Raw per-step losses (thin) and their exponential moving average (thick).
  gp << "set terminal pngcairo noenhanced size " << 480 * panels << ",460\n"
     << "set output 'curves.png'\n"
     << "set datafile separator ','\n"
     << "set multiplot layout 1," << panels << "\n"
     << "set xlabel 'step'\nset grid\nset key top right\na = 0.05\n"
     << "ema(x) = (ema_v = (ema_v != ema_v) ? x : a * x + (1 - a) * ema_v, ema_v)\n";
  if (o.TrainsDetector()) {
    gp << "set title 'detector loss (w_msip M-SIP + beta MS-Trip)'\n"
       << "ema_v = NaN\n"
       << "plot 'log.csv' using 1:6 with lines lc rgb '#b0c4de' title 'per step', "
          "'' using 1:(ema($6)) with lines lw 2 lc rgb '#1f3f8f' title 'moving average'\n";
  }
  if (o.TrainsDescriptor()) {
    gp << "set title 'descriptor loss (HardNet)'\n"
       << "ema_v = NaN\n"
       << "plot 'log.csv' using 1:7 with lines lc rgb '#f4c2a1' title 'per step', "
          "'' using 1:(ema($7)) with lines lw 2 lc rgb '#a03010' title 'moving average'\n";
  }
  if (have_val) {
    gp << "set title 'validation'\nset yrange [0:1]\nset key bottom right\n"
       << "plot 'validation.csv' using 1:5 with linespoints title 'repeatability@3px'";
    if (o.SelectedMetric() != "repeatability") {
      gp << ", '' using 1:3 with linespoints title 'MMA@3px', '' using 1:4 with linespoints "
            "title 'MMA@5px'";
    }
    gp << "\n";
  }
  gp << "unset multiplot\n";
  WriteFileAtomic((dir / "curves.gp").string(), gp.str());
  const std::string cmd = Msg("cd '", dir.string(), "' && gnuplot curves.gp > curves.log 2>&1");
  if (std::system(cmd.c_str()) != 0) {
    std::cout << "Note: gnuplot failed, see " << (dir / "curves.log").string() << std::endl;
  }
}

void Trainer::Impl::WriteProfile(const OpProfile& p, int64_t last_step) const {
  const std::string path = (fs::path(o.output_dir) / "profile.md").string();
  WriteFileAtomic(path, Msg("# Training step profile\n\nhddnet_train, steps ",
                            last_step - p.repetitions + 1, "-", last_step, ", schedule ",
                            o.schedule, ", batch ", o.batch_size, " pairs, crop ",
                            o.data.crop_size, ", ", o.num_threads, " thread(s), ", o.device,
                            ". The `hddnet::step.*` rows are the step's phases (their total ",
                            "includes the operators inside).\n\n", p.ToMarkdown()));
  std::cout << "Profile of " << p.repetitions << " steps written to " << path << std::endl;
}

}  // namespace hddnet::training
