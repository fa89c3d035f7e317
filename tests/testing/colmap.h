#pragma once
// Whether the colmap executable the build found (COLMAP_EXECUTABLE, set for every test
// by hddnet_add_test) is there: tests that run it skip with a message where it is not.
#include <filesystem>
#include <string>

namespace hddnet::testing {

inline bool HaveColmap() {
  return std::string(COLMAP_EXECUTABLE).size() > 0 && std::filesystem::exists(COLMAP_EXECUTABLE);
}

}  // namespace hddnet::testing
