#include "util/cpu_isa.h"

#include <gtest/gtest.h>

#include <string>

#include "util/error.h"

namespace hddnet {
namespace {

TEST(CpuIsa, CapParsesTheFourLevelsAndRefusesOthers) {
  EXPECT_EQ(ParseIsaCap("", CpuIsa::kAvx512Bf16), CpuIsa::kAvx512Bf16);
  EXPECT_EQ(ParseIsaCap("native", CpuIsa::kAvx512Bf16), CpuIsa::kAvx512Bf16);
  EXPECT_EQ(ParseIsaCap("generic", CpuIsa::kAvx512Bf16), CpuIsa::kGeneric);
  EXPECT_EQ(ParseIsaCap("AVX2", CpuIsa::kAvx512Bf16), CpuIsa::kAvx2);
  EXPECT_EQ(ParseIsaCap("avx512", CpuIsa::kAvx512Bf16), CpuIsa::kAvx512);
  EXPECT_EQ(ParseIsaCap("avx512_bf16", CpuIsa::kGeneric), CpuIsa::kAvx512Bf16);
  try {
    ParseIsaCap("sse4", CpuIsa::kAvx512Bf16);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("HDDNET_MAX_ISA"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("sse4"), std::string::npos) << e.what();
  }
}

TEST(CpuIsa, TheCapNeverRaisesTheCpusLevel) {
  EXPECT_EQ(CappedIsa(CpuIsa::kAvx512Bf16, "avx2"), CpuIsa::kAvx2);
  EXPECT_EQ(CappedIsa(CpuIsa::kAvx512Bf16, ""), CpuIsa::kAvx512Bf16);
  EXPECT_EQ(CappedIsa(CpuIsa::kAvx2, "avx512_bf16"), CpuIsa::kAvx2);
  EXPECT_EQ(CappedIsa(CpuIsa::kAvx512, "generic"), CpuIsa::kGeneric);
  // This process: at most what the CPU has.
  EXPECT_LE(static_cast<int>(MaxCpuIsa()), static_cast<int>(DetectedCpuIsa()));
}

// The bug of issue 31: oneDNN capped at AVX2 while "precision auto" still chose bf16 from the
// CPU flags, and every image failed ("could not create a primitive descriptor iterator").
TEST(CpuIsa, OneDnnCapsBelowBf16RuleOutBf16) {
  for (const char* below : {"SSE41", "AVX", "AVX2", "avx2_vnni", "AVX512_CORE", "AVX512_CORE_VNNI"})
    EXPECT_FALSE(OneDnnCapAllowsBf16(below)) << below;
  for (const char* at : {"", "ALL", "default", "AVX512_CORE_BF16", "AVX512_CORE_AMX", "AVX512_CORE_FP16"})
    EXPECT_TRUE(OneDnnCapAllowsBf16(at)) << at;
}

TEST(CpuIsa, NamesRoundTrip) {
  for (const CpuIsa isa : {CpuIsa::kGeneric, CpuIsa::kAvx2, CpuIsa::kAvx512, CpuIsa::kAvx512Bf16})
    EXPECT_EQ(ParseIsaCap(CpuIsaName(isa), CpuIsa::kGeneric), isa);
}

}  // namespace
}  // namespace hddnet
