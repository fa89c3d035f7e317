#include "util/hash.h"

#include <cstdio>
#include <fstream>
#include <vector>

#include "util/error.h"

namespace hddnet {

void Fnv1a64::Update(const void* data, size_t size) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < size; ++i) {
    state_ ^= p[i];
    state_ *= 0x100000001b3ULL;
  }
}

std::string Fnv1a64::HexDigest() const {
  char buf[17];
  std::snprintf(buf, sizeof(buf), "%016llx", static_cast<unsigned long long>(state_));
  return buf;
}

std::string HashString(const std::string& s) {
  Fnv1a64 h;
  h.Update(s);
  return h.HexDigest();
}

std::string HashFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  HDDNET_CHECK(in, "cannot open file '", path, "'");
  Fnv1a64 h;
  std::vector<char> buf(1 << 16);
  while (in) {
    in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    h.Update(buf.data(), static_cast<size_t>(in.gcount()));
  }
  return h.HexDigest();
}

}  // namespace hddnet
