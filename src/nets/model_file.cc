#include "nets/model_file.h"

#include <cstring>

#include "util/error.h"
#include "util/misc.h"

namespace hddnet::nets {

namespace {

// Tensors stored in a model file: learnt parameters and batch-norm statistics.
// "fixed_" buffers (filter banks) are derived from the configuration, and
// num_batches_tracked is irrelevant once trained.
std::vector<std::pair<std::string, torch::Tensor>> StoredTensors(HDDNet& model) {
  std::vector<std::pair<std::string, torch::Tensor>> out;
  for (const auto& p : model->named_parameters()) out.emplace_back(p.key(), p.value());
  for (const auto& b : model->named_buffers()) {
    const std::string& name = b.key();
    if (name.find("fixed_") != std::string::npos) continue;
    if (name.find("num_batches_tracked") != std::string::npos) continue;
    out.emplace_back(name, b.value());
  }
  return out;
}

}  // namespace

void SaveModelFile(const std::string& path, HDDNet& model,
                   const std::map<std::string, std::string>& metadata) {
  std::vector<torch::Tensor> keep;  // owns the float32 copies the views point into
  std::vector<ModelFileTensor> tensors;
  for (const auto& [name, t] : StoredTensors(model)) {
    keep.push_back(t.detach().to(torch::kCPU, torch::kFloat32).contiguous());
    ModelFileTensor view;
    view.name = name;
    view.shape.assign(keep.back().sizes().begin(), keep.back().sizes().end());
    view.data = keep.back().data_ptr<float>();
    tensors.push_back(std::move(view));
  }
  WriteFileAtomic(path, EncodeModelFile(model->config(), metadata, tensors));
}

ModelFileInfo ReadModelFileInfo(const std::string& path) {
  return ParseModelFile(path, ReadFileToString(path), /*header_only=*/true).info;
}

HDDNet LoadModelFile(const std::string& path, ModelFileInfo* info) {
  const std::string buf = ReadFileToString(path);
  const ModelFileContents contents = ParseModelFile(path, buf);
  HDDNet model(contents.info.config);
  std::map<std::string, torch::Tensor> expected;
  for (auto& [name, t] : StoredTensors(model)) expected[name] = t;
  torch::NoGradGuard no_grad;
  for (const ModelFileTensor& stored : contents.tensors) {
    auto it = expected.find(stored.name);
    HDDNET_CHECK(it != expected.end(), "model file '", path, "' does not match its configuration: ",
                 "unexpected tensor '", stored.name, "'");
    HDDNET_CHECK(it->second.sizes() == torch::IntArrayRef(stored.shape), "model file '", path,
                 "' does not match its configuration: tensor '", stored.name, "' has shape ",
                 torch::IntArrayRef(stored.shape), ", the configuration needs ", it->second.sizes());
    torch::Tensor t = torch::empty(stored.shape, torch::kFloat32);
    std::memcpy(t.data_ptr<float>(), buf.data() + stored.offset,
                stored.NumElements() * sizeof(float));
    it->second.copy_(t);
    expected.erase(it);
  }
  HDDNET_CHECK(expected.empty(), "model file '", path, "' does not match its configuration: ",
               "missing tensor '", expected.empty() ? "" : expected.begin()->first, "'");
  if (info) *info = contents.info;
  return model;
}

}  // namespace hddnet::nets
