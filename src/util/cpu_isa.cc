#include "util/cpu_isa.h"

#include <cstdlib>

#if defined(__x86_64__) || defined(__i386__)
#include <cpuid.h>
#endif

#include "util/error.h"
#include "util/misc.h"

namespace hddnet {

namespace {
std::string Env(const char* name) {
  const char* v = std::getenv(name);
  return v ? v : "";
}
}  // namespace

const char* CpuIsaName(CpuIsa isa) {
  switch (isa) {
    case CpuIsa::kGeneric: return "generic";
    case CpuIsa::kAvx2: return "avx2";
    case CpuIsa::kAvx512: return "avx512";
    case CpuIsa::kAvx512Bf16: return "avx512_bf16";
  }
  return "generic";
}

CpuIsa DetectedCpuIsa() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_cpu_init();
  if (!__builtin_cpu_supports("avx2") || !__builtin_cpu_supports("fma")) return CpuIsa::kGeneric;
  if (!__builtin_cpu_supports("avx512f")) return CpuIsa::kAvx2;
  if (__builtin_cpu_supports("avx512bf16")) return CpuIsa::kAvx512Bf16;
  // AMX-BF16 from CPUID leaf 7 (EDX bit 22): clang 14's __builtin_cpu_supports lacks it.
  unsigned a = 0, b = 0, c = 0, d = 0;
  if (__get_cpuid_count(7, 0, &a, &b, &c, &d) && ((d >> 22) & 1u)) return CpuIsa::kAvx512Bf16;
  return CpuIsa::kAvx512;
#else
  return CpuIsa::kGeneric;
#endif
}

CpuIsa ParseIsaCap(const std::string& value, CpuIsa none) {
  const std::string v = ToLower(value);
  if (v.empty() || v == "native") return none;
  for (const CpuIsa isa : {CpuIsa::kGeneric, CpuIsa::kAvx2, CpuIsa::kAvx512, CpuIsa::kAvx512Bf16})
    if (v == CpuIsaName(isa)) return isa;
  throw Error(Msg("HDDNET_MAX_ISA must be generic, avx2, avx512, avx512_bf16 or native, got '",
                  value, "'"));
}

bool OneDnnCapAllowsBf16(const std::string& value) {
  const std::string v = ToLower(value);
  if (v.empty() || v == "all" || v == "default") return true;
  // oneDNN orders AVX2 < AVX512_CORE < AVX512_CORE_VNNI < AVX512_CORE_BF16 < ..._FP16 / _AMX.
  return v.rfind("avx512_core_bf16", 0) == 0 || v.rfind("avx512_core_fp16", 0) == 0 ||
         v.rfind("avx512_core_amx", 0) == 0 || v.rfind("avx10", 0) == 0;
}

CpuIsa CappedIsa(CpuIsa detected, const std::string& hddnet_max_isa) {
  const CpuIsa cap = ParseIsaCap(hddnet_max_isa, CpuIsa::kAvx512Bf16);
  return static_cast<int>(cap) < static_cast<int>(detected) ? cap : detected;
}

CpuIsa MaxCpuIsa() {
  static const CpuIsa isa = CappedIsa(DetectedCpuIsa(), Env("HDDNET_MAX_ISA"));
  return isa;
}

std::string OneDnnIsaCap() {
  return !Env("ONEDNN_MAX_CPU_ISA").empty() ? Env("ONEDNN_MAX_CPU_ISA") : Env("DNNL_MAX_CPU_ISA");
}

bool NativeBf16Allowed() {
  return CpuIsaAllowed(CpuIsa::kAvx512Bf16) && OneDnnCapAllowsBf16(OneDnnIsaCap());
}

void ApplyIsaCapToLibraries() {
  const std::string value = Env("HDDNET_MAX_ISA");
  const CpuIsa cap = ParseIsaCap(value, CpuIsa::kAvx512Bf16);  // throws on a bad value
  if (value.empty()) return;
  const char* aten = cap == CpuIsa::kGeneric ? "default" : cap == CpuIsa::kAvx2 ? "avx2" : nullptr;
  const char* onednn = cap == CpuIsa::kGeneric  ? "SSE41"
                       : cap == CpuIsa::kAvx2   ? "AVX2"
                       : cap == CpuIsa::kAvx512 ? "AVX512_CORE_VNNI"
                                                : nullptr;
  if (aten && Env("ATEN_CPU_CAPABILITY").empty()) ::setenv("ATEN_CPU_CAPABILITY", aten, 1);
  if (onednn && Env("ONEDNN_MAX_CPU_ISA").empty() && Env("DNNL_MAX_CPU_ISA").empty())
    ::setenv("ONEDNN_MAX_CPU_ISA", onednn, 1);
}

}  // namespace hddnet
