// The model-file parser. Each input is parsed as it is and, so that the fuzzer gets past
// the checksum into the configuration and tensor table, with its last 8 bytes replaced
// by the right checksum.
#include <cstring>

#include "fuzz_util.h"
#include "nets/model_format.h"
#include "util/hash.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace hddnet;
  std::string bytes(reinterpret_cast<const char*>(data), size);
  auto parse = [](const std::string& b) {
    fuzz::Tolerating([&] {
      const nets::ModelFileContents c = nets::ParseModelFile("fuzz.hddnet", b);
      for (const auto& t : c.tensors) {
        // Every tensor the parser accepts must lie inside the file's body.
        if (t.offset > b.size() || t.NumElements() * sizeof(float) > b.size() - t.offset)
          __builtin_trap();
      }
      c.info.UntrainedParts();
    });
  };
  parse(bytes);
  if (bytes.size() >= 8) {
    Fnv1a64 h;
    h.Update(bytes.data(), bytes.size() - 8);
    const uint64_t digest = h.Digest();
    std::memcpy(&bytes[bytes.size() - 8], &digest, 8);
    parse(bytes);
  }
  return 0;
}
