#include "training/trainer_impl.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>

#include "training/losses.h"

namespace hddnet::training {
namespace fs = std::filesystem;
using torch::Tensor;
using namespace trainer_internal;  // NOLINT: the helpers the trainer's files share

namespace trainer_internal {

Tensor HomographyTensor(const std::vector<const Homography*>& hs) {
  auto t = torch::empty({static_cast<int64_t>(hs.size()), 3, 3}, torch::kFloat32);
  float* p = t.data_ptr<float>();
  for (const Homography* h : hs)
    for (double v : *h) *p++ = static_cast<float>(v);
  return t;
}

}  // namespace trainer_internal

Trainer::Impl::Batch Trainer::Impl::NextBatch() {
  const int64_t s = o.data.crop_size, n = s * s;
  std::vector<const Homography*> b2a, a2b;
  for (int64_t i = 0; i < o.batch_size; ++i) {
    if (cursor >= static_cast<int64_t>(order.size())) {
      std::shuffle(order.begin(), order.end(), rng);
      cursor = 0;
      ++epoch;
    }
    const int64_t k = order[cursor++];
    const bool swap = o.random_swap && (rng() & 1);
    const uint8_t* src = data.train.src.data() + k * n;
    const uint8_t* dst = data.train.dst.data() + k * n;
    std::memcpy(u8_a[i].data_ptr(), swap ? dst : src, n);
    std::memcpy(u8_b[i].data_ptr(), swap ? src : dst, n);
    // a -> b is src -> dst, or the reverse when swapped.
    a2b.push_back(swap ? &data.train.dst_to_src[k] : &data.train.src_to_dst[k]);
    b2a.push_back(swap ? &data.train.src_to_dst[k] : &data.train.dst_to_src[k]);
  }
  Batch bt;
  auto prep = [&](const Tensor& u8) {
    auto x = u8.to(device).to(torch::kFloat32).mul_(1.0 / 255.0);
    return o.channels_last ? x.contiguous(torch::MemoryFormat::ChannelsLast) : x;
  };
  bt.a = prep(u8_a);
  bt.b = prep(u8_b);
  bt.h_a2b = HomographyTensor(a2b).to(device);
  bt.h_b2a = HomographyTensor(b2a).to(device);
  return bt;
}

Tensor Trainer::Impl::Both(const Batch& bt) {
  auto x = torch::cat({bt.a, bt.b}, 0);
  return o.channels_last ? x.contiguous(torch::MemoryFormat::ChannelsLast) : x;
}

void Trainer::Impl::ClipAndStep(torch::optim::Adam& opt, torch::nn::Module& net) {
  if (o.clip_grad_norm > 0) torch::nn::utils::clip_grad_norm_(net.parameters(), o.clip_grad_norm);
  opt.step();
}

// L_R&D = w_msip L_M-SIP + beta L_MS-Trip; returns (msip, mstrip, total) values.
Tensor Trainer::Impl::DetectorLoss(const Tensor& sa, const Tensor& sb, const Tensor& da,
                                   const Tensor& db, const Batch& bt, StepRecord* rec) {
  Tensor loss = torch::zeros({}, sa.options());
  if (o.msip_weight > 0) {
    RECORD_USER_SCOPE("hddnet::step.loss_msip");
    auto l = MsipLoss(sa, sb, bt.h_b2a, bt.h_a2b, o.msip);
    rec->msip = l.item<double>();
    loss = loss + o.msip_weight * l;
  }
  if (o.mstrip_weight > 0) {
    RECORD_USER_SCOPE("hddnet::step.loss_mstrip");
    auto l = MsTripLoss(sa, sb, da, db, bt.h_b2a, bt.h_a2b, o.mstrip);
    rec->mstrip = l.item<double>();
    loss = loss + o.mstrip_weight * l;
  }
  rec->detector = loss.item<double>();
  return loss;
}

Tensor Trainer::Impl::DescLoss(const Tensor& da, const Tensor& db, const Tensor& sa, const Batch& bt,
                               StepRecord* rec) {
  RECORD_USER_SCOPE("hddnet::step.loss_hardnet");
  const int64_t s = o.data.crop_size;
  auto l = o.hardnet_weight * DescriptorLoss(da, db, sa.detach(), bt.h_a2b, s, s, o.hardnet);
  rec->descriptor = l.item<double>();
  return l;
}

void Trainer::Impl::SplitBatch(const Tensor& x, Tensor* a, Tensor* b) {
  const int64_t n = o.batch_size;
  *a = x.slice(0, 0, n);
  *b = x.slice(0, n, 2 * n);
}

StepRecord Trainer::Impl::TrainStep() {
  StepRecord rec;
  rec.step = step + 1;
  if (o.schedule == "joint") {
    Batch bt;
    Tensor x;
    {
      RECORD_USER_SCOPE("hddnet::step.data");
      bt = NextBatch();
      x = Both(bt);
    }
    model->detector->train(o.TrainsDetector());
    model->descriptor->train(o.TrainsDescriptor());
    Tensor s, d, sa, sb, da, db;
    {
      RECORD_USER_SCOPE("hddnet::step.detector_forward");
      std::unique_ptr<torch::NoGradGuard> no_grad;
      if (!o.TrainsDetector()) no_grad = std::make_unique<torch::NoGradGuard>();
      s = Forward(model->detector, x);
    }
    const bool need_desc = o.TrainsDescriptor() || o.mstrip_weight > 0;
    if (need_desc) {
      RECORD_USER_SCOPE("hddnet::step.descriptor_forward");
      std::unique_ptr<torch::NoGradGuard> no_grad;
      if (!o.TrainsDescriptor()) no_grad = std::make_unique<torch::NoGradGuard>();
      d = Forward(model->descriptor, x);
      SplitBatch(d, &da, &db);
    }
    SplitBatch(s, &sa, &sb);
    Tensor total = torch::zeros({}, s.options());
    if (o.TrainsDetector()) total = total + DetectorLoss(sa, sb, da, db, bt, &rec);
    if (o.TrainsDescriptor()) total = total + DescLoss(da, db, sa, bt, &rec);
    if (det_opt) det_opt->zero_grad();
    if (desc_opt) desc_opt->zero_grad();
    {
      RECORD_USER_SCOPE("hddnet::step.backward");
      total.backward();
    }
    RECORD_USER_SCOPE("hddnet::step.optimizer");
    if (det_opt) ClipAndStep(*det_opt, *model->detector);
    if (desc_opt) ClipAndStep(*desc_opt, *model->descriptor);
    return rec;
  }
  // Alternating: a detector step, then a descriptor step, each on its own batch.
  if (o.TrainsDetector()) {
    const Batch bt = NextBatch();
    auto x = Both(bt);
    model->detector->train();
    Tensor sa, sb, da, db;
    SplitBatch(Forward(model->detector, x), &sa, &sb);
    if (o.mstrip_weight > 0) {
      torch::NoGradGuard no_grad;  // the descriptor is frozen for this term
      model->descriptor->train(o.TrainsDescriptor());
      SplitBatch(Forward(model->descriptor, x), &da, &db);
    }
    auto loss = DetectorLoss(sa, sb, da, db, bt, &rec);
    det_opt->zero_grad();
    loss.backward();
    ClipAndStep(*det_opt, *model->detector);
  }
  if (o.TrainsDescriptor()) {
    const Batch bt = NextBatch();
    auto x = Both(bt);
    Tensor sa, sb, da, db;
    {
      torch::NoGradGuard no_grad;  // the detector only proposes the sampling points here
      model->detector->train(o.TrainsDetector());
      SplitBatch(Forward(model->detector, x), &sa, &sb);
    }
    model->descriptor->train();
    SplitBatch(Forward(model->descriptor, x), &da, &db);
    auto loss = DescLoss(da, db, sa, bt, &rec);
    desc_opt->zero_grad();
    loss.backward();
    ClipAndStep(*desc_opt, *model->descriptor);
  }
  return rec;
}

void Trainer::Impl::SetLearningRates() {
  if (o.lr_decay_steps <= 0 || o.lr_decay >= 1.0) return;
  const double f = std::pow(o.lr_decay, static_cast<double>(step / o.lr_decay_steps));
  auto set = [](torch::optim::Adam* opt, double lr) {
    if (!opt) return;
    for (auto& g : opt->param_groups()) static_cast<torch::optim::AdamOptions&>(g.options()).lr(lr);
  };
  set(det_opt.get(), o.lr_detector * f);
  set(desc_opt.get(), o.lr_descriptor * f);
}

int Trainer::Impl::ImagesPerStep() const {
  const int per_batch = 2 * o.batch_size;
  if (o.schedule == "joint") return per_batch;
  return per_batch * ((o.TrainsDetector() ? 1 : 0) + (o.TrainsDescriptor() ? 1 : 0));
}

}  // namespace hddnet::training
