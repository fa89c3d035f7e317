// --image_list_path files: names checked against a fixed image folder (absolute names,
// '..', duplicates, missing files, blank lines, comments, odd bytes).
#include <filesystem>

#include "fuzz_util.h"
#include "image/image_list.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace hddnet;
  namespace fs = std::filesystem;
  static const std::string images = [] {
    const std::string d = fuzz::ScratchDir() + "/images";
    fs::create_directories(d + "/sub");
    for (const char* name : {"a.jpg", "b.png", "sub/c.JPG"}) fuzz::WriteInput("images/" + std::string(name), nullptr, 0);
    return d;
  }();
  const std::string list = fuzz::WriteInput("list.txt", data, size);
  fuzz::Tolerating([&] {
    for (const std::string& name : ListImages(images, list)) {
      // Whatever the list says, an accepted name is a file inside the image folder.
      const fs::path p = fs::weakly_canonical(fs::path(images) / name);
      const std::string s = p.string();
      if (s.compare(0, images.size(), images) != 0 || !fs::is_regular_file(p)) __builtin_trap();
    }
  });
  return 0;
}
