#pragma once
namespace hddnet {
// Keeps freed large blocks in the process instead of returning them to the OS: on this
// kind of VM first-touching fresh pages costs ~10 us per 4 KiB, and LibTorch frees and
// reallocates its big activations for every image and training step (perf-anchors.md).
// Call once at the start of main(), before any allocation of note.
void ConfigureAllocatorForLargeTensors();
}  // namespace hddnet
