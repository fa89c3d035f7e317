#include "training/trainer_impl.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <iostream>
#include <numeric>
#include <sstream>

#include "nets/model_file.h"
#include "util/cpu_isa.h"
#include "util/error.h"
#include "util/misc.h"
#include "util/timer.h"

namespace hddnet::training {
namespace fs = std::filesystem;
using torch::Tensor;
using namespace trainer_internal;  // NOLINT: the helpers the trainer's files share

// Steps of an invocation before profiling starts (the first steps allocate and plan).
constexpr int64_t kProfileWarmupSteps = 2;

namespace {

nets::ModelConfig VariantConfig(const std::string& variant) {
  return variant == "paper" ? nets::ModelConfig::Paper() : nets::ModelConfig::Release();
}

// SIGINT / SIGTERM while training: finish the step, write a checkpoint and stop (a second
// signal kills at once). Installed even where the shell made background jobs ignore
// SIGINT, so that `kill -INT` pauses a run started with `&`.
std::atomic<bool> g_stop_requested{false};

extern "C" void RequestStop(int sig) {
  g_stop_requested.store(true);
  std::signal(sig, SIG_DFL);
}

class StopOnSignals {
 public:
  StopOnSignals() {
    g_stop_requested.store(false);
    previous_int_ = std::signal(SIGINT, RequestStop);
    previous_term_ = std::signal(SIGTERM, RequestStop);
  }
  ~StopOnSignals() {
    std::signal(SIGINT, previous_int_);
    std::signal(SIGTERM, previous_term_);
  }
  StopOnSignals(const StopOnSignals&) = delete;
  StopOnSignals& operator=(const StopOnSignals&) = delete;

 private:
  void (*previous_int_)(int);
  void (*previous_term_)(int);
};

// Copies the parameters and buffers of `from` whose names start with `prefix` ("" = all)
// into `to` (the same architecture under that prefix).
void CopyState(nets::HDDNet& from, nets::HDDNet& to, const std::string& prefix = "") {
  torch::NoGradGuard no_grad;
  auto src_p = from->named_parameters(true), dst_p = to->named_parameters(true);
  for (auto& item : dst_p)
    if (item.key().rfind(prefix, 0) == 0) item.value().copy_(src_p[item.key()]);
  auto src_b = from->named_buffers(true), dst_b = to->named_buffers(true);
  for (auto& item : dst_b)
    if (item.key().rfind(prefix, 0) == 0) item.value().copy_(src_b[item.key()]);
}

// The "detector.*" lines of a model configuration's text.
std::string DetectorConfigText(const nets::ModelConfig& config) {
  std::istringstream in(config.ToText());
  std::string line, out;
  while (std::getline(in, line))
    if (line.rfind("detector.", 0) == 0) out += line + "\n";
  return out;
}

}  // namespace

void Trainer::Impl::Setup() {
  o.Check();
  bf16_ = o.ResolvedPrecision() == "bf16";
  torch::set_num_threads(o.num_threads);
  if (o.device == "cuda") {
    HDDNET_CHECK(torch::cuda::is_available(),
                 "train.device = cuda, but this LibTorch has no CUDA or there is no GPU");
    device = torch::Device(torch::kCUDA);
  }
  fs::create_directories(o.output_dir);
  ckpt_dir = (fs::path(o.output_dir) / "checkpoints").string();
  fs::create_directories(ckpt_dir);
  torch::manual_seed(o.seed);
  rng.seed(o.seed);

  model = nets::HDDNet(VariantConfig(o.model_variant));
  if (!o.init_model.empty()) {
    nets::ModelFileInfo info;
    nets::HDDNet init = nets::LoadModelFile(o.init_model, &info);
    if (o.init_parts == "detector") {
      HDDNET_CHECK(DetectorConfigText(info.config) == DetectorConfigText(model->config()),
                   "model.init '", o.init_model, "' holds a different detector architecture");
      CopyState(init, model, "detector.");
    } else {
      HDDNET_CHECK(info.config.ToText() == model->config().ToText(), "model.init '",
                   o.init_model, "' holds a different architecture than model.variant = ",
                   o.model_variant, " (model.init_parts = detector copies its detector only)");
      CopyState(init, model);
    }
    std::cout << "Initialised " << (o.init_parts == "detector" ? "the detector " : "")
              << "from '" << o.init_model << "' (" << info.metadata["training_steps"]
              << " steps)" << std::endl;
  }
  model->to(device);
  if (o.channels_last) {
    torch::NoGradGuard no_grad;
    for (auto& p : model->parameters())
      if (p.dim() == 4) p.set_data(p.contiguous(torch::MemoryFormat::ChannelsLast));
    for (auto& b : model->buffers())
      if (b.dim() == 4) b.set_data(b.contiguous(torch::MemoryFormat::ChannelsLast));
  }
  auto adam = [&](std::vector<Tensor> params, double lr) {
    return std::make_unique<torch::optim::Adam>(
        params, torch::optim::AdamOptions(lr).weight_decay(o.weight_decay));
  };
  if (o.TrainsDetector()) det_opt = adam(model->detector->parameters(), o.lr_detector);
  if (o.TrainsDescriptor()) desc_opt = adam(model->descriptor->parameters(), o.lr_descriptor);

  data = LoadOrGeneratePairs(o.data_dir, o.data, o.ResolvedCachePath(), /*verbose=*/true);
  HDDNET_CHECK(static_cast<int64_t>(data.train.size()) >= 1, "no training pairs");
  order.resize(data.train.size());
  std::iota(order.begin(), order.end(), 0);
  cursor = static_cast<int64_t>(order.size());  // a new epoch starts at the first batch
  const int64_t s = o.data.crop_size;
  u8_a = torch::empty({o.batch_size, 1, s, s}, torch::kUInt8);
  u8_b = torch::empty({o.batch_size, 1, s, s}, torch::kUInt8);
  if (o.mstrip_weight > 0 && !o.TrainsDescriptor() && o.init_model.empty()) {
    std::cout << "Warning: MS-Trip with an untrained, frozen descriptor (no model.init and "
                 "loss.hardnet_weight = 0) only sees random descriptors"
              << std::endl;
  }
}

TrainingSummary Trainer::Impl::Run(bool resume) {
  const StopOnSignals stop_on_signals;
  Setup();
  TrainingSummary summary;
  const std::string log_path = (fs::path(o.output_dir) / "log.csv").string();
  const std::string val_path = (fs::path(o.output_dir) / "validation.csv").string();
  if (resume) {
    LoadCheckpoint();
    TruncateCsv(log_path, step);
    TruncateCsv(val_path, step);
  } else {
    fs::remove(log_path);
    fs::remove(val_path);
  }
  WriteFileAtomic((fs::path(o.output_dir) / "config.toml").string(),
                  "# Resolved configuration of this run (hddnet_train)\n" + o.ToText());
  summary.first_step = step;
  std::cout << "Training " << (o.TrainsDetector() ? "detector" : "")
            << (o.TrainsDetector() && o.TrainsDescriptor() ? " + " : "")
            << (o.TrainsDescriptor() ? "descriptor" : "") << " (" << o.model_variant << ", "
            << o.schedule << ") on " << data.train.size() << " pairs, batch " << o.batch_size
            << ", " << o.num_threads << " thread(s), " << o.device << ", "
            << o.ResolvedPrecision() << ", steps " << step << " -> " << o.max_steps << std::endl;
  if (bf16_ && !NativeBf16Allowed())
    std::cout << "Warning: train.precision = \"bf16\" on a CPU without AVX512-BF16 or AMX: "
                 "LibTorch emulates it, far slower than fp32 (use \"auto\" or \"fp32\")"
              << std::endl;
  Timer total;
  if (o.validate_at_start && step == 0 && !data.validation.empty()) RunValidation(&summary, 0);
  double step_seconds = 0;  // training steps only (no validation, no checkpoints)
  Timer interval;
  int64_t interval_steps = 0;
  const int images = ImagesPerStep();
  bool stopped_early = false;
  OpProfile profile;
  while (step < o.max_steps) {
    SetLearningRates();
    Timer t;
    StepRecord rec;
    const int64_t run_step = step - summary.first_step;  // steps done by this invocation
    if (o.profile_steps > 0 && run_step >= kProfileWarmupSteps &&
        run_step < kProfileWarmupSteps + o.profile_steps) {
      profile.Merge(ProfileOps([&] { rec = TrainStep(); }));
      if (run_step + 1 == kProfileWarmupSteps + o.profile_steps || step + 1 == o.max_steps)
        WriteProfile(profile, step + 1);
    } else {
      rec = TrainStep();
    }
    const double dt = t.ElapsedSeconds();
    step_seconds += dt;
    ++step;
    ++interval_steps;
    HDDNET_CHECK(std::isfinite(rec.detector) && std::isfinite(rec.descriptor),
                 "the loss is not finite at step ", step, " (detector ", rec.detector,
                 ", descriptor ", rec.descriptor, "): lower the learning rates");
    summary.steps.push_back(rec);
    const double elapsed = elapsed_before + total.ElapsedSeconds();
    AppendLine(log_path,
               "step,epoch,elapsed_s,msip,mstrip,detector_loss,descriptor_loss,step_s",
               Msg(step, ",", epoch, ",", Fixed(elapsed, 2), ",", rec.msip, ",", rec.mstrip, ",",
                   rec.detector, ",", rec.descriptor, ",", Fixed(dt, 4)));
    if (step % o.log_every == 0 || step == o.max_steps) {
      const double sec = interval.ElapsedSeconds();
      const double sps = interval_steps / std::max(sec, 1e-9);
      std::cout << "step " << step << "/" << o.max_steps << "  epoch " << epoch << "  detector "
                << Fixed(rec.detector, 3) << " (msip " << Fixed(rec.msip, 3) << ", mstrip "
                << Fixed(rec.mstrip, 3) << ")  descriptor " << Fixed(rec.descriptor, 4) << "  | "
                << Fixed(sps, 3) << " steps/s, " << Fixed(sps * images, 1) << " images/s"
                << "  | " << FormatDuration(elapsed) << ", eta "
                << FormatDuration((o.max_steps - step) / std::max(sps, 1e-9)) << std::endl;
      interval.Restart();
      interval_steps = 0;
    }
    const bool interrupted = g_stop_requested.load();
    const bool out_of_time =
        interrupted || (o.max_seconds > 0 && total.ElapsedSeconds() >= o.max_seconds);
    if (!interrupted && o.validate_every > 0 && step % o.validate_every == 0 && step < o.max_steps) {
      RunValidation(&summary, elapsed);
      Plot();
    }
    if ((o.checkpoint_every > 0 && step % o.checkpoint_every == 0) || step == o.max_steps ||
        out_of_time) {
      SaveCheckpoint(elapsed);
    }
    if (out_of_time && step < o.max_steps) {
      std::cout << "Stopping at step " << step << ": "
                << (interrupted ? std::string("interrupted")
                                : Msg("train.max_seconds = ", o.max_seconds, " reached"))
                << " (resume with --resume 1)" << std::endl;
      stopped_early = true;
      break;
    }
  }
  const double elapsed = elapsed_before + total.ElapsedSeconds();
  // An interrupted run exits promptly: no final validation (the next part validates).
  if (!g_stop_requested.load() && !data.validation.empty() &&
      (summary.validations.empty() || summary.validations.back().step != step)) {
    const double best_before = best;
    RunValidation(&summary, elapsed);
    // The last checkpoint was written before this validation: keep its best in step.
    if (best != best_before) SaveCheckpoint(elapsed);
  }
  summary.final_model_path = (fs::path(o.output_dir) / "final.hddnet").string();
  nets::SaveModelFile(summary.final_model_path, model, Metadata(elapsed));
  if (summary.best_model_path.empty() && best_step > 0) {
    summary.best_model_path = (fs::path(o.output_dir) / "best.hddnet").string();
  }
  Plot();
  summary.last_step = step;
  summary.best_metric = best;
  summary.best_step = best_step;
  summary.seconds = step_seconds;
  const int64_t done = step - summary.first_step;
  summary.steps_per_second = done / std::max(step_seconds, 1e-9);
  summary.images_per_second = summary.steps_per_second * images;
  std::cout << (stopped_early ? "Stopped" : "Finished") << " at step " << step << ": "
            << Fixed(summary.steps_per_second, 3) << " steps/s, "
            << Fixed(summary.images_per_second, 1) << " images/s over " << done << " steps ("
            << FormatDuration(step_seconds) << " in steps), peak memory "
            << PeakRssBytes() / (1 << 20) << " MiB; best " << o.SelectedMetric() << " "
            << Fixed(best, 4) << " at step " << best_step << "; model: " << summary.final_model_path
            << std::endl;
  return summary;
}

Trainer::Trainer(const TrainerOptions& options) : impl_(std::make_unique<Impl>(options)) {}
Trainer::~Trainer() = default;
TrainingSummary Trainer::Run(bool resume) { return impl_->Run(resume); }

}  // namespace hddnet::training
