#pragma once
// The versioned model file (*.hddnet; layout in model_format.h): magic, format version,
// the architecture configuration as text, metadata, named float32 tensors, and a
// checksum over all of it. Loading needs no Python; a truncated file, another version, a bad checksum or
// tensors that do not match the configuration are rejected with an Error.
#include <map>
#include <string>

#include "nets/hddnet.h"
#include "nets/model_format.h"

namespace hddnet::nets {


void SaveModelFile(const std::string& path, HDDNet& model,
                   const std::map<std::string, std::string>& metadata);
// Reads the header only (config, metadata, hash), cheaply.
ModelFileInfo ReadModelFileInfo(const std::string& path);
HDDNet LoadModelFile(const std::string& path, ModelFileInfo* info = nullptr);

}  // namespace hddnet::nets
