#include "training/losses.h"

#include <algorithm>

#include "nets/descriptor.h"
#include "util/error.h"

namespace hddnet::training {
namespace F = torch::nn::functional;
using torch::Tensor;

namespace {

// Homogeneous pixel coordinates (x, y, 1) of an h x w grid, row-major: (h*w) x 3.
Tensor PixelGrid(int64_t h, int64_t w, const torch::TensorOptions& opt) {
  auto ys = torch::arange(h, opt).view({h, 1}).expand({h, w});
  auto xs = torch::arange(w, opt).view({1, w}).expand({h, w});
  return torch::stack({xs.reshape(-1), ys.reshape(-1), torch::ones({h * w}, opt)}, 1);
}

// B x P x 3 homogeneous points -> B x P x 2 Euclidean, guarding against w ~ 0.
Tensor Dehomogenize(const Tensor& q) {
  auto z = q.select(2, 2);
  z = torch::where(z.abs() < 1e-8, torch::full_like(z, 1e-8), z);
  return torch::stack({q.select(2, 0) / z, q.select(2, 1) / z}, 2);
}

Tensor WarpMapImpl(const Tensor& map, const Tensor& H, int64_t oh, int64_t ow, bool border) {
  HDDNET_CHECK(map.dim() == 4 && H.dim() == 3 && H.size(0) == map.size(0) && H.size(1) == 3 &&
                   H.size(2) == 3,
               "WarpMap: map must be B x C x H x W and H B x 3 x 3");
  const int64_t b = map.size(0), ih = map.size(2), iw = map.size(3);
  auto g = PixelGrid(oh, ow, map.options()).unsqueeze(0);  // 1 x P x 3
  auto q = Dehomogenize(torch::matmul(g, H.to(map.dtype()).transpose(1, 2)));  // B x P x 2
  auto gx = q.select(2, 0) * (2.0 / std::max<int64_t>(iw - 1, 1)) - 1.0;
  auto gy = q.select(2, 1) * (2.0 / std::max<int64_t>(ih - 1, 1)) - 1.0;
  auto grid = torch::stack({gx, gy}, 2).view({b, oh, ow, 2});
  auto options = F::GridSampleFuncOptions().mode(torch::kBilinear).align_corners(true);
  if (border) {
    options.padding_mode(torch::kBorder);
  } else {
    options.padding_mode(torch::kZeros);
  }
  return F::grid_sample(map, grid, options);
}

// Map B x 1 x H x W -> windows B x L x (N*N), rows of windows row-major.
Tensor ToWindows(const Tensor& map, int n) {
  const int64_t b = map.size(0), h = map.size(2), w = map.size(3);
  return map.reshape({b, h / n, n, w / n, n}).permute({0, 1, 3, 2, 4}).reshape({b, (h / n) * (w / n), n * n});
}

// Top-left corner (x0, y0) of every window: L x 2.
Tensor WindowOrigins(int64_t h, int64_t w, int n, const torch::TensorOptions& opt) {
  const int64_t hn = h / n, wn = w / n;
  auto ys = torch::arange(hn, opt).view({hn, 1}).expand({hn, wn}).reshape(-1) * n;
  auto xs = torch::arange(wn, opt).view({1, wn}).expand({hn, wn}).reshape(-1) * n;
  return torch::stack({xs, ys}, 1);
}

// Local (x, y) of every position within a window: (N*N) x 2.
Tensor WindowOffsets(int n, const torch::TensorOptions& opt) {
  auto k = torch::arange(n * n, opt);
  return torch::stack({torch::remainder(k, n), torch::floor(k / n)}, 1);
}

Tensor Crop(const Tensor& x, int64_t h, int64_t w) {
  return x.slice(2, 0, h).slice(3, 0, w);
}

void CheckWindows(const std::vector<int>& windows, const std::vector<double>& lambdas,
                  const std::string& what, int multiple_of) {
  HDDNET_CHECK(!windows.empty(), what, ".windows must not be empty");
  HDDNET_CHECK(windows.size() == lambdas.size(), what, ".windows and ", what,
               ".lambdas must have the same length (", windows.size(), " vs ", lambdas.size(), ")");
  for (int w : windows)
    HDDNET_CHECK(w >= multiple_of && w % multiple_of == 0, what, ".windows: ", w,
                 " is not a positive multiple of ", multiple_of);
  for (double l : lambdas) HDDNET_CHECK(l >= 0, what, ".lambdas must be >= 0");
}

}  // namespace

// ---------------------------------------------------------------------------

Tensor WarpMap(const Tensor& map, const Tensor& H_out_to_in, int64_t out_h, int64_t out_w) {
  return WarpMapImpl(map, H_out_to_in, out_h, out_w, false);
}

Tensor WarpPoints(const Tensor& points, const Tensor& H) {
  auto ones = torch::ones({points.size(0), points.size(1), 1}, points.options());
  auto q = torch::matmul(torch::cat({points, ones}, 2), H.to(points.dtype()).transpose(1, 2));
  return Dehomogenize(q);
}

Tensor BorderMask(int64_t batch, int64_t height, int64_t width, int64_t border,
                  const torch::TensorOptions& options) {
  auto m = torch::zeros({batch, 1, height, width}, options);
  if (height > 2 * border && width > 2 * border) {
    m.slice(2, border, height - border).slice(3, border, width - border).fill_(1.0);
  }
  return m;
}

WindowProposals IndexProposal(const Tensor& score, int n) {
  HDDNET_CHECK(score.dim() == 4 && score.size(1) == 1 && score.size(2) % n == 0 &&
                   score.size(3) % n == 0,
               "IndexProposal: score must be B x 1 x H x W with H, W multiples of ", n);
  const auto opt = score.options();
  auto sw = ToWindows(score, n);                          // B x L x NN
  auto m = std::get<0>(sw.detach().max(2, true));        // B x L x 1
  auto e = torch::exp(sw / (m + 1e-6)) - (1.0 - 1e-6);   // Key.Net's IP weights
  auto den = e.sum(2) + 1e-6;                             // B x L
  auto off = WindowOffsets(n, opt);                       // NN x 2
  auto local = torch::matmul(e, off) / den.unsqueeze(2);  // B x L x 2
  WindowProposals p;
  p.coords = local + WindowOrigins(score.size(2), score.size(3), n, opt).unsqueeze(0);
  p.soft_scores = ((e * sw).sum(2) / den).detach();
  return p;
}

std::pair<Tensor, Tensor> WindowArgmax(const Tensor& map, int n) {
  torch::NoGradGuard no_grad;
  auto sw = ToWindows(map.detach(), n);
  auto [val, idx] = sw.max(2);
  auto idxf = idx.to(map.scalar_type());
  auto local = torch::stack({torch::remainder(idxf, n), torch::floor(idxf / n)}, 2);
  auto coords = local + WindowOrigins(map.size(2), map.size(3), n, map.options()).unsqueeze(0);
  return {coords, val};
}

// ---------------------------------------------------------------------------
// M-SIP

MsipOptions MsipOptions::KeyNet() {
  MsipOptions o;
  o.windows = {8, 16, 24, 32, 40};
  o.lambdas = {256, 64, 16, 4, 1};
  return o;
}

void MsipOptions::Check() const {
  CheckWindows(windows, lambdas, "loss.msip", 1);
  HDDNET_CHECK(border >= 0, "loss.border must be >= 0");
}

namespace {

// What every window size of M-SIP shares: the border mask, the visibility masks and the
// other image's map warped into each frame (targets, without gradient; Key.Net).
struct MsipWarps {
  Tensor vis_src, vis_dst, src_in_dst, dst_in_src;
};

MsipWarps ComputeMsipWarps(const Tensor& score_src, const Tensor& score_dst,
                           const Tensor& H_dst_to_src, const Tensor& H_src_to_dst, int border) {
  torch::NoGradGuard no_grad;
  const int64_t b = score_src.size(0), h = score_src.size(2), w = score_src.size(3);
  auto mask = BorderMask(b, h, w, border, score_src.options().requires_grad(false));
  MsipWarps m;
  m.vis_src = WarpMap(mask, H_src_to_dst, h, w) * mask;  // src pixels visible in dst
  m.vis_dst = WarpMap(mask, H_dst_to_src, h, w) * mask;
  m.src_in_dst = WarpMap(score_src.detach() * mask, H_dst_to_src, h, w) * m.vis_dst;
  m.dst_in_src = WarpMap(score_dst.detach() * mask, H_src_to_dst, h, w) * m.vis_src;
  return m;
}

Tensor MsipWindow(const Tensor& score_src, const Tensor& score_dst, const MsipWarps& m, int n,
                  const MsipOptions& o) {
  const int64_t h = score_src.size(2), w = score_src.size(3);
  const int64_t hc = h - h % n, wc = w - w % n;
  auto one_side = [&](const Tensor& score, const Tensor& vis, const Tensor& target) {
    auto s = Crop(score * vis, hc, wc);
    auto prop = IndexProposal(s, n);
    auto [label, label_max] = WindowArgmax(Crop(target, hc, wc), n);
    auto v = ToWindows(Crop(vis, hc, wc), n).amax(2);  // window visibility, B x L
    auto alpha = o.weight_coordinates ? 100.0 * v * torch::softmax(prop.soft_scores, 1) : v;
    // Windows whose target is all zero carry no label (Key.Net drew a random one).
    alpha = alpha * (label_max > 0).to(alpha.scalar_type());
    auto d = ((prop.coords - label) / static_cast<double>(n)).pow(2).sum(2);
    return (1000.0 * alpha.detach() * d).mean();
  };
  return 0.5 * (one_side(score_src, m.vis_src, m.dst_in_src) +
                one_side(score_dst, m.vis_dst, m.src_in_dst));
}

}  // namespace

Tensor MsipLossSingle(const Tensor& score_src, const Tensor& score_dst, const Tensor& H_dst_to_src,
                      const Tensor& H_src_to_dst, int n, const MsipOptions& o) {
  const MsipWarps m = ComputeMsipWarps(score_src, score_dst, H_dst_to_src, H_src_to_dst, o.border);
  return MsipWindow(score_src, score_dst, m, n, o);
}

Tensor MsipLoss(const Tensor& score_src, const Tensor& score_dst, const Tensor& H_dst_to_src,
                const Tensor& H_src_to_dst, const MsipOptions& o) {
  o.Check();
  const MsipWarps m = ComputeMsipWarps(score_src, score_dst, H_dst_to_src, H_src_to_dst, o.border);
  Tensor total = torch::zeros({}, score_src.options());
  const int64_t side = std::min(score_src.size(2), score_src.size(3));
  for (size_t i = 0; i < o.windows.size(); ++i) {
    if (o.windows[i] > side || o.lambdas[i] == 0) continue;
    total = total + o.lambdas[i] * MsipWindow(score_src, score_dst, m, o.windows[i], o);
  }
  return total;
}

// ---------------------------------------------------------------------------
// MS-Trip

void MsTripOptions::Check() const {
  CheckWindows(windows, lambdas, "loss.mstrip", 4);
  HDDNET_CHECK(margin > 0, "loss.mstrip_margin must be > 0");
  HDDNET_CHECK(temperature > 0, "loss.mstrip_temperature must be > 0");
  HDDNET_CHECK(neighbour_radius >= 0, "loss.mstrip_neighbour_radius must be >= 0");
  HDDNET_CHECK(min_visible > 0 && min_visible <= 1, "loss.mstrip_min_visible must be in (0, 1]");
  HDDNET_CHECK(border >= 0, "loss.border must be >= 0");
}

namespace {

// Soft descriptors from window-form weights B x L x (N*N).
Tensor SoftDescriptorsFromWindows(const Tensor& p, const Tensor& desc, int64_t h, int64_t w, int n) {
  HDDNET_CHECK(n % 4 == 0, "soft descriptors need windows that are multiples of 4, got ", n);
  HDDNET_CHECK(desc.size(2) * 4 == h && desc.size(3) * 4 == w,
               "soft descriptors: descriptor map ", desc.size(2), "x", desc.size(3),
               " is not 1/4 of the ", h, "x", w, " score map");
  const int64_t b = p.size(0), hn = h / n, wn = w / n, k = n / 4 + 1;
  const auto opt = p.options();
  // Pixel u of a window (origin x0, a multiple of 4) is interpolated from cells
  // x0/4 + j, j = 0..N/4, with weight max(0, 1 - |u - 4j| / 4): q = T p T^T per window.
  auto u = torch::arange(n, opt).view({1, n});
  auto j = torch::arange(k, opt).view({k, 1}) * 4.0;
  auto t = torch::clamp(1.0 - (u - j).abs() / 4.0, 0.0);  // k x N
  // q = T p T^T for all windows as one product with kron(T, T)^T (NN x kk): a batched
  // matmul over the B x L windows runs as one small GEMM per window on this LibTorch.
  const int64_t d = desc.size(1), l = hn * wn;
  auto q = torch::matmul(p.reshape({b * l, n * n}), torch::kron(t, t).t()).view({b, l, k * k});
  // Descriptor cells of every window: unfold of the map padded by one cell (clamping).
  auto dp = F::pad(desc, F::PadFuncOptions({0, 1, 0, 1}).mode(torch::kReplicate));
  auto cells = F::unfold(dp, F::UnfoldFuncOptions({k, k}).stride({n / 4, n / 4}));  // B x D*k*k x L
  HDDNET_CHECK(cells.size(2) == l, "soft descriptors: window count mismatch");
  cells = cells.view({b, d, k * k, l});
  // sum over the k x k cells, as a broadcast product (einsum would batch over B x L too).
  return (cells * q.permute({0, 2, 1}).unsqueeze(1)).sum(2).permute({0, 2, 1});  // B x L x D
}

Tensor Normalize(const Tensor& x, int64_t dim) {
  return F::normalize(x, F::NormalizeFuncOptions().p(2).dim(dim).eps(1e-12));
}

Tensor MsTripSingle(const Tensor& score_a, const Tensor& score_b_in_a, const Tensor& desc_a,
                    const Tensor& desc_b_in_a, const Tensor& vis, int n, const MsTripOptions& o) {
  const int64_t b = score_a.size(0), h = score_a.size(2), w = score_a.size(3);
  const int64_t hc = h - h % n, wc = w - w % n;
  const auto opt = score_a.options();
  auto v = ToWindows(Crop(vis, hc, wc), n);             // B x L x NN, 0/1
  auto take = (v.mean(2) >= o.min_visible);             // B x L, windows taking part
  auto softmax = [&](const Tensor& s) {
    auto logits = ToWindows(Crop(s, hc, wc), n) / o.temperature;
    logits = torch::where(v > 0, logits, torch::full_like(logits, -1e4));
    return torch::softmax(logits, 2);
  };
  auto pa = softmax(score_a), pb = softmax(score_b_in_a);
  // Soft scores (eq. 5), detached: they weight windows, they are not minimised.
  auto ra = (pa * ToWindows(Crop(score_a, hc, wc), n)).sum(2).detach();
  auto rb = (pb * ToWindows(Crop(score_b_in_a, hc, wc), n)).sum(2).detach();
  // Normalised by its mean over the image's windows: the weighting stays relative, so the
  // term does not grow with the (free) scale of the score map.
  auto weight = 0.5 * (ra + rb) * take.to(ra.scalar_type());
  weight = weight / (weight.sum(1, true) / torch::clamp(take.sum(1, true), 1).to(weight.scalar_type()) + 1e-12);
  auto da = Normalize(SoftDescriptorsFromWindows(pa, Crop(desc_a, hc / 4, wc / 4), hc, wc, n), 2);
  auto db = Normalize(SoftDescriptorsFromWindows(pb, Crop(desc_b_in_a, hc / 4, wc / 4), hc, wc, n), 2);
  auto dist = torch::sqrt(torch::clamp(2.0 - 2.0 * torch::matmul(da, db.transpose(1, 2)), 1e-6));
  auto pos = dist.diagonal(0, 1, 2);  // B x L
  // Negatives: windows farther than neighbour_radius (Chebyshev, in windows) that take part.
  auto org = WindowOrigins(hc, wc, n, opt) / static_cast<double>(n);  // L x 2
  auto cheb = std::get<0>((org.unsqueeze(1) - org.unsqueeze(0)).abs().max(2));  // L x L
  auto near = (cheb <= o.neighbour_radius).unsqueeze(0);                         // 1 x L x L
  auto not_neg = near | (~take).unsqueeze(1);  // [i][j]: j cannot be a negative of i
  auto neg = std::get<0>((dist + 10.0 * not_neg.to(dist.scalar_type())).min(2));
  if (o.anchor_swap) {
    auto neg_swap = std::get<0>((dist.transpose(1, 2) + 10.0 * not_neg.to(dist.scalar_type())).min(2));
    neg = torch::min(neg, neg_swap);
  }
  auto loss = torch::relu(o.margin + pos - neg);
  (void)b;
  return (weight * loss).sum(1).mean();  // sum over windows (eq. 7), mean over the batch
}

}  // namespace

Tensor SoftDescriptors(const Tensor& weights, const Tensor& desc_map, int window) {
  return SoftDescriptorsFromWindows(ToWindows(weights, window), desc_map, weights.size(2),
                                    weights.size(3), window);
}

Tensor MsTripLoss(const Tensor& score_a, const Tensor& score_b, const Tensor& desc_a,
                  const Tensor& desc_b, const Tensor& H_b_to_a, const Tensor& H_a_to_b,
                  const MsTripOptions& o) {
  o.Check();
  const int64_t b = score_a.size(0), h = score_a.size(2), w = score_a.size(3);
  HDDNET_CHECK(h % 4 == 0 && w % 4 == 0, "MsTripLoss: image size must be a multiple of 4");
  (void)H_b_to_a;
  // B's maps in A's frame: the score map keeps its gradient, the descriptor is frozen.
  auto score_b_in_a = WarpMap(score_b, H_a_to_b, h, w);
  Tensor desc_na, desc_nb_in_a, vis;
  {
    torch::NoGradGuard no_grad;
    const auto opt = score_a.options().requires_grad(false);
    auto mask = BorderMask(b, h, w, o.border, opt);
    vis = (WarpMap(mask, H_a_to_b, h, w) * mask > 0.5).to(score_a.scalar_type());
    desc_na = Normalize(desc_a.detach(), 1);
    // Cell c of A sits on pixel 4c: H in cell units is S^-1 H S, S = diag(4, 4, 1).
    auto s = torch::diag(torch::tensor({4.0f, 4.0f, 1.0f}, opt)).unsqueeze(0);
    auto s_inv = torch::diag(torch::tensor({0.25f, 0.25f, 1.0f}, opt)).unsqueeze(0);
    auto h_cells = torch::matmul(s_inv, torch::matmul(H_a_to_b.to(opt.dtype()), s));
    desc_nb_in_a = Normalize(WarpMapImpl(Normalize(desc_b.detach(), 1), h_cells, h / 4, w / 4, true), 1);
  }
  Tensor total = torch::zeros({}, score_a.options());
  for (size_t i = 0; i < o.windows.size(); ++i) {
    if (o.windows[i] > std::min(h, w) || o.lambdas[i] == 0) continue;
    total = total + o.lambdas[i] * MsTripSingle(score_a, score_b_in_a, desc_na, desc_nb_in_a, vis,
                                                o.windows[i], o);
  }
  return total;
}

// ---------------------------------------------------------------------------
// HardNet

Tensor HardNetLoss(const Tensor& anchors, const Tensor& positives, const Tensor& allowed,
                   const Tensor& allowed_swap, double margin, bool anchor_swap) {
  HDDNET_CHECK(anchors.dim() == 2 && anchors.sizes() == positives.sizes(),
               "HardNetLoss: anchors and positives must both be N x D");
  const int64_t n = anchors.size(0);
  HDDNET_CHECK(allowed.sizes() == torch::IntArrayRef({n, n}) &&
                   allowed_swap.sizes() == torch::IntArrayRef({n, n}),
               "HardNetLoss: masks must be N x N");
  // HardNet's distance: sqrt(|a|^2 + |p|^2 - 2 a.p + 1e-6), unit vectors.
  auto dist = torch::sqrt(torch::clamp(2.0 - 2.0 * torch::matmul(anchors, positives.t()), 0.0) + 1e-6);
  auto pos = dist.diagonal();
  auto eye = torch::eye(n, torch::TensorOptions().dtype(torch::kBool).device(anchors.device()));
  auto excl = ~allowed.to(torch::kBool) | eye | (dist < 0.008);
  auto neg = std::get<0>((dist + 10.0 * excl.to(dist.scalar_type())).min(1));
  auto has_neg = (~excl).any(1);
  if (anchor_swap) {
    auto dt = dist.t();  // dt[i][j] = d(a_j, p_i)
    auto excl_s = ~allowed_swap.to(torch::kBool) | eye | (dt < 0.008);
    neg = torch::min(neg, std::get<0>((dt + 10.0 * excl_s.to(dt.scalar_type())).min(1)));
    has_neg = has_neg | (~excl_s).any(1);
  }
  auto loss = torch::relu(margin + pos - neg);
  auto keep = has_neg.to(loss.scalar_type());
  return (loss * keep).sum() / torch::clamp(keep.sum(), 1.0);
}

Tensor TopKDetections(const Tensor& score, const Tensor& H_a_to_b, int64_t other_h, int64_t other_w,
                      const DetectionOptions& o) {
  torch::NoGradGuard no_grad;
  HDDNET_CHECK(o.nms_size % 2 == 1 && o.top_k >= 1, "detection: nms_size must be odd, top_k >= 1");
  auto s = score.detach().contiguous();
  const int64_t b = s.size(0), h = s.size(2), w = s.size(3);
  const auto opt = s.options();
  auto mx = F::max_pool2d(s, F::MaxPool2dFuncOptions(o.nms_size).stride(1).padding(o.nms_size / 2));
  auto is_max = (s == mx) & (s > 0);
  auto inside = BorderMask(b, h, w, o.border, opt) > 0;
  // Correspondence inside the other image's border.
  auto g = PixelGrid(h, w, opt).unsqueeze(0);
  auto q = Dehomogenize(torch::matmul(g, H_a_to_b.to(opt.dtype()).transpose(1, 2)));  // B x P x 2
  auto qx = q.select(2, 0), qy = q.select(2, 1);
  auto vis = (qx >= o.border) & (qx <= other_w - 1 - o.border) & (qy >= o.border) &
             (qy <= other_h - 1 - o.border);
  auto valid = inside.view({b, h * w}) & vis;
  auto maxima = is_max.view({b, h * w}) & valid;
  // Maxima first (by score), then random valid points to fill up, never invalid ones.
  auto flat = s.view({b, h * w});
  auto priority = torch::where(maxima, flat + 2.0,
                               torch::where(valid, torch::rand({b, h * w}, opt),
                                            torch::full({b, h * w}, -1.0, opt)));
  const int64_t k = std::min<int64_t>(o.top_k, h * w);
  auto idx = std::get<1>(priority.topk(k, 1));
  auto idxf = idx.to(opt.dtype());
  return torch::stack({torch::remainder(idxf, w), torch::floor(idxf / w)}, 2);
}

void HardNetOptions::Check() const {
  HDDNET_CHECK(detection.top_k >= 1, "loss.hardnet_top_k must be >= 1");
  HDDNET_CHECK(detection.nms_size >= 1 && detection.nms_size % 2 == 1,
               "loss.hardnet_nms_size must be odd");
  HDDNET_CHECK(detection.border >= 0, "loss.border must be >= 0");
  HDDNET_CHECK(margin > 0, "loss.hardnet_margin must be > 0");
  HDDNET_CHECK(negative_radius >= 0, "loss.hardnet_negative_radius must be >= 0");
}

Tensor DescriptorLoss(const Tensor& desc_a, const Tensor& desc_b, const Tensor& score_a,
                      const Tensor& H_a_to_b, int64_t image_h, int64_t image_w,
                      const HardNetOptions& o) {
  o.Check();
  Tensor pts_a, pts_b, allowed, allowed_swap;
  {
    torch::NoGradGuard no_grad;
    pts_a = TopKDetections(score_a, H_a_to_b, image_h, image_w, o.detection);
    pts_b = WarpPoints(pts_a, H_a_to_b);
    const int64_t b = pts_a.size(0), k = pts_a.size(1);
    auto id = torch::arange(b, torch::TensorOptions().dtype(torch::kLong).device(pts_a.device()))
                  .repeat_interleave(k);
    auto same = id.unsqueeze(1) == id.unsqueeze(0);
    auto fa = pts_a.reshape({b * k, 2}), fb = pts_b.reshape({b * k, 2});
    // Anchor i vs positive j: j is too close to i's true correspondence (in B).
    allowed = ~(same & (torch::cdist(fb, fb) < o.negative_radius));
    // Positive i vs anchor j (swap): anchor j is too close to anchor i (in A).
    allowed_swap = ~(same & (torch::cdist(fa, fa) < o.negative_radius));
  }
  auto anchors = nets::SampleDescriptors(desc_a, pts_a);
  auto positives = nets::SampleDescriptors(desc_b, pts_b);
  const int64_t d = anchors.size(2);
  return HardNetLoss(anchors.reshape({-1, d}), positives.reshape({-1, d}), allowed, allowed_swap,
                     o.margin, o.anchor_swap);
}

}  // namespace hddnet::training
