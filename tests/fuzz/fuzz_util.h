#pragma once
// Shared by the libFuzzer targets: a per-process scratch folder in /dev/shm (readers
// that take a path get one file written per input) and the exception policy: an Error
// or another std::exception is the reader doing its job; crashes, sanitizer reports,
// hangs and runaway memory are what the fuzzer looks for.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

namespace hddnet::fuzz {

inline const std::string& ScratchDir() {
  static const std::string dir = [] {
    const std::string base = std::filesystem::exists("/dev/shm") ? "/dev/shm" : "/tmp";
    const std::string d = base + "/hddnet_fuzz_" + std::to_string(::getpid());
    std::filesystem::create_directories(d);
    return d;
  }();
  return dir;
}

inline std::string WriteInput(const std::string& name, const uint8_t* data, size_t size) {
  const std::string path = ScratchDir() + "/" + name;
  std::ofstream(path, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  return path;
}

template <typename F>
void Tolerating(F&& f) {
  try {
    f();
  } catch (const std::exception&) {
  }
}

}  // namespace hddnet::fuzz
