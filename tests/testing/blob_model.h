#pragma once
// A hand-set detector for tests: score = ReLU(det Hessian) of each internal level,
// summed, so keypoints land on bright blobs deterministically. The descriptor keeps its
// random initialisation. Saved with training_steps = 0: it is NOT a trained model.
#include <string>

#include "nets/model_file.h"

namespace hddnet::testing {

inline void WriteBlobDetectorModel(const std::string& path,
                                   const nets::ModelConfig& config = nets::ModelConfig::Release()) {
  torch::NoGradGuard no_grad;
  torch::manual_seed(0);
  nets::HDDNet model(config);
  const int k = config.detector.kernel_size, c = k / 2;
  for (auto& p : model->named_parameters()) p.value().zero_();
  auto params = model->named_parameters();
  auto buffers = model->named_buffers();
  // Block 0, channel 0: dxx*dyy (Sobel channel 7) - dxy^2 (channel 9) = det Hessian.
  params["detector.blocks.0.weight"][0][7][c][c] = 1.f;
  params["detector.blocks.0.weight"][0][9][c][c] = -1.f;
  for (int b = 1; b < config.detector.num_blocks; ++b)
    params["detector.blocks." + std::to_string(b) + ".weight"][0][0][c][c] = 1.f;
  for (int b = 0; b < config.detector.num_blocks; ++b) {
    params["detector.blocks." + std::to_string(b) + ".bn.weight"].fill_(1.f);
    buffers["detector.blocks." + std::to_string(b) + ".bn.running_mean"].zero_();
    buffers["detector.blocks." + std::to_string(b) + ".bn.running_var"].fill_(1.f);
  }
  params["detector.final_bn.weight"].fill_(1.f);
  buffers["detector.final_bn.running_mean"].zero_();
  buffers["detector.final_bn.running_var"].fill_(1.f);
  for (int l = 0; l < config.detector.num_levels; ++l)
    params["detector.last_conv.weight"][0][l * config.detector.num_filters][c][c] = 1.f;
  // Keep the descriptor's random weights but give them non-zero values again.
  nets::HDDNet fresh(config);
  auto fresh_params = fresh->named_parameters();
  for (auto& p : model->named_parameters())
    if (p.key().rfind("descriptor.", 0) == 0) p.value().copy_(fresh_params[p.key()]);
  nets::SaveModelFile(path, model, {{"name", "test blob detector"}, {"training_steps", "0"}});
}

}  // namespace hddnet::testing
