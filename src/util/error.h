#pragma once
// Errors are exceptions carrying a message meant for the user: it names the file
// and the problem. Executables catch them at the top and exit non-zero.
#include <sstream>
#include <stdexcept>
#include <string>

namespace hddnet {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

// Builds a message from streamable parts: throw Error(Msg("file ", path, ": ", why)).
template <typename... Args>
std::string Msg(const Args&... args) {
  std::ostringstream os;
  (os << ... << args);
  return os.str();
}

#define HDDNET_CHECK(cond, ...)                                       \
  do {                                                                \
    if (!(cond)) throw ::hddnet::Error(::hddnet::Msg(__VA_ARGS__));   \
  } while (0)

}  // namespace hddnet
