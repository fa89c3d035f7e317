#include "training/trainer_impl.h"

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <iostream>

#include "nets/descriptor.h"
#include "nets/model_file.h"
#include "training/losses.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet::training {
namespace fs = std::filesystem;
using torch::Tensor;
using namespace trainer_internal;  // NOLINT: the helpers the trainer's files share

namespace F = torch::nn::functional;

namespace {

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

}  // namespace

namespace trainer_internal {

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

}  // namespace trainer_internal

ValidationRecord Trainer::Impl::RunValidation(TrainingSummary* summary, double elapsed) {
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

ValidationRecord ValidateModelFile(const std::string& model_path, const PairSet& pairs,
                                   const TrainerOptions& options) {
  nets::HDDNet model = nets::LoadModelFile(model_path);
  torch::set_num_threads(options.num_threads);
  return Validate(model, pairs, options, torch::Device(torch::kCPU), /*with_descriptors=*/true);
}

}  // namespace hddnet::training
