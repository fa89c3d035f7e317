#pragma once
// The message of the hddnet::Error a call throws, for tests that check what a user reads.
#include <functional>
#include <string>

#include "util/error.h"

namespace hddnet::testing {

// "" when `f` throws none; another exception type propagates and fails the test.
inline std::string ErrorText(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace hddnet::testing
