#pragma once
// Which SIMD instruction sets the project's kernels (and LibTorch / oneDNN under them) may
// use: the CPU's, capped by the environment variable HDDNET_MAX_ISA, so that one machine
// runs another's code path (an AVX-512 machine measuring what an AVX2 laptop runs):
//   HDDNET_MAX_ISA=generic | avx2 | avx512 | avx512_bf16   (unset or "native": no cap)
// ApplyIsaCapToLibraries() passes the cap on to LibTorch and oneDNN through their own
// documented variables (ATEN_CPU_CAPABILITY, ONEDNN_MAX_CPU_ISA), unless those are set.
#include <string>

namespace hddnet {

enum class CpuIsa { kGeneric = 0, kAvx2 = 1, kAvx512 = 2, kAvx512Bf16 = 3 };

const char* CpuIsaName(CpuIsa isa);  // "generic", "avx2", "avx512", "avx512_bf16"

// The CPU's own level: avx2 needs AVX2 and FMA, avx512 AVX512F, avx512_bf16 also
// AVX512-BF16 or AMX-BF16 (native bf16 convolutions).
CpuIsa DetectedCpuIsa();

// A cap's text ("" = none); throws Error naming HDDNET_MAX_ISA for another value.
CpuIsa ParseIsaCap(const std::string& value, CpuIsa none);

// Whether a oneDNN ISA cap (ONEDNN_MAX_CPU_ISA / DNNL_MAX_CPU_ISA text, "" = none) leaves
// oneDNN its bf16 kernels: AVX512_CORE_BF16 and above (AMX, FP16, AVX10) or ALL / DEFAULT.
bool OneDnnCapAllowsBf16(const std::string& value);

// min(detected, cap): the level the kernels use. Pure, for tests.
CpuIsa CappedIsa(CpuIsa detected, const std::string& hddnet_max_isa);

// This process's level: DetectedCpuIsa() capped by $HDDNET_MAX_ISA (read once).
CpuIsa MaxCpuIsa();
inline bool CpuIsaAllowed(CpuIsa isa) { return static_cast<int>(MaxCpuIsa()) >= static_cast<int>(isa); }

// The level this project's own kernels run at: avx512, avx2 or generic (MaxCpuIsa() with
// avx512_bf16 counted as avx512; read once). The kernels that take a level for tests
// default to it.
inline CpuIsa KernelIsa() {
  static const CpuIsa isa = CpuIsaAllowed(CpuIsa::kAvx512) ? CpuIsa::kAvx512 : MaxCpuIsa();
  return isa;
}

// oneDNN's own cap for this process: $ONEDNN_MAX_CPU_ISA, else $DNNL_MAX_CPU_ISA ("" = none).
std::string OneDnnIsaCap();

// Native bf16 convolutions for this process: the level allows them and oneDNN's own cap
// ($ONEDNN_MAX_CPU_ISA, else $DNNL_MAX_CPU_ISA) does too. Without, LibTorch 1.13 emulates
// them, far slower than float (a training step: 258-335 s against 11 s in float on an
// AVX2-only AMD EPYC), or a capped oneDNN cannot create them at all. The "auto" precisions
// of the trainer and the extractor resolve with it.
bool NativeBf16Allowed();

// Call first in main(), before LibTorch runs: with HDDNET_MAX_ISA set, exports
// ATEN_CPU_CAPABILITY (default / avx2) and ONEDNN_MAX_CPU_ISA (SSE41 / AVX2 /
// AVX512_CORE_VNNI) for the cap, leaving a variable the user set alone. Throws Error for a
// bad HDDNET_MAX_ISA.
void ApplyIsaCapToLibraries();

}  // namespace hddnet
