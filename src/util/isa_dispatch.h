#pragma once
// Element-wise kernels compiled for AVX-512, AVX2 and baseline x86-64, picked by
// KernelIsa(): HDDNET_MAX_ISA caps them like the rest (GCC's target_clones picks by the
// CPU's features alone, so an AVX-512 machine never ran, nor tested, their AVX2 code).
//
//   HDDNET_ISA_DISPATCH(Name, NameImpl, (const float* a, int64_t n), (a, n))
//
// defines void Name(const float* a, int64_t n) calling NameImpl (an always_inline function
// whose loops the compiler vectorises for each level) from one copy per level.
#include "util/cpu_isa.h"

#define HDDNET_ISA_DISPATCH(name, impl, params, args)                              \
  __attribute__((target("avx512f"))) void name##Avx512 params { impl args; }      \
  __attribute__((target("avx2"))) void name##Avx2 params { impl args; }           \
  void name##Generic params { impl args; }                                        \
  void name params {                                                              \
    switch (::hddnet::KernelIsa()) {                                            \
      case ::hddnet::CpuIsa::kAvx512: return name##Avx512 args;                   \
      case ::hddnet::CpuIsa::kAvx2: return name##Avx2 args;                       \
      default: return name##Generic args;                                         \
    }                                                                             \
  }
