#include "training/trainer_impl.h"

#include <ATen/CPUGeneratorImpl.h>

#include <algorithm>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "nets/model_file.h"
#include "util/error.h"
#include "util/hash.h"
#include "util/misc.h"

namespace hddnet::training {
namespace fs = std::filesystem;
using torch::Tensor;
using namespace trainer_internal;  // NOLINT: the helpers the trainer's files share

namespace {

// "train-imagenet-sample" for one folder; "a, b (x2)" for a weighted list.
std::string SourceNames(const std::string& data_dir) {
  std::string names;
  for (const ImageRoot& r : ParseImageRoots(data_dir)) {
    names += (names.empty() ? "" : ", ") + fs::path(r.dir).filename().string();
    if (r.weight != 1) names += Msg(" (x", r.weight, ")");
  }
  return names;
}

}  // namespace

std::map<std::string, std::string> Trainer::Impl::Metadata(double seconds) const {
  std::map<std::string, std::string> m;
  m["training_steps"] = std::to_string(step);
  m["training_data"] = !o.training_data.empty()
                           ? o.training_data
                           : Msg("synthetic pairs from '", SourceNames(o.data_dir), "' (",
                                 data.train.size(), " training pairs)");
  m["licence"] = o.licence;
  m["created"] = NowIso();
  m["name"] = o.name;
  m["config"] = o.ToText();
  m["trained_parts"] = o.TrainsDetector() && o.TrainsDescriptor()
                           ? "detector+descriptor"
                           : (o.TrainsDetector() ? "detector" : "descriptor");
  if (!o.init_model.empty())
    m["initialised_from"] =
        o.init_parts == "detector" ? o.init_model + " (detector only)" : o.init_model;
  m["training_seconds"] = Fixed(seconds, 0);
  m["training_device"] = o.device;
  return m;
}

std::string Trainer::Impl::CheckpointPath(int64_t s) const {
  std::ostringstream os;
  os << "ckpt-" << std::setw(8) << std::setfill('0') << s << ".pt";
  return (fs::path(ckpt_dir) / os.str()).string();
}

void Trainer::Impl::SaveCheckpoint(double elapsed) {
  torch::serialize::OutputArchive root, m;
  model->save(m);
  root.write("model", m);
  if (det_opt) {
    torch::serialize::OutputArchive a;
    det_opt->save(a);
    root.write("optimizer_detector", a);
  }
  if (desc_opt) {
    torch::serialize::OutputArchive a;
    desc_opt->save(a);
    root.write("optimizer_descriptor", a);
  }
  std::ostringstream rng_text;
  rng_text << rng;
  root.write("step", c10::IValue(step));
  root.write("epoch", c10::IValue(epoch));
  root.write("cursor", c10::IValue(cursor));
  root.write("order", torch::tensor(order, torch::kInt64));
  root.write("rng", c10::IValue(rng_text.str()));
  {
    auto gen = at::detail::getDefaultCPUGenerator();
    std::lock_guard<std::mutex> lock(gen.mutex());
    root.write("torch_rng", gen.get_state());
  }
  root.write("best", c10::IValue(best));
  root.write("best_step", c10::IValue(best_step));
  root.write("pairs_key", c10::IValue(PairsKey()));
  root.write("elapsed", c10::IValue(elapsed));
  root.write("config", c10::IValue(o.ToText()));
  root.write("model_config", c10::IValue(model->config().ToText()));
  const std::string path = CheckpointPath(step);
  root.save_to(path + ".tmp");
  fs::rename(path + ".tmp", path);
  WriteFileAtomic((fs::path(ckpt_dir) / "latest").string(), fs::path(path).filename().string() + "\n");
  // Keep the newest keep_checkpoints files.
  std::vector<std::string> all;
  for (const auto& e : fs::directory_iterator(ckpt_dir)) {
    const std::string f = e.path().filename().string();
    if (f.rfind("ckpt-", 0) == 0 && EndsWithCaseInsensitive(f, ".pt")) all.push_back(e.path().string());
  }
  std::sort(all.begin(), all.end());
  for (size_t i = 0; i + o.keep_checkpoints < all.size(); ++i) fs::remove(all[i]);
}

void Trainer::Impl::LoadCheckpoint() {
  const std::string latest = (fs::path(ckpt_dir) / "latest").string();
  HDDNET_CHECK(fs::exists(latest), "--resume: no checkpoint in '", ckpt_dir, "'");
  const std::string path = (fs::path(ckpt_dir) / Trim(ReadFileToString(latest))).string();
  torch::serialize::InputArchive root;
  try {
    root.load_from(path, device);
  } catch (const c10::Error& e) {
    throw Error(Msg("cannot read checkpoint '", path, "': ", e.what_without_backtrace()));
  }
  c10::IValue v;
  root.read("model_config", v);
  HDDNET_CHECK(v.toStringRef() == model->config().ToText(), "checkpoint '", path,
               "' holds another architecture than model.variant = ", o.model_variant);
  root.read("config", v);
  if (v.toStringRef() != o.ToText()) {
    std::cout << "Note: the configuration differs from the checkpoint's; continuing with the new one:\n";
    std::istringstream old_cfg(v.toStringRef()), new_cfg(o.ToText());
    std::vector<std::string> a, b;
    for (std::string l; std::getline(old_cfg, l);) a.push_back(l);
    for (std::string l; std::getline(new_cfg, l);) b.push_back(l);
    for (const auto& l : b)
      if (std::find(a.begin(), a.end(), l) == a.end()) std::cout << "  now: " << l << "\n";
  }
  torch::serialize::InputArchive m;
  root.read("model", m);
  model->load(m);
  if (det_opt) {
    torch::serialize::InputArchive a;
    HDDNET_CHECK(root.try_read("optimizer_detector", a), "checkpoint '", path,
                 "' has no detector optimiser state (it was trained without the detector)");
    det_opt->load(a);
  }
  if (desc_opt) {
    torch::serialize::InputArchive a;
    HDDNET_CHECK(root.try_read("optimizer_descriptor", a), "checkpoint '", path,
                 "' has no descriptor optimiser state (it was trained without the descriptor)");
    desc_opt->load(a);
  }
  root.read("step", v);
  step = v.toInt();
  root.read("epoch", v);
  epoch = v.toInt();
  root.read("cursor", v);
  cursor = v.toInt();
  Tensor ord;
  root.read("order", ord);
  if (ord.numel() == static_cast<int64_t>(data.train.size())) {
    auto acc = ord.to(torch::kCPU).contiguous();
    order.assign(acc.data_ptr<int64_t>(), acc.data_ptr<int64_t>() + acc.numel());
  } else {
    std::cout << "Note: the training pairs changed since the checkpoint; starting a new epoch\n";
    cursor = static_cast<int64_t>(order.size());
  }
  root.read("rng", v);
  std::istringstream rng_text(v.toStringRef());
  rng_text >> rng;
  {
    Tensor state;
    if (root.try_read("torch_rng", state)) {
      auto gen = at::detail::getDefaultCPUGenerator();
      std::lock_guard<std::mutex> lock(gen.mutex());
      gen.set_state(state.to(torch::kCPU));
    }
  }
  root.read("best", v);
  best = v.toDouble();
  root.read("best_step", v);
  best_step = v.toInt();
  const std::string best_path = (fs::path(o.output_dir) / "best.hddnet").string();
  // Other pair options (e.g. a fork with another augmentation) mean other validation
  // pairs: the best so far was measured on those and says nothing about these. The
  // selection restarts; an existing best.hddnet is kept under another name, not
  // overwritten by the first validation.
  if (root.try_read("pairs_key", v) && v.toStringRef() != PairsKey()) {
    std::cout << "Note: the pair options changed since the checkpoint (other validation pairs): "
                 "the best model is selected anew from here";
    best = -1;
    best_step = -1;
    if (fs::exists(best_path)) {
      const std::string kept =
          (fs::path(o.output_dir) / ("best-before-step-" + std::to_string(step) + ".hddnet")).string();
      fs::rename(best_path, kept);
      std::cout << "; the previous best.hddnet is now '" << kept << "'";
    }
    std::cout << "\n";
  } else if (fs::exists(best_path)) {
    // best.hddnet may hold a better model than the checkpoint knows of (a validation
    // after the last checkpoint, or a copy from another run of the same line).
    const auto md = nets::ReadModelFileInfo(best_path).metadata;
    const auto it = md.find("validation_" + o.SelectedMetric());
    const auto at = md.find("validation_step");
    if (it != md.end() && std::stod(it->second) > best) {
      best = std::stod(it->second);
      if (at != md.end()) best_step = std::stoll(at->second);
      std::cout << "Note: best.hddnet (" << o.SelectedMetric() << " " << it->second << ", step "
                << best_step << ") is better than the checkpoint's best; it stays the best model\n";
    }
  }
  root.read("elapsed", v);
  elapsed_before = v.toDouble();
  if (o.channels_last) {
    torch::NoGradGuard no_grad;
    for (auto& p : model->parameters())
      if (p.dim() == 4) p.set_data(p.contiguous(torch::MemoryFormat::ChannelsLast));
  }
  std::cout << "Resumed from '" << path << "' at step " << step << std::endl;
}

// Identifies the pair set (validation pairs included) by the options that make it.
std::string Trainer::Impl::PairsKey() const { return HashString(o.data.ToText()); }

}  // namespace hddnet::training
