#include "training/trainer.h"

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include <algorithm>
#include <atomic>
#include <csignal>
#include <chrono>
#include <cmath>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <numeric>
#include <sstream>

#include "nets/autocast.h"
#include "nets/descriptor.h"
#include "nets/hddnet.h"
#include "nets/model_file.h"
#include "training/losses.h"
#include "training/op_profile.h"
#include "util/cpu_isa.h"
#include "util/error.h"
#include "util/hash.h"
#include "util/misc.h"
#include "util/timer.h"

namespace hddnet::training {
namespace fs = std::filesystem;
namespace F = torch::nn::functional;
using torch::Tensor;

// Steps of an invocation before profiling starts (the first steps allocate and plan).
constexpr int64_t kProfileWarmupSteps = 2;

// ---------------------------------------------------------------------------
// Options

void TrainerOptions::Visit(ConfigBinder& b) {
  b.Bind("model.variant", &model_variant);
  b.Bind("model.init", &init_model);
  b.Bind("model.init_parts", &init_parts);
  b.Bind("model.name", &name);

  b.Bind("data.data_dir", &data_dir);
  b.Bind("data.cache_path", &cache_path);
  b.Bind("data.training_data", &training_data);
  b.Bind("data.licence", &licence);
  PairGeneratorOptions& d = data;
  b.Bind("data.crop_size", &d.crop_size);
  b.Bind("data.max_rotation_deg", &d.max_rotation_deg);
  b.Bind("data.large_rotation_fraction", &d.large_rotation_fraction);
  b.Bind("data.min_scale", &d.min_scale);
  b.Bind("data.max_scale", &d.max_scale);
  b.Bind("data.max_skew", &d.max_skew);
  b.Bind("data.max_perspective", &d.max_perspective);
  b.Bind("data.min_source_step", &d.min_source_step);
  b.Bind("data.antialias", &d.antialias);
  b.Bind("data.illumination_pair_fraction", &d.illumination_pair_fraction);
  b.Bind("data.photometric", &d.photometric);
  b.Bind("data.photometric_prob", &d.photometric_prob);
  b.Bind("data.max_brightness", &d.max_brightness);
  b.Bind("data.min_contrast", &d.min_contrast);
  b.Bind("data.max_contrast", &d.max_contrast);
  b.Bind("data.min_saturation", &d.min_saturation);
  b.Bind("data.max_saturation", &d.max_saturation);
  b.Bind("data.max_hue", &d.max_hue);
  b.Bind("data.max_gamma", &d.max_gamma);
  b.Bind("data.max_shading", &d.max_shading);
  b.Bind("data.max_noise_sigma", &d.max_noise_sigma);
  b.Bind("data.blur_prob", &d.blur_prob);
  b.Bind("data.max_blur_sigma", &d.max_blur_sigma);
  b.Bind("data.texture_gradient", &d.texture_gradient);
  b.Bind("data.min_textured_fraction", &d.min_textured_fraction);
  b.Bind("data.max_attempts", &d.max_attempts);
  b.Bind("data.pairs_per_image", &d.pairs_per_image);
  b.Bind("data.val_pairs_per_image", &d.val_pairs_per_image);
  b.Bind("data.val_fraction", &d.val_fraction);
  b.Bind("data.max_images", &d.max_images);
  b.Bind("data.seed", &d.seed);

  b.Bind("loss.msip_weight", &msip_weight);
  b.Bind("loss.mstrip_weight", &mstrip_weight);
  b.Bind("loss.hardnet_weight", &hardnet_weight);
  b.Bind("loss.msip_windows", &msip.windows);
  b.Bind("loss.msip_lambdas", &msip.lambdas);
  b.Bind("loss.msip_border", &msip.border);
  b.Bind("loss.msip_weight_coordinates", &msip.weight_coordinates);
  b.Bind("loss.mstrip_windows", &mstrip.windows);
  b.Bind("loss.mstrip_lambdas", &mstrip.lambdas);
  b.Bind("loss.mstrip_margin", &mstrip.margin);
  b.Bind("loss.mstrip_temperature", &mstrip.temperature);
  b.Bind("loss.mstrip_neighbour_radius", &mstrip.neighbour_radius);
  b.Bind("loss.mstrip_anchor_swap", &mstrip.anchor_swap);
  b.Bind("loss.mstrip_border", &mstrip.border);
  b.Bind("loss.mstrip_min_visible", &mstrip.min_visible);
  b.Bind("loss.hardnet_top_k", &hardnet.detection.top_k);
  b.Bind("loss.hardnet_nms_size", &hardnet.detection.nms_size);
  b.Bind("loss.hardnet_border", &hardnet.detection.border);
  b.Bind("loss.hardnet_margin", &hardnet.margin);
  b.Bind("loss.hardnet_anchor_swap", &hardnet.anchor_swap);
  b.Bind("loss.hardnet_negative_radius", &hardnet.negative_radius);

  b.Bind("train.batch_size", &batch_size);
  b.Bind("train.max_steps", &max_steps);
  b.Bind("train.schedule", &schedule);
  b.Bind("train.lr_detector", &lr_detector);
  b.Bind("train.lr_descriptor", &lr_descriptor);
  b.Bind("train.weight_decay", &weight_decay);
  b.Bind("train.lr_decay", &lr_decay);
  b.Bind("train.lr_decay_steps", &lr_decay_steps);
  b.Bind("train.clip_grad_norm", &clip_grad_norm);
  b.Bind("train.random_swap", &random_swap);
  b.Bind("train.num_threads", &num_threads);
  b.Bind("train.channels_last", &channels_last);
  b.Bind("train.precision", &precision);
  b.Bind("train.device", &device);
  b.Bind("train.seed", &seed);
  b.Bind("train.log_every", &log_every);
  b.Bind("train.checkpoint_every", &checkpoint_every);
  b.Bind("train.keep_checkpoints", &keep_checkpoints);
  b.Bind("train.max_seconds", &max_seconds);
  b.Bind("train.profile_steps", &profile_steps);

  b.Bind("validation.every", &validate_every);
  b.Bind("validation.at_start", &validate_at_start);
  b.Bind("validation.max_pairs", &val_max_pairs);
  b.Bind("validation.num_keypoints", &val_num_keypoints);
  b.Bind("validation.nms_size", &val_nms_size);
  b.Bind("validation.border", &val_border);
  b.Bind("validation.select_metric", &select_metric);

  b.Bind("output.output_dir", &output_dir);
  b.Bind("output.plot", &plot);
}

TrainerOptions TrainerOptions::FromConfig(const Config& config) {
  TrainerOptions o;
  ConfigBinder b = ConfigBinder::Reader(config);
  o.Visit(b);
  b.Finish();
  return o;
}

std::string TrainerOptions::ToText() const {
  TrainerOptions copy = *this;
  ConfigBinder b = ConfigBinder::Writer();
  copy.Visit(b);
  return b.ToText();
}

std::string TrainerOptions::ResolvedCachePath() const {
  if (cache_path == "none") return "";
  if (!cache_path.empty()) return cache_path;
  return (fs::path(output_dir) / "pairs.cache").string();
}

std::string TrainerOptions::SelectedMetric() const {
  if (select_metric != "auto") return select_metric;
  return TrainsDescriptor() || !init_model.empty() ? "mma3" : "repeatability";
}

void TrainerOptions::Check() const {
  HDDNET_CHECK(model_variant == "release" || model_variant == "paper",
               "model.variant must be 'release' or 'paper', got '", model_variant, "'");
  HDDNET_CHECK(init_parts == "all" || init_parts == "detector",
               "model.init_parts must be 'all' or 'detector', got '", init_parts, "'");
  HDDNET_CHECK(!data_dir.empty(), "data.data_dir is not set (--data_dir DIR)");
  HDDNET_CHECK(!output_dir.empty(), "output.output_dir is not set (--output_dir DIR)");
  data.Check();
  HDDNET_CHECK(msip_weight >= 0, "loss.msip_weight must be >= 0");
  HDDNET_CHECK(mstrip_weight >= 0, "loss.mstrip_weight must be >= 0");
  HDDNET_CHECK(hardnet_weight >= 0, "loss.hardnet_weight must be >= 0");
  HDDNET_CHECK(TrainsDetector() || TrainsDescriptor(),
               "loss.msip_weight, loss.mstrip_weight and loss.hardnet_weight are all 0: nothing to train");
  msip.Check();
  mstrip.Check();
  hardnet.Check();
  HDDNET_CHECK(batch_size >= 1, "train.batch_size must be >= 1");
  HDDNET_CHECK(max_steps >= 1, "train.max_steps must be >= 1");
  HDDNET_CHECK(schedule == "alternate" || schedule == "joint",
               "train.schedule must be 'alternate' or 'joint', got '", schedule, "'");
  HDDNET_CHECK(lr_detector > 0 && lr_descriptor > 0, "train.lr_detector and train.lr_descriptor must be > 0");
  HDDNET_CHECK(weight_decay >= 0, "train.weight_decay must be >= 0");
  HDDNET_CHECK(lr_decay > 0 && lr_decay <= 1, "train.lr_decay must be in (0, 1]");
  HDDNET_CHECK(lr_decay_steps >= 0, "train.lr_decay_steps must be >= 0");
  HDDNET_CHECK(clip_grad_norm >= 0, "train.clip_grad_norm must be >= 0");
  HDDNET_CHECK(num_threads >= 1, "train.num_threads must be >= 1");
  HDDNET_CHECK(precision == "fp32" || precision == "bf16" || precision == "auto",
               "train.precision must be 'fp32', 'bf16' or 'auto', got '", precision, "'");
  HDDNET_CHECK(device == "cpu" || device == "cuda", "train.device must be 'cpu' or 'cuda', got '", device, "'");
  HDDNET_CHECK(log_every >= 1, "train.log_every must be >= 1");
  HDDNET_CHECK(checkpoint_every >= 0, "train.checkpoint_every must be >= 0");
  HDDNET_CHECK(keep_checkpoints >= 1, "train.keep_checkpoints must be >= 1");
  HDDNET_CHECK(max_seconds >= 0, "train.max_seconds must be >= 0");
  HDDNET_CHECK(profile_steps >= 0, "train.profile_steps must be >= 0");
  HDDNET_CHECK(validate_every >= 0, "validation.every must be >= 0");
  HDDNET_CHECK(val_max_pairs >= 0, "validation.max_pairs must be >= 0");
  HDDNET_CHECK(val_num_keypoints >= 1, "validation.num_keypoints must be >= 1");
  HDDNET_CHECK(val_nms_size >= 1 && val_nms_size % 2 == 1, "validation.nms_size must be odd");
  HDDNET_CHECK(val_border >= 0 && 2 * val_border < data.crop_size, "validation.border must be in [0, crop_size/2)");
  HDDNET_CHECK(select_metric == "auto" || select_metric == "mma3" || select_metric == "mma5" ||
                   select_metric == "repeatability",
               "validation.select_metric must be auto, mma3, mma5 or repeatability, got '", select_metric, "'");
}

// ---------------------------------------------------------------------------
// Helpers

std::string TrainerOptions::ResolvedPrecision() const {
  if (precision != "auto") return precision;
  return device == "cpu" && NativeBf16Allowed() ? "bf16" : "fp32";
}

namespace {

nets::ModelConfig VariantConfig(const std::string& variant) {
  return variant == "paper" ? nets::ModelConfig::Paper() : nets::ModelConfig::Release();
}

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

using nets::CpuAutocast;

Tensor HomographyTensor(const std::vector<const Homography*>& hs) {
  auto t = torch::empty({static_cast<int64_t>(hs.size()), 3, 3}, torch::kFloat32);
  float* p = t.data_ptr<float>();
  for (const Homography* h : hs)
    for (double v : *h) *p++ = static_cast<float>(v);
  return t;
}

// NMS maxima (window nms, border) of one score map 1 x 1 x H x W, top n by score:
// returns n' x 2 (x, y) and n' scores.
std::pair<Tensor, Tensor> Detect(const Tensor& score, int nms, int border, int n) {
  auto s = score.contiguous();
  const int64_t h = s.size(2), w = s.size(3);
  auto mx = F::max_pool2d(s, F::MaxPool2dFuncOptions(nms).stride(1).padding(nms / 2));
  auto keep = (s == mx) & (s > 0) & (BorderMask(1, h, w, border, s.options()) > 0);
  auto flat = torch::where(keep, s, torch::full_like(s, -1.0)).view({-1});
  const int64_t k = std::min<int64_t>(n, keep.sum().item<int64_t>());
  auto [val, idx] = flat.topk(k);
  auto idxf = idx.to(torch::kFloat32);
  return {torch::stack({torch::remainder(idxf, w), torch::floor(idxf / w)}, 1), val};
}

// Pixel distances of points p (N x 2) mapped by h to points q (M x 2): N x M.
Tensor ProjectedDistances(const Tensor& p, const Tensor& h, const Tensor& q) {
  auto pp = WarpPoints(p.unsqueeze(0), h.unsqueeze(0)).squeeze(0);
  return torch::cdist(pp, q);
}

Tensor Inside(const Tensor& p, const Tensor& h, int64_t size) {
  auto pp = WarpPoints(p.unsqueeze(0), h.unsqueeze(0)).squeeze(0);
  return (pp >= 0).all(1) & (pp <= size - 1).all(1);
}

// Validation of `model` (eval mode, no gradient) on the first max_pairs pairs.
// Without descriptors (a detector-only run) only the repeatability is measured.
ValidationRecord Validate(nets::HDDNet& model, const PairSet& pairs, const TrainerOptions& o,
                          const torch::Device& device, bool with_descriptors) {
  torch::NoGradGuard no_grad;
  model->eval();
  ValidationRecord r;
  const int64_t n = std::min<int64_t>(o.val_max_pairs, pairs.size());
  const int64_t s = pairs.crop_size;
  if (n == 0) return r;
  const int64_t chunk = 8;
  for (int64_t start = 0; start < n; start += chunk) {
    const int64_t m = std::min(chunk, n - start);
    auto u8 = torch::empty({2 * m, 1, s, s}, torch::kUInt8);
    std::vector<const Homography*> h_a2b;
    for (int64_t i = 0; i < m; ++i) {
      std::memcpy(u8[i].data_ptr(), pairs.Src(start + i).data, s * s);
      std::memcpy(u8[m + i].data_ptr(), pairs.Dst(start + i).data, s * s);
      h_a2b.push_back(&pairs.src_to_dst[start + i]);
    }
    auto x = (u8.to(torch::kFloat32) / 255.0).to(device);
    if (o.channels_last) x = x.contiguous(torch::MemoryFormat::ChannelsLast);
    auto score = model->detector->forward(x).to(torch::kCPU).contiguous();
    Tensor desc;
    if (with_descriptors) desc = model->descriptor->forward(x).to(torch::kCPU).contiguous();
    auto hab = HomographyTensor(h_a2b);
    for (int64_t i = 0; i < m; ++i) {
      auto [pa, sa] = Detect(score.slice(0, i, i + 1), o.val_nms_size, o.val_border, o.val_num_keypoints);
      auto [pb, sb] = Detect(score.slice(0, m + i, m + i + 1), o.val_nms_size, o.val_border,
                             o.val_num_keypoints);
      r.keypoints += 0.5 * (pa.size(0) + pb.size(0));
      if (pa.size(0) == 0 || pb.size(0) == 0) continue;
      auto h = hab[i];
      auto h_inv = torch::inverse(h.to(torch::kFloat64)).to(torch::kFloat32);
      // Repeatability: one-to-one (mutually nearest) keypoint pairs within 3 px among the
      // keypoints that land inside the other crop.
      auto ca = torch::nonzero(Inside(pa, h, s)).view(-1);
      auto cb = torch::nonzero(Inside(pb, h_inv, s)).view(-1);
      if (ca.size(0) > 0 && cb.size(0) > 0) {
        auto dist = ProjectedDistances(pa.index_select(0, ca), h, pb.index_select(0, cb));
        auto [d12, j12] = dist.min(1);
        auto j21 = dist.argmin(0);
        auto one_to_one = j21.index_select(0, j12) == torch::arange(ca.size(0));
        const double repeated = (one_to_one & (d12 <= 3.0)).sum().item<double>();
        r.repeatability += repeated / std::min(ca.size(0), cb.size(0));
      }
      if (!with_descriptors) continue;
      // Mutual nearest neighbours on descriptors.
      auto da = nets::SampleDescriptors(desc.slice(0, i, i + 1), pa.unsqueeze(0)).squeeze(0);
      auto db = nets::SampleDescriptors(desc.slice(0, m + i, m + i + 1), pb.unsqueeze(0)).squeeze(0);
      auto sim = torch::matmul(da, db.t());
      auto nn12 = sim.argmax(1), nn21 = sim.argmax(0);
      auto mutual = nn21.index_select(0, nn12) == torch::arange(pa.size(0));
      auto idx1 = torch::nonzero(mutual).view(-1);
      const int64_t matches = idx1.size(0);
      r.matches += matches;
      if (matches > 0) {
        auto proj = WarpPoints(pa.index_select(0, idx1).unsqueeze(0), h.unsqueeze(0)).squeeze(0);
        auto err = (proj - pb.index_select(0, nn12.index_select(0, idx1))).norm(2, 1);
        r.mma1 += (err <= 1.0).sum().item<double>() / matches;
        r.mma3 += (err <= 3.0).sum().item<double>() / matches;
        r.mma5 += (err <= 5.0).sum().item<double>() / matches;
      }
    }
  }
  r.mma1 /= n;
  r.mma3 /= n;
  r.mma5 /= n;
  r.repeatability /= n;
  r.matches /= n;
  r.keypoints /= n;
  return r;
}

double MetricOf(const ValidationRecord& r, const std::string& metric) {
  if (metric == "mma5") return r.mma5;
  if (metric == "repeatability") return r.repeatability;
  return r.mma3;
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

// ---------------------------------------------------------------------------
// Trainer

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
  Tensor u8_a, u8_b;          // reused batch buffers
  std::string ckpt_dir;
  bool bf16_ = false;  // train.precision, resolved

  struct Batch {
    Tensor a, b, h_b2a, h_a2b;
  };

  explicit Impl(const TrainerOptions& options) : o(options) {}

  void Setup() {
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

  Batch NextBatch() {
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

  // A network's forward pass in train.precision; the result is float either way (the
  // losses run in float).
  template <typename Net>
  Tensor Forward(Net& net, const Tensor& x) {
    CpuAutocast autocast(bf16_);
    return net->forward(x).to(torch::kFloat32);
  }

  Tensor Both(const Batch& bt) {
    auto x = torch::cat({bt.a, bt.b}, 0);
    return o.channels_last ? x.contiguous(torch::MemoryFormat::ChannelsLast) : x;
  }

  void ClipAndStep(torch::optim::Adam& opt, torch::nn::Module& net) {
    if (o.clip_grad_norm > 0) torch::nn::utils::clip_grad_norm_(net.parameters(), o.clip_grad_norm);
    opt.step();
  }

  // L_R&D = w_msip L_M-SIP + beta L_MS-Trip; returns (msip, mstrip, total) values.
  Tensor DetectorLoss(const Tensor& sa, const Tensor& sb, const Tensor& da, const Tensor& db,
                      const Batch& bt, StepRecord* rec) {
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

  Tensor DescLoss(const Tensor& da, const Tensor& db, const Tensor& sa, const Batch& bt,
                  StepRecord* rec) {
    RECORD_USER_SCOPE("hddnet::step.loss_hardnet");
    const int64_t s = o.data.crop_size;
    auto l = o.hardnet_weight * DescriptorLoss(da, db, sa.detach(), bt.h_a2b, s, s, o.hardnet);
    rec->descriptor = l.item<double>();
    return l;
  }

  void SplitBatch(const Tensor& x, Tensor* a, Tensor* b) {
    const int64_t n = o.batch_size;
    *a = x.slice(0, 0, n);
    *b = x.slice(0, n, 2 * n);
  }

  StepRecord TrainStep() {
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

  void SetLearningRates() {
    if (o.lr_decay_steps <= 0 || o.lr_decay >= 1.0) return;
    const double f = std::pow(o.lr_decay, static_cast<double>(step / o.lr_decay_steps));
    auto set = [](torch::optim::Adam* opt, double lr) {
      if (!opt) return;
      for (auto& g : opt->param_groups()) static_cast<torch::optim::AdamOptions&>(g.options()).lr(lr);
    };
    set(det_opt.get(), o.lr_detector * f);
    set(desc_opt.get(), o.lr_descriptor * f);
  }

  int ImagesPerStep() const {
    const int per_batch = 2 * o.batch_size;
    if (o.schedule == "joint") return per_batch;
    return per_batch * ((o.TrainsDetector() ? 1 : 0) + (o.TrainsDescriptor() ? 1 : 0));
  }

  std::map<std::string, std::string> Metadata(double seconds) const {
    std::map<std::string, std::string> m;
    m["training_steps"] = std::to_string(step);
    m["training_data"] = !o.training_data.empty()
                             ? o.training_data
                             : Msg("synthetic pairs from '", fs::path(o.data_dir).filename().string(),
                                   "' (", data.train.size(), " training pairs)");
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

  std::string CheckpointPath(int64_t s) const {
    std::ostringstream os;
    os << "ckpt-" << std::setw(8) << std::setfill('0') << s << ".pt";
    return (fs::path(ckpt_dir) / os.str()).string();
  }

  void SaveCheckpoint(double elapsed) {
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

  void LoadCheckpoint() {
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
  std::string PairsKey() const { return HashString(o.data.ToText()); }

  void Plot() {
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

  void WriteProfile(const OpProfile& p, int64_t last_step) const {
    const std::string path = (fs::path(o.output_dir) / "profile.md").string();
    WriteFileAtomic(path, Msg("# Training step profile\n\nhddnet_train, steps ",
                              last_step - p.repetitions + 1, "-", last_step, ", schedule ",
                              o.schedule, ", batch ", o.batch_size, " pairs, crop ",
                              o.data.crop_size, ", ", o.num_threads, " thread(s), ", o.device,
                              ". The `hddnet::step.*` rows are the step's phases (their total ",
                              "includes the operators inside).\n\n", p.ToMarkdown()));
    std::cout << "Profile of " << p.repetitions << " steps written to " << path << std::endl;
  }

  ValidationRecord RunValidation(TrainingSummary* summary, double elapsed) {
    ValidationRecord r = Validate(model, data.validation, o, device, o.SelectedMetric() != "repeatability");
    r.step = step;
    const std::string metric = o.SelectedMetric();
    const double value = MetricOf(r, metric);
    const bool improved = value > best;
    std::cout << "  validation @ " << step << ": MMA@1/3/5 " << Fixed(r.mma1, 3) << " / "
              << Fixed(r.mma3, 3) << " / " << Fixed(r.mma5, 3) << ", repeatability "
              << Fixed(r.repeatability, 3) << ", " << Fixed(r.matches, 1) << " matches of "
              << Fixed(r.keypoints, 1) << " keypoints" << (improved && step > 0 ? "  (best " + metric + ")" : "")
              << std::endl;
    AppendLine((fs::path(o.output_dir) / "validation.csv").string(),
               "step,mma1,mma3,mma5,repeatability,matches,keypoints",
               Msg(step, ",", r.mma1, ",", r.mma3, ",", r.mma5, ",", r.repeatability, ",", r.matches,
                   ",", r.keypoints));
    if (improved && step > 0) {
      best = value;
      best_step = step;
      const std::string path = (fs::path(o.output_dir) / "best.hddnet").string();
      auto md = Metadata(elapsed);
      md["validation_" + metric] = Fixed(value, 4);
      md["validation_step"] = std::to_string(step);
      nets::SaveModelFile(path, model, md);
      summary->best_model_path = path;
    }
    summary->validations.push_back(r);
    return r;
  }

  TrainingSummary Run(bool resume) {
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
};

Trainer::Trainer(const TrainerOptions& options) : impl_(std::make_unique<Impl>(options)) {}
Trainer::~Trainer() = default;
TrainingSummary Trainer::Run(bool resume) { return impl_->Run(resume); }

std::string TrainUsage() {
  return "Usage: hddnet_train --config FILE.toml --data_dir DIR --output_dir DIR [--resume 1]\n"
         "                    [--print_config 1] [--section.key=value ...]\n"
         "Trains HDD-Net (detector and/or descriptor) on synthetic pairs made from a folder of\n"
         "natural images; every config key can be overridden, e.g. --train.max_steps=2000.\n";
}

TrainCommandLine ParseTrainCommandLine(const std::vector<std::string>& args) {
  TrainCommandLine cl;
  std::vector<std::string> overrides;
  std::string data_dir, output_dir;
  for (size_t i = 0; i < args.size(); ++i) {
    std::string arg = args[i], value;
    if (arg == "-h" || arg == "--help") {
      cl.help = true;
      continue;
    }
    HDDNET_CHECK(arg.rfind("--", 0) == 0, "unexpected argument '", arg, "'\n", TrainUsage());
    const size_t eq = arg.find('=');
    std::string name = arg.substr(2, eq == std::string::npos ? std::string::npos : eq - 2);
    const bool simple = name == "config" || name == "data_dir" || name == "output_dir" ||
                        name == "resume" || name == "print_config";
    if (!simple) {
      HDDNET_CHECK(name.find('.') != std::string::npos && eq != std::string::npos,
                   "unknown option '", arg, "' (config keys are given as --section.key=value)\n",
                   TrainUsage());
      overrides.push_back(arg);
      continue;
    }
    if (eq != std::string::npos) {
      value = arg.substr(eq + 1);
    } else {
      HDDNET_CHECK(i + 1 < args.size(), "option --", name, " needs a value");
      value = args[++i];
    }
    auto flag = [&](const std::string& v) {
      HDDNET_CHECK(v == "0" || v == "1" || v == "true" || v == "false", "--", name,
                   " takes 0 or 1, got '", v, "'");
      return v == "1" || v == "true";
    };
    if (name == "config") cl.config_path = value;
    if (name == "data_dir") data_dir = value;
    if (name == "output_dir") output_dir = value;
    if (name == "resume") cl.resume = flag(value);
    if (name == "print_config") cl.print_config = flag(value);
  }
  if (cl.help) return cl;
  Config config = cl.config_path.empty() ? Config() : Config::FromFile(cl.config_path);
  if (!data_dir.empty()) config.Set("data.data_dir", "\"" + data_dir + "\"");
  if (!output_dir.empty()) config.Set("output.output_dir", "\"" + output_dir + "\"");
  config.ApplyOverrides(overrides);
  cl.options = TrainerOptions::FromConfig(config);
  return cl;
}

ValidationRecord ValidateModelFile(const std::string& model_path, const PairSet& pairs,
                                   const TrainerOptions& options) {
  nets::HDDNet model = nets::LoadModelFile(model_path);
  torch::set_num_threads(options.num_threads);
  return Validate(model, pairs, options, torch::Device(torch::kCPU), /*with_descriptors=*/true);
}

}  // namespace hddnet::training
