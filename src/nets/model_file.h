#pragma once
// The versioned model file (*.hddnet): magic, format version, the architecture
// configuration as text, metadata, named float32 tensors, and a checksum over all of
// it. Loading needs no Python; a truncated file, another version, a bad checksum or
// tensors that do not match the configuration are rejected with an Error.
#include <map>
#include <string>

#include "nets/hddnet.h"

namespace hddnet::nets {

struct ModelFileInfo {
  std::string path;
  std::string hash;  // FNV-1a 64 of the file's bytes
  int format_version = 0;
  ModelConfig config;
  // Free-form, e.g. "training_steps", "training_data", "created", "name", "licence".
  std::map<std::string, std::string> metadata;
  // A model with no "training_steps" or "training_steps" = 0 has random weights; where
  // "trained_parts" is set (e.g. "detector" after the detector-only stage), the parts
  // it does not name are untrained.
  bool IsTrained() const;
  // "" when fully trained, else the untrained parts, e.g. "descriptor".
  std::string UntrainedParts() const;
};

void SaveModelFile(const std::string& path, HDDNet& model,
                   const std::map<std::string, std::string>& metadata);
// Reads the header only (config, metadata, hash), cheaply.
ModelFileInfo ReadModelFileInfo(const std::string& path);
HDDNet LoadModelFile(const std::string& path, ModelFileInfo* info = nullptr);

// The default model's file name, searched in the build tree's and the install tree's
// models/ folder (util/misc.h FindDefaultModelFile).
constexpr const char* kDefaultModelFileName = "hddnet_default.hddnet";

}  // namespace hddnet::nets
