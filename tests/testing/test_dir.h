#pragma once
// A fresh, empty folder under the build's test scratch space, per test.
#include <filesystem>
#include <string>

namespace hddnet::testing {

inline std::filesystem::path FreshTestDir(const std::string& relative) {
  const std::filesystem::path d = std::filesystem::path(HDDNET_TEST_TMP_DIR) / relative;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

}  // namespace hddnet::testing
