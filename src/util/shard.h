#pragma once
// A deterministic split of images or image pairs into N parts, for runs spread over
// machines (`--shard K/N`, e.g. a Slurm array's SLURM_ARRAY_TASK_ID / _COUNT). Membership
// is a hash of the name (or of the pair's two names, in name order), so an image lands in
// the same part whatever the listing order or the other images are.
#include <string>

namespace hddnet {

struct Shard {
  int index = 0;  // K, 0 <= K < N
  int count = 1;  // N; 1 = everything
  // "K/N" (0-based K) or "" for everything; throws Error naming `what` otherwise.
  static Shard Parse(const std::string& text, const std::string& what);
  bool Active() const { return count > 1; }
  bool OwnsImage(const std::string& name) const;
  bool OwnsPair(const std::string& name1, const std::string& name2) const;  // either order
  std::string ToString() const;  // "K/N"
};

}  // namespace hddnet
