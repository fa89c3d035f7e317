#pragma once
// Options of the training losses (losses.h), kept free of LibTorch so that the trainer's
// options and the command line can use them cheaply. Check() is defined in losses.cc.
#include <vector>

namespace hddnet::training {

// M-SIP, Key.Net's multi-scale repeatability loss.
struct MsipOptions {
  std::vector<int> windows = {8, 16, 24, 32};  // paper
  std::vector<double> lambdas = {64, 16, 4, 1};
  int border = 16;                // Key.Net's border mask
  bool weight_coordinates = true;  // alpha = 100 v softmax(soft scores) (Key.Net default)
  static MsipOptions KeyNet();     // 5 windows [8..40], lambdas [256, 64, 16, 4, 1]
  void Check() const;              // throws Error naming the bad option
};

// MS-Trip, the paper's detector triplet loss on soft descriptors.
struct MsTripOptions {
  std::vector<int> windows = {8, 16, 24, 32};  // multiples of 4 (descriptor stride)
  std::vector<double> lambdas = {64, 16, 4, 1};
  double margin = 1.0;
  double temperature = 1.0;   // p = softmax(score / temperature) within a window (paper: 1)
  int neighbour_radius = 1;   // windows within this Chebyshev distance are not negatives
  bool anchor_swap = true;
  int border = 16;
  double min_visible = 0.5;   // a window takes part if this fraction of it is visible
  void Check() const;
};

// Detections for the descriptor loss.
struct DetectionOptions {
  int top_k = 20;     // per image (paper: K = 20)
  int nms_size = 15;  // odd
  int border = 16;
};

// HardNet's hard-mining triplet loss for the descriptor.
struct HardNetOptions {
  DetectionOptions detection;
  double margin = 1.0;
  bool anchor_swap = true;
  double negative_radius = 12.0;  // pixels; same-image candidates this close to the true
                                  // correspondence are not negatives (ASLFeat: 12)
  void Check() const;
};

}  // namespace hddnet::training
