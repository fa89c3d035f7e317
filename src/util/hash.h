#pragma once
// Content hashes used to identify model files and option sets (not for security).
#include <cstdint>
#include <string>

namespace hddnet {

// 64-bit FNV-1a, incremental.
class Fnv1a64 {
 public:
  void Update(const void* data, size_t size);
  void Update(const std::string& s) { Update(s.data(), s.size()); }
  uint64_t Digest() const { return state_; }
  std::string HexDigest() const;

 private:
  uint64_t state_ = 0xcbf29ce484222325ULL;
};

std::string HashString(const std::string& s);  // hex FNV-1a 64
std::string HashFile(const std::string& path);  // hex FNV-1a 64 of the bytes; throws Error

}  // namespace hddnet
