#pragma once
// The installed package (find_package(hddnet)): see examples/extract_features.

namespace hddnet {

// The project version libhddnet was built from, e.g. "0.1.0".
const char* PackageVersion();

}  // namespace hddnet
