// Trainer::Impl, the state of one training run, and the helpers the trainer's files share
// (not a public header). The run is split by what it does: trainer.cc (set-up, the loop,
// signals), trainer_step.cc (one step: batch, forward, losses, backward, optimiser),
// trainer_validation.cc, trainer_checkpoint.cc (checkpoints and model metadata),
// trainer_log.cc (CSV logs, curves, the profile) and trainer_options.cc.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "nets/autocast.h"
#include "nets/hddnet.h"
#include "training/op_profile.h"
#include "training/trainer.h"

namespace hddnet::training {
namespace trainer_internal {

// "2026-12-22T07:11:02Z", now.
std::string NowIso();
std::string Fixed(double v, int precision);
// Keeps the CSV's header and the rows whose first field (the step) is <= max_step.
void TruncateCsv(const std::string& path, int64_t max_step);
// Appends a line to a CSV file, writing the header first when the file is new or empty.
void AppendLine(const std::string& path, const std::string& header, const std::string& line);

// B x 3 x 3 float homographies.
torch::Tensor HomographyTensor(const std::vector<const Homography*>& hs);

// Validation of `model` (eval mode, no gradient) on the first max_pairs pairs.
// Without descriptors (a detector-only run) only the repeatability is measured.
ValidationRecord Validate(nets::HDDNet& model, const PairSet& pairs, const TrainerOptions& o,
                          const torch::Device& device, bool with_descriptors);
// The validation value train.select_metric names (mma3, mma5 or repeatability).
double MetricOf(const ValidationRecord& r, const std::string& metric);

}  // namespace trainer_internal

struct Trainer::Impl {
  TrainerOptions o;
  torch::Device device{torch::kCPU};
  nets::HDDNet model{nullptr};
  std::unique_ptr<torch::optim::Adam> det_opt, desc_opt;
  PairDataset data;
  std::mt19937_64 rng;
  std::vector<int64_t> order;
  int64_t cursor = 0, epoch = 0, step = 0;
  double best = -1;
  int64_t best_step = -1;
  double elapsed_before = 0;  // training seconds of earlier runs (resume)
  torch::Tensor u8_a, u8_b;  // reused batch buffers
  std::string ckpt_dir;
  bool bf16_ = false;  // train.precision, resolved

  struct Batch {
    torch::Tensor a, b, h_b2a, h_a2b;
  };

  explicit Impl(const TrainerOptions& options) : o(options) {}

  // trainer.cc: set-up and the loop.
  void Setup();
  TrainingSummary Run(bool resume);

  // trainer_step.cc: one training step.
  Batch NextBatch();
  // A network's forward pass in train.precision; the result is float either way (the
  // losses run in float).
  template <typename Net>
  torch::Tensor Forward(Net& net, const torch::Tensor& x) {
    nets::CpuAutocast autocast(bf16_);
    return net->forward(x).to(torch::kFloat32);
  }
  torch::Tensor Both(const Batch& bt);
  void ClipAndStep(torch::optim::Adam& opt, torch::nn::Module& net);
  // L_R&D = w_msip L_M-SIP + beta L_MS-Trip; fills rec's msip, mstrip and detector values.
  torch::Tensor DetectorLoss(const torch::Tensor& sa, const torch::Tensor& sb,
                             const torch::Tensor& da, const torch::Tensor& db, const Batch& bt,
                             StepRecord* rec);
  torch::Tensor DescLoss(const torch::Tensor& da, const torch::Tensor& db,
                         const torch::Tensor& sa, const Batch& bt, StepRecord* rec);
  void SplitBatch(const torch::Tensor& x, torch::Tensor* a, torch::Tensor* b);
  StepRecord TrainStep();
  void SetLearningRates();
  int ImagesPerStep() const;

  // trainer_checkpoint.cc: checkpoints and the model files' metadata.
  std::map<std::string, std::string> Metadata(double seconds) const;
  std::string CheckpointPath(int64_t s) const;
  void SaveCheckpoint(double elapsed);
  void LoadCheckpoint();
  // Identifies the pair set (validation pairs included) by the options that make it.
  std::string PairsKey() const;

  // trainer_log.cc: curves and the step profile.
  void Plot();
  void WriteProfile(const OpProfile& p, int64_t last_step) const;

  // trainer_validation.cc: validates, logs and keeps the best model.
  ValidationRecord RunValidation(TrainingSummary* summary, double elapsed);
};

}  // namespace hddnet::training
