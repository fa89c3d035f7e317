#include "util/allocator.h"

#include <malloc.h>

namespace hddnet {

void ConfigureAllocatorForLargeTensors() {
  // Same effect as GLIBC_TUNABLES mmap_threshold=4 GiB, trim_threshold=64 GiB.
  mallopt(M_MMAP_THRESHOLD, 1 << 30);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
}

}  // namespace hddnet
