#include "training/losses.h"

#include <gtest/gtest.h>

#include <cmath>

#include "nets/descriptor.h"
#include "nets/hddnet.h"
#include "nets/layers.h"
#include "util/error.h"

namespace hddnet::training {
namespace {
namespace F = torch::nn::functional;
using torch::Tensor;

Tensor H3(std::initializer_list<double> v) {
  return torch::tensor(std::vector<double>(v), torch::kFloat32).view({1, 3, 3});
}

// Rotation by `deg` and scaling by `s` about the centre of an n x n image.
Tensor RotationAboutCentre(double deg, double s, int n) {
  const double c = (n - 1) / 2.0, a = deg * M_PI / 180.0;
  const double r00 = s * std::cos(a), r01 = -s * std::sin(a), r10 = s * std::sin(a), r11 = s * std::cos(a);
  return H3({r00, r01, c - r00 * c - r01 * c, r10, r11, c - r10 * c - r11 * c, 0, 0, 1});
}

Tensor Inverse(const Tensor& h) { return torch::inverse(h.to(torch::kFloat64)).to(torch::kFloat32); }

// Gaussian blobs at the given (x, y) positions.
Tensor BlobMap(int n, const std::vector<std::pair<double, double>>& pts, double sigma) {
  auto ys = torch::arange(n, torch::kFloat32).view({n, 1});
  auto xs = torch::arange(n, torch::kFloat32).view({1, n});
  auto m = torch::zeros({n, n});
  for (auto [x, y] : pts) {
    m = torch::maximum(m, torch::exp(-((xs - x).pow(2) + (ys - y).pow(2)) / (2 * sigma * sigma)));
  }
  return m.view({1, 1, n, n});
}

TEST(Losses, SoftArgmaxRecoversPlantedPeaks) {
  // One peak per 16 x 16 window at a known sub-pixel position.
  const int n = 64, win = 16;
  std::vector<std::pair<double, double>> pts;
  torch::manual_seed(3);
  auto off = torch::rand({16, 2}) * 8.0 + 4.0;  // well inside each window
  for (int wy = 0; wy < 4; ++wy)
    for (int wx = 0; wx < 4; ++wx) {
      pts.emplace_back(wx * win + off[wy * 4 + wx][0].item<double>(),
                       wy * win + off[wy * 4 + wx][1].item<double>());
    }
  auto score = BlobMap(n, pts, 1.0).requires_grad_(true);
  const WindowProposals p = IndexProposal(score, win);
  ASSERT_EQ(p.coords.sizes(), torch::IntArrayRef({1, 16, 2}));
  for (int l = 0; l < 16; ++l) {
    EXPECT_NEAR(p.coords[0][l][0].item<double>(), pts[l].first, 0.05) << "window " << l;
    EXPECT_NEAR(p.coords[0][l][1].item<double>(), pts[l].second, 0.05) << "window " << l;
  }
  // Hard argmax finds the nearest pixel.
  auto [am, val] = WindowArgmax(score, win);
  for (int l = 0; l < 16; ++l) {
    EXPECT_NEAR(am[0][l][0].item<double>(), std::round(pts[l].first), 0.51);
    EXPECT_GT(val[0][l].item<double>(), 0.5);
  }
  // The proposal is differentiable w.r.t. the score map.
  p.coords.sum().backward();
  ASSERT_TRUE(score.grad().defined());
  EXPECT_GT(score.grad().abs().sum().item<double>(), 0.0);
}

TEST(Losses, SoftArgmaxOfSinglePixelPeakIsExact) {
  auto score = torch::zeros({2, 1, 32, 32});
  score[0][0][5][3] = 2.0;    // window (0, 0) at x = 3, y = 5
  score[1][0][20][29] = 0.1;  // window (1, 1) at x = 29, y = 20
  const WindowProposals p = IndexProposal(score, 16);
  EXPECT_NEAR(p.coords[0][0][0].item<double>(), 3.0, 0.01);
  EXPECT_NEAR(p.coords[0][0][1].item<double>(), 5.0, 0.01);
  EXPECT_NEAR(p.coords[1][3][0].item<double>(), 29.0, 0.01);
  EXPECT_NEAR(p.coords[1][3][1].item<double>(), 20.0, 0.01);
}

TEST(Losses, WarpMapFollowsTheHomography) {
  // out(x) = map(H x): a translation by (+3, -2) moves content by (-3, +2).
  auto map = BlobMap(32, {{10.0, 12.0}}, 1.5);
  auto h = H3({1, 0, 3, 0, 1, -2, 0, 0, 1});
  auto out = WarpMap(map, h, 32, 32);
  auto [am, val] = WindowArgmax(out, 32);
  EXPECT_NEAR(am[0][0][0].item<double>(), 7.0, 1e-6);
  EXPECT_NEAR(am[0][0][1].item<double>(), 14.0, 1e-6);
  auto pts = WarpPoints(torch::tensor({7.0f, 14.0f}).view({1, 1, 2}), h);
  EXPECT_NEAR(pts[0][0][0].item<double>(), 10.0, 1e-5);
  EXPECT_NEAR(pts[0][0][1].item<double>(), 12.0, 1e-5);
}

MsipOptions SmallMsip() {
  MsipOptions o;
  o.windows = {8, 16};
  o.lambdas = {4, 1};
  o.border = 4;
  return o;
}

// One peak per 16 x 16 cell (so at most one per window of every size used), at a random
// position inside the cell, with a random height.
std::vector<std::pair<double, double>> OnePeakPerCell(int n, int cell, int margin, uint64_t seed) {
  torch::manual_seed(seed);
  std::vector<std::pair<double, double>> pts;
  for (int y = 0; y < n; y += cell)
    for (int x = 0; x < n; x += cell) {
      auto r = torch::rand({2}) * (cell - 2 * margin) + margin;
      pts.emplace_back(x + std::floor(r[0].item<double>()), y + std::floor(r[1].item<double>()));
    }
  return pts;
}

TEST(Losses, MsipIsZeroForConsistentMapsUnderAnExactWarp) {
  // A 90-degree rotation about the centre maps pixels onto pixels: single-pixel peaks
  // stay single-pixel peaks, so consistent maps give (almost) exactly zero.
  const int n = 64;
  auto src = torch::zeros({1, 1, n, n});
  for (auto [x, y] : OnePeakPerCell(n, 16, 1, 5)) src[0][0][int(y)][int(x)] = 0.5 + 0.5 * std::sin(x + y);
  auto h_d2s = RotationAboutCentre(90, 1.0, n);
  auto h_s2d = Inverse(h_d2s);
  auto dst = WarpMap(src, h_d2s, n, n);
  const MsipOptions o = SmallMsip();
  const double consistent = MsipLoss(src, dst, h_d2s, h_s2d, o).item<double>();
  auto shifted = torch::roll(dst, {3, 2}, {2, 3});
  const double inconsistent = MsipLoss(src, shifted, h_d2s, h_s2d, o).item<double>();
  EXPECT_LT(consistent, 1e-2);
  EXPECT_GT(inconsistent, 10.0);
}

TEST(Losses, MsipIsSmallForConsistentMapsAndGrowsWithInconsistency) {
  const int n = 96;
  // Smooth blobs under a general rotation + zoom: the soft-argmax is sub-pixel, the
  // labels are pixels, so "consistent" is small rather than zero. One blob per window
  // (M-SIP also asks for a single peak per window).
  auto src = BlobMap(n, OnePeakPerCell(n, 16, 5, 8), 1.0);
  auto h_d2s = RotationAboutCentre(20, 0.9, n);
  auto h_s2d = Inverse(h_d2s);
  auto dst = WarpMap(src, h_d2s, n, n);
  MsipOptions o = SmallMsip();
  o.windows = {16};
  o.lambdas = {1};
  std::vector<double> loss;
  for (int shift : {0, 1, 3, 6}) {
    loss.push_back(MsipLoss(src, torch::roll(dst, {shift, -shift}, {2, 3}), h_d2s, h_s2d, o).item<double>());
  }
  EXPECT_LT(loss[0], 0.2 * loss[2]);
  EXPECT_LT(loss[1], loss[2]);
  EXPECT_LT(loss[2], loss[3]);
  // And a gradient reaches the map being trained.
  auto s = src.clone().requires_grad_(true);
  MsipLoss(s, torch::roll(dst, {3, -3}, {2, 3}), h_d2s, h_s2d, o).backward();
  EXPECT_GT(s.grad().abs().sum().item<double>(), 0.0);
}

TEST(Losses, KeyNetMsipVariantHasFiveWindows) {
  EXPECT_EQ(MsipOptions::KeyNet().windows, (std::vector<int>{8, 16, 24, 32, 40}));
  EXPECT_EQ(MsipOptions::KeyNet().lambdas, (std::vector<double>{256, 64, 16, 4, 1}));
  MsipOptions bad;
  bad.lambdas = {1, 2};
  EXPECT_THROW(bad.Check(), Error);
}

TEST(Losses, SoftDescriptorsEqualBruteForceInterpolation) {
  torch::manual_seed(2);
  const int h = 32, w = 48, win = 16, d = 5;
  auto desc = torch::randn({2, d, h / 4, w / 4});
  auto logits = torch::randn({2, 1, h, w});
  // Per-window softmax weights.
  auto lw = logits.reshape({2, h / win, win, w / win, win}).permute({0, 1, 3, 2, 4}).reshape({2, -1, win * win});
  auto pw = torch::softmax(lw, 2);
  auto weights = pw.reshape({2, h / win, w / win, win, win}).permute({0, 1, 3, 2, 4}).reshape({2, 1, h, w});
  weights = weights.detach().requires_grad_(true);
  desc.requires_grad_(true);
  auto fast = SoftDescriptors(weights, desc, win);  // B x L x D
  // Brute force: every pixel's descriptor by bilinear sampling (nets' convention).
  auto ys = torch::arange(h, torch::kFloat32).view({h, 1}).expand({h, w}).reshape(-1);
  auto xs = torch::arange(w, torch::kFloat32).view({1, w}).expand({h, w}).reshape(-1);
  auto pts = torch::stack({xs, ys}, 1).unsqueeze(0).expand({2, h * w, 2});
  // Un-normalised bilinear sampling with border clamping, as nets::SampleDescriptors does
  // before its normalisation.
  auto gx = pts.select(2, 0) / 4.0 * (2.0 / (w / 4 - 1)) - 1.0;
  auto gy = pts.select(2, 1) / 4.0 * (2.0 / (h / 4 - 1)) - 1.0;
  auto grid = torch::stack({gx, gy}, 2).unsqueeze(2);
  auto per_pixel = F::grid_sample(desc, grid, F::GridSampleFuncOptions().mode(torch::kBilinear).padding_mode(torch::kBorder).align_corners(true))
                       .squeeze(3);  // B x D x HW
  auto wflat = weights.reshape({2, 1, h * w});
  // Window id of every pixel.
  auto wid = ((ys / win).floor() * (w / win) + (xs / win).floor()).to(torch::kLong);
  auto brute = torch::zeros({2, (h / win) * (w / win), d});
  for (int64_t p = 0; p < h * w; ++p) {
    brute.select(1, wid[p].item<int64_t>()) += (per_pixel.select(2, p) * wflat.select(2, p)).view({2, d});
  }
  EXPECT_LT((fast - brute).abs().max().item<double>(), 1e-4);
  // Same gradients (MS-Trip differentiates through the weights).
  auto r = torch::randn(fast.sizes());
  auto grads_fast = torch::autograd::grad({(fast * r).sum()}, {weights, desc});
  auto grads_brute = torch::autograd::grad({(brute * r).sum()}, {weights, desc});
  for (int i = 0; i < 2; ++i) {
    EXPECT_LT((grads_fast[i] - grads_brute[i]).abs().max().item<double>(),
              1e-4 * std::max(1.0, grads_brute[i].abs().max().item<double>()))
        << (i == 0 ? "weights" : "descriptor map");
  }
}

nets::ModelConfig TinyConfig() {
  nets::ModelConfig c = nets::ModelConfig::Release();
  c.descriptor.trunk_channels = {8, 8, 8, 8, 16, 16};
  c.descriptor.fusion_channels = {16};
  c.descriptor.dim = 16;
  return c;
}

Tensor SmoothImage(int n, uint64_t seed) {
  torch::manual_seed(seed);
  auto x = nets::GaussianBlur(torch::rand({1, 1, n, n}), 1.5);
  x = x - x.min();
  return x / x.max();
}

MsTripOptions SmallTrip() {
  MsTripOptions o;
  o.windows = {8, 16};
  o.lambdas = {4, 1};
  o.border = 4;
  return o;
}

TEST(Losses, MsTripTrainsTheDetectorAndNotTheFrozenDescriptor) {
  torch::manual_seed(1);
  nets::HDDNet model(TinyConfig());
  model->train();
  const int n = 64;
  auto a = SmoothImage(n, 4);
  auto h_b2a = RotationAboutCentre(10, 1.1, n);
  auto h_a2b = Inverse(h_b2a);
  auto b = WarpMap(a, h_b2a, n, n);
  auto sa = model->detector->forward(a), sb = model->detector->forward(b);
  auto da = model->descriptor->forward(a), db = model->descriptor->forward(b);
  auto loss = MsTripLoss(sa, sb, da, db, h_b2a, h_a2b, SmallTrip());
  ASSERT_TRUE(loss.requires_grad());
  EXPECT_GT(loss.item<double>(), 0.0);
  loss.backward();
  double det_grad = 0;
  for (const auto& p : model->detector->parameters())
    if (p.grad().defined()) det_grad += p.grad().abs().sum().item<double>();
  EXPECT_GT(det_grad, 0.0) << "no gradient reached the detector";
  for (const auto& p : model->descriptor->parameters()) {
    EXPECT_TRUE(!p.grad().defined() || p.grad().abs().sum().item<double>() == 0.0)
        << "the frozen descriptor received a gradient";
  }
}

TEST(Losses, MsTripIsLowerForMatchingDescriptors) {
  // Descriptor maps that follow the homography (b's = a's warped) against unrelated ones.
  const int n = 64;
  torch::manual_seed(6);
  auto h_b2a = RotationAboutCentre(15, 1.0, n);
  auto h_a2b = Inverse(h_b2a);
  auto score_a = torch::rand({1, 1, n, n});
  auto score_b = WarpMap(score_a, h_b2a, n, n);
  auto desc_a = nets::GaussianBlur(torch::randn({1, 8, n / 4, n / 4}), 1.0);
  // desc_b(c) = desc_a(H_b2a c) in cell units.
  auto s = torch::diag(torch::tensor({4.0f, 4.0f, 1.0f})).unsqueeze(0);
  auto si = torch::diag(torch::tensor({0.25f, 0.25f, 1.0f})).unsqueeze(0);
  auto desc_b = WarpMap(desc_a, torch::matmul(si, torch::matmul(h_b2a, s)), n / 4, n / 4);
  const MsTripOptions o = SmallTrip();
  const double good = MsTripLoss(score_a, score_b, desc_a, desc_b, h_b2a, h_a2b, o).item<double>();
  const double bad =
      MsTripLoss(score_a, score_b, desc_a, torch::randn({1, 8, n / 4, n / 4}), h_b2a, h_a2b, o).item<double>();
  EXPECT_LT(good, 0.7 * bad);
}

Tensor Unit(std::vector<float> v) { return F::normalize(torch::tensor(v).view({1, -1}), F::NormalizeFuncOptions().dim(1)); }

TEST(Losses, HardNetPicksThePlantedHardestNegative) {
  // a_i = e_i, p_0 = e_1, p_1 = e_2 exactly; p_2 = cos(t) e_3 + sin(t) e_1 is planted
  // close to a_0, so it is a_0's hardest negative, and a_0 is p_2's hardest anchor.
  const double t = 1.2;
  auto a = torch::cat({Unit({1, 0, 0, 0}), Unit({0, 1, 0, 0}), Unit({0, 0, 1, 0})});
  auto p = torch::cat({Unit({1, 0, 0, 0}), Unit({0, 1, 0, 0}),
                       Unit({float(std::sin(t)), 0, float(std::cos(t)), 0})});
  auto dist = [](double cosine) { return std::sqrt(std::max(0.0, 2 - 2 * cosine) + 1e-6); };
  const double d_same = dist(1), d_orth = dist(0);
  const double d_a0p2 = dist(std::sin(t)), d_a2p2 = dist(std::cos(t));
  auto hinge = [](double v) { return std::max(0.0, 1.0 + v); };
  auto all = torch::ones({3, 3}, torch::kBool);
  const double row0 = hinge(d_same - d_a0p2);   // planted negative p_2
  const double row1 = hinge(d_same - d_orth);   // 0
  const double row2 = hinge(d_a2p2 - d_orth);   // only orthogonal positives
  EXPECT_GT(row0, 0.5);
  EXPECT_NEAR(HardNetLoss(a, p, all, all, 1.0, false).item<double>(), (row0 + row1 + row2) / 3, 1e-5);
  // Anchor swap: p_2's hardest negative is now the anchor a_0.
  const double row2_swap = hinge(d_a2p2 - d_a0p2);
  EXPECT_GT(row2_swap, row2 + 0.5);
  EXPECT_NEAR(HardNetLoss(a, p, all, all, 1.0, true).item<double>(), (row0 + row1 + row2_swap) / 3, 1e-5);
  // Disallowing the planted negatives (e.g. they lie within the radius) removes them.
  auto mask = all.clone();
  mask[0][2] = false;
  auto mask_swap = all.clone();
  mask_swap[2][0] = false;
  const double row0_masked = hinge(d_same - d_orth);
  EXPECT_NEAR(HardNetLoss(a, p, mask, mask_swap, 1.0, true).item<double>(),
              (row0_masked + row1 + row2) / 3, 1e-5);
  // The margin enters linearly while every hinge is active.
  EXPECT_NEAR(HardNetLoss(a, p, all, all, 1.5, true).item<double>(),
              (row0 + 0.5 + hinge(d_same - d_orth + 0.5) + row2_swap + 0.5) / 3, 1e-5);
}

TEST(Losses, HardNetIgnoresNearDuplicatesAndRowsWithoutNegatives) {
  auto a = torch::cat({Unit({1, 0}), Unit({0, 1})});
  auto p = a.clone();
  auto none = torch::zeros({2, 2}, torch::kBool);
  EXPECT_NEAR(HardNetLoss(a, p, none, none).item<double>(), 0.0, 1e-9);
  // A duplicate of the positive is not a negative (distance < 0.008).
  auto a2 = torch::cat({Unit({1, 0}), Unit({1, 0})});
  auto all = torch::ones({2, 2}, torch::kBool);
  EXPECT_NEAR(HardNetLoss(a2, a2.clone(), all, all).item<double>(), 0.0, 1e-6);
}

TEST(Losses, TopKDetectionsFindPlantedMaximaInsideTheBorder) {
  const int n = 64;
  auto score = BlobMap(n, {{20, 20}, {40, 30}, {50, 50}, {2, 2}}, 1.0) * 0.5;
  score[0][0][30][40] = 0.9;  // the strongest
  DetectionOptions o;
  o.top_k = 3;
  o.nms_size = 5;
  o.border = 8;
  auto id = torch::eye(3).unsqueeze(0);
  auto pts = TopKDetections(score, id, n, n, o);
  ASSERT_EQ(pts.sizes(), torch::IntArrayRef({1, 3, 2}));
  EXPECT_EQ(pts[0][0][0].item<float>(), 40.0f);
  EXPECT_EQ(pts[0][0][1].item<float>(), 30.0f);
  // (2, 2) is in the border; (50, 50) and (20, 20) are the others.
  for (int i = 1; i < 3; ++i) {
    const float x = pts[0][i][0].item<float>();
    EXPECT_TRUE(x == 20.0f || x == 50.0f) << x;
  }
  // A homography pushing (50, 50) out of the other image removes it.
  auto shift = H3({1, 0, 10, 0, 1, 10, 0, 0, 1});
  auto pts2 = TopKDetections(score, shift, n, n, o);
  for (int i = 0; i < 3; ++i) EXPECT_NE(pts2[0][i][0].item<float>(), 50.0f);
}

TEST(Losses, DescriptorLossRewardsCovariantDescriptors) {
  const int n = 64;
  torch::manual_seed(9);
  auto score = torch::rand({2, 1, n, n});
  auto id = torch::eye(3).unsqueeze(0).expand({2, 3, 3}).contiguous();
  auto desc = nets::GaussianBlur(torch::randn({2, 16, n / 4, n / 4}), 0.7);
  HardNetOptions o;
  o.detection.border = 8;
  o.detection.nms_size = 5;
  const double same = DescriptorLoss(desc, desc, score, id, n, n, o).item<double>();
  const double other = DescriptorLoss(desc, torch::randn({2, 16, n / 4, n / 4}), score, id, n, n, o).item<double>();
  EXPECT_LT(same, other);
  auto d = desc.clone().requires_grad_(true);
  DescriptorLoss(d, desc, score, id, n, n, o).backward();
  EXPECT_GT(d.grad().abs().sum().item<double>(), 0.0);
}

}  // namespace
}  // namespace hddnet::training
