#pragma once
// The HDD-Net trainer: synthetic pairs -> alternating detector (L_R&D = w_msip L_M-SIP +
// beta L_MS-Trip) and descriptor (HardNet) steps with Adam, checkpoints and --resume,
// CSV logs and a gnuplot plot, validation by matching accuracy on held-out pairs, and
// the best model exported as an extractor model file (nets/model_file.h).
//
// This header is free of LibTorch: the executable and most tests include it cheaply.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "training/config.h"
#include "training/loss_options.h"
#include "training/pair_generator.h"

namespace hddnet::training {

struct TrainerOptions {
  // [model]
  std::string model_variant = "release";  // release | paper (nets/model_config.h)
  // Start from this model file (e.g. a detector-first run's export) instead of random
  // weights; its architecture must match model_variant.
  std::string init_model;
  // Which of init_model's parts to copy: "all" (same architecture), or "detector" (its
  // Key.Net only, the descriptor left random: the paper variant's descriptor trained from
  // the release line's detector start, so the two variants compare from one start).
  std::string init_parts = "all";
  std::string name = "hddnet";  // metadata "name" of the exported model

  // [data]
  std::string data_dir;    // folder(s) of natural images, "dir" or "a;b@2" (ParseImageRoots; --data_dir)
  std::string cache_path;  // pair cache; "" = <output_dir>/pairs.cache, "none" = off
  PairGeneratorOptions data;
  std::string training_data;  // metadata text; "" = derived from data_dir
  std::string licence = "the licence terms of the training images apply";

  // [loss]: a weight of 0 switches a term off (the paper's ablation is three configs).
  double msip_weight = 1.0;
  double mstrip_weight = 0.4;  // beta
  double hardnet_weight = 1.0;
  MsipOptions msip;
  MsTripOptions mstrip;
  HardNetOptions hardnet;

  // [train]
  int batch_size = 8;           // pairs per step (paper: 8)
  int64_t max_steps = 1000;     // iterations; each has a detector and a descriptor step
  // alternate: the detector and the descriptor step each take their own batch (paper);
  // joint: one batch and one forward pass for both (cheaper, same gradients per net).
  std::string schedule = "alternate";
  double lr_detector = 1e-3;
  double lr_descriptor = 1e-3;
  double weight_decay = 0.0;
  double lr_decay = 1.0;        // lr *= lr_decay every lr_decay_steps (1 = constant)
  int64_t lr_decay_steps = 0;
  double clip_grad_norm = 0.0;  // 0 = off
  bool random_swap = true;      // swap source and destination of a pair at random
  int num_threads = 1;
  bool channels_last = true;
  // Precision of the networks' forward and backward passes: "fp32", "bf16" (CPU
  // autocast: convolutions in bfloat16 with float accumulation; weights, losses and Adam
  // stay float), or "auto": bf16 where the CPU has AVX512-BF16 or AMX (there it runs the
  // convolutions ~1.8x faster), else fp32 (bf16 is emulated there, 25-30x slower).
  std::string precision = "fp32";
  std::string ResolvedPrecision() const;  // "fp32" or "bf16"
  std::string device = "cpu";   // cpu | cuda (needs a CUDA LibTorch)
  uint64_t seed = 12345;
  int64_t log_every = 10;
  int64_t checkpoint_every = 200;
  int keep_checkpoints = 2;
  // Stop after this many seconds of training (0 = no limit), with a final checkpoint,
  // so a run fits a time slot and resumes later.
  double max_seconds = 0.0;
  // > 0: after two warm-up steps, run this many steps under LibTorch's profiler and write
  // where their time went (operators, forward and backward, and the step's phases) to
  // <output_dir>/profile.md. The profiled steps train as usual.
  int profile_steps = 0;

  // [validation]
  int64_t validate_every = 200;  // steps; 0 = only at the end
  bool validate_at_start = true;
  int val_max_pairs = 100;
  int val_num_keypoints = 100;   // per crop, top by score after NMS
  int val_nms_size = 5;
  int val_border = 8;
  // Which metric picks the best model: mma3, mma5, repeatability, or auto (mma3 when the
  // descriptor is trained, repeatability otherwise).
  std::string select_metric = "auto";

  // [output]
  std::string output_dir;
  bool plot = true;  // gnuplot PNG of the curves (skipped with a note when absent)

  void Check() const;  // throws Error naming the bad option
  // Binds every option to its "section.key" (the one list the config, the command line
  // and the resolved config share).
  void Visit(ConfigBinder& binder);
  static TrainerOptions FromConfig(const Config& config);  // throws on unknown keys
  std::string ToText() const;                              // the resolved config
  std::string ResolvedCachePath() const;
  bool TrainsDetector() const { return msip_weight > 0 || mstrip_weight > 0; }
  bool TrainsDescriptor() const { return hardnet_weight > 0; }
  std::string SelectedMetric() const;  // resolves "auto"
};

struct StepRecord {
  int64_t step = 0;
  double msip = 0, mstrip = 0, detector = 0, descriptor = 0;
};

struct ValidationRecord {
  int64_t step = 0;
  double mma1 = 0, mma3 = 0, mma5 = 0;  // mutual-NN matches within 1/3/5 px, per pair mean
  double repeatability = 0;             // at 3 px
  double matches = 0, keypoints = 0;    // per pair / per image, means
};

struct TrainingSummary {
  int64_t first_step = 0, last_step = 0;  // first_step > 0 after --resume
  std::vector<StepRecord> steps;          // this run's steps
  std::vector<ValidationRecord> validations;
  double best_metric = -1;
  int64_t best_step = -1;
  std::string best_model_path, final_model_path;
  double seconds = 0, steps_per_second = 0, images_per_second = 0;
};

// Runs the training loop. The output folder receives: config.toml (resolved),
// log.csv, validation.csv, curves.png, checkpoints/, best.hddnet, final.hddnet.
class Trainer {
 public:
  explicit Trainer(const TrainerOptions& options);
  ~Trainer();
  // resume: continue from output_dir/checkpoints (Error if there is none).
  TrainingSummary Run(bool resume);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The command line of hddnet_train:
//   --config FILE --data_dir DIR --output_dir DIR [--resume 1] [--section.key=value ...]
// (the flags also accept --flag=value). Options come from the defaults, then the config
// file, then the overrides in order. Throws Error for unknown flags or keys.
struct TrainCommandLine {
  TrainerOptions options;
  bool resume = false;
  bool help = false;
  bool print_config = false;  // --print_config 1: print the resolved config and exit
  std::string config_path;
};
TrainCommandLine ParseTrainCommandLine(const std::vector<std::string>& args);
std::string TrainUsage();

// Validation metrics of one model on pairs (what Trainer reports), for tools and tests:
// loads the model file and evaluates it on `pairs`.
ValidationRecord ValidateModelFile(const std::string& model_path, const PairSet& pairs,
                                   const TrainerOptions& options);

}  // namespace hddnet::training
