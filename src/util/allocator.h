#pragma once
namespace hddnet {
// Keeps freed large blocks in the process instead of returning them to the OS: on this
// kind of VM first-touching fresh pages costs ~10 us per 4 KiB, and LibTorch frees and
// reallocates its big activations for every image (1.5-5x slower without this; see
// shared perf notes). Call once at the start of main().
void ConfigureAllocatorForLargeTensors();
}  // namespace hddnet
