#pragma once
// HDD-Net's training losses (paper sec. 3; Key.Net's M-SIP as coded, hddnet-model.md
// 1.3; HardNet, 3.1), in LibTorch.
//
// Conventions: score maps are B x 1 x H x W (H, W multiples of every window size),
// pixel coordinates (x, y) have their origin at the first pixel's centre, and a
// homography tensor H_out_to_in (B x 3 x 3, float) maps a pixel of the frame a map is
// warped *into* to the pixel of the frame it comes *from* (as grid_sample needs it;
// align_corners = true). Descriptor maps are B x D x H/4 x W/4 with cell (i, j) on pixel
// (4i, 4j) (nets/descriptor.h).
#include <torch/torch.h>

#include <vector>

#include "training/loss_options.h"

namespace hddnet::training {

// --- Geometry --------------------------------------------------------------

// out(x) = map(H x): B x C x out_h x out_w, bilinear, zero outside `map`.
torch::Tensor WarpMap(const torch::Tensor& map, const torch::Tensor& H_out_to_in, int64_t out_h,
                      int64_t out_w);
// Points B x N x 2 mapped by H (B x 3 x 3).
torch::Tensor WarpPoints(const torch::Tensor& points, const torch::Tensor& H);
// B x 1 x H x W ones with a `border`-pixel frame of zeros.
torch::Tensor BorderMask(int64_t batch, int64_t height, int64_t width, int64_t border,
                         const torch::TensorOptions& options);

// --- Index proposal (soft-argmax) -----------------------------------------

struct WindowProposals {
  torch::Tensor coords;       // B x L x 2, (x, y) in pixels of the map; differentiable
  torch::Tensor soft_scores;  // B x L, detached
};
// Key.Net's IP layer on non-overlapping window x window cells (L = (H/w)(W/w), row-major):
// e(p) = exp(S(p) / max_window(S)) - 1 (+1e-6), coords = sum e(p) p / sum e(p).
WindowProposals IndexProposal(const torch::Tensor& score, int window);
// Hard argmax per window: coords B x L x 2 and the window maxima B x L (no gradient).
std::pair<torch::Tensor, torch::Tensor> WindowArgmax(const torch::Tensor& map, int window);

// --- M-SIP (detector repeatability) -----------------------------------------

// Loss of one window size (both directions averaged), as in Key.Net's code.
torch::Tensor MsipLossSingle(const torch::Tensor& score_src, const torch::Tensor& score_dst,
                             const torch::Tensor& H_dst_to_src, const torch::Tensor& H_src_to_dst,
                             int window, const MsipOptions& options);
// sum_i lambda_i L(window_i). Windows larger than the map are skipped.
torch::Tensor MsipLoss(const torch::Tensor& score_src, const torch::Tensor& score_dst,
                       const torch::Tensor& H_dst_to_src, const torch::Tensor& H_src_to_dst,
                       const MsipOptions& options);

// --- MS-Trip (detector triplet loss on soft descriptors) ----------------------

// Soft descriptors: for per-window weights `weights` (B x 1 x H x W, summing to 1 over each
// window x window cell), sum_p w(p) d(p) with d(p) the bilinear interpolation of the
// (per-cell normalised) descriptor map at p / 4. Exact, without upsampling the map.
// Returns B x L x D (not normalised).
torch::Tensor SoftDescriptors(const torch::Tensor& weights, const torch::Tensor& desc_map,
                              int window);

// Per window size j: windows of image A, their soft descriptors and those of the
// corresponding region of B (B's maps warped into A's frame), triplet loss with the
// hardest negative among non-neighbouring windows, weighted by the detached soft
// score (relative to its mean over the image's windows, so that the term does not scale
// with the score map), summed over windows (paper eq. 6-7), averaged over the batch; then
// sum_j lambda_j L_Trip(s_j). The descriptor maps are detached: only the detector learns.
torch::Tensor MsTripLoss(const torch::Tensor& score_a, const torch::Tensor& score_b,
                         const torch::Tensor& desc_a, const torch::Tensor& desc_b,
                         const torch::Tensor& H_b_to_a, const torch::Tensor& H_a_to_b,
                         const MsTripOptions& options);

// --- HardNet (descriptor) ------------------------------------------------------

// HardNet's hardest-in-batch triplet margin loss. anchors, positives: N x D, L2-normalised,
// row i of each a matching pair. allowed(i, j): positive j may be a negative of anchor i;
// allowed_swap(i, j): anchor j may be a negative of positive i (anchor swap). Distances
// under 0.008 are never negatives (HardNet). Returns mean_i max(0, margin + d_ii - d_neg_i);
// rows without any allowed negative are left out.
torch::Tensor HardNetLoss(const torch::Tensor& anchors, const torch::Tensor& positives,
                          const torch::Tensor& allowed, const torch::Tensor& allowed_swap,
                          double margin = 1.0, bool anchor_swap = true);

// Top-K NMS maxima of `score` (B x 1 x H x W) whose correspondence under H_a_to_b lies
// inside the other image's border; images with fewer maxima are topped up with random
// in-bounds points so every image gives K. Returns B x K x 2 (x, y), no gradient.
torch::Tensor TopKDetections(const torch::Tensor& score, const torch::Tensor& H_a_to_b,
                             int64_t other_h, int64_t other_w, const DetectionOptions& options);

// The descriptor loss: anchors at the top-K detections of A (score_a, no gradient),
// positives at their true correspondences in B, hardest negatives over the whole batch.
torch::Tensor DescriptorLoss(const torch::Tensor& desc_a, const torch::Tensor& desc_b,
                             const torch::Tensor& score_a, const torch::Tensor& H_a_to_b,
                             int64_t image_h, int64_t image_w, const HardNetOptions& options);

}  // namespace hddnet::training
