#include "util/allocator.h"

#include <malloc.h>

namespace hddnet {

void ConfigureAllocatorForLargeTensors() {
  // No mmap'ed blocks (every block comes from the heap and is reused after free) and no
  // trimming of the heap. M_MMAP_THRESHOLD cannot do the first: glibc refuses values
  // above 32 MiB (DEFAULT_MMAP_THRESHOLD_MAX), and activations reach 75 MB per training
  // batch and more per 1600 px image; each was mmap'ed and faulted in anew
  // (joint training step 3.9 s -> 3.2 s with this, bench/results/training-2026-12-15.md).
  mallopt(M_MMAP_MAX, 0);
  mallopt(M_TRIM_THRESHOLD, -1);  // -1: never trim (mallopt(3))
  mallopt(M_TOP_PAD, 64 << 20);   // grow the heap in large steps
}

}  // namespace hddnet
