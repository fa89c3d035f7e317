#include "util/shard.h"

#include <cstdlib>

#include "util/error.h"
#include "util/hash.h"
#include "util/misc.h"

namespace hddnet {
namespace {

bool Owns(const Shard& shard, const std::string& key) {
  if (shard.count <= 1) return true;
  Fnv1a64 h;
  h.Update(key);
  return static_cast<int>(h.Digest() % static_cast<uint64_t>(shard.count)) == shard.index;
}

}  // namespace

Shard Shard::Parse(const std::string& text, const std::string& what) {
  Shard shard;
  const std::string t = Trim(text);
  if (t.empty()) return shard;
  const auto slash = t.find('/');
  auto number = [&](const std::string& s) {
    char* end = nullptr;
    const long v = std::strtol(s.c_str(), &end, 10);
    HDDNET_CHECK(!s.empty() && end && *end == '\0' && v >= 0 && v <= 1000000, what, ": '", text,
                 "' is not K/N (0 <= K < N, e.g. 0/4)");
    return static_cast<int>(v);
  };
  HDDNET_CHECK(slash != std::string::npos, what, ": '", text, "' is not K/N (0 <= K < N, e.g. 0/4)");
  shard.index = number(t.substr(0, slash));
  shard.count = number(t.substr(slash + 1));
  HDDNET_CHECK(shard.count >= 1 && shard.index < shard.count, what, ": '", text,
               "' is not K/N (0 <= K < N, e.g. 0/4)");
  return shard;
}

bool Shard::OwnsImage(const std::string& name) const { return Owns(*this, name); }

bool Shard::OwnsPair(const std::string& name1, const std::string& name2) const {
  // A newline cannot be part of an image name (image lists are line-based).
  return Owns(*this, name1 < name2 ? name1 + "\n" + name2 : name2 + "\n" + name1);
}

std::string Shard::ToString() const { return Msg(index, "/", count); }

}  // namespace hddnet
