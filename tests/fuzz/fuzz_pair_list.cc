// --match_list_path files ("name1 name2" per line) against a database of three images.
#include "database/database.h"
#include "fuzz_util.h"
#include "pairing/pairing.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace hddnet;
  static const std::unique_ptr<Database> db = [] {
    auto d = Database::Open(fuzz::ScratchDir() + "/pairs.db");
    if (d->NumImages() == 0) {
      Camera camera;
      camera.width = 10;
      camera.height = 10;
      camera.params = {10, 10, 5, 5};  // PINHOLE: fx, fy, cx, cy
      const camera_t id = d->WriteCamera(camera);
      for (const char* name : {"a.jpg", "b.jpg", "sub/c.jpg"}) {
        ImageRecord image;
        image.name = name;
        image.camera_id = id;
        d->WriteImage(image);
      }
    }
    return d;
  }();
  const std::string list = fuzz::WriteInput("pairs.txt", data, size);
  fuzz::Tolerating([&] {
    const PairList pairs = ReadPairList(list, *db);
    for (const auto& [a, b] : pairs.pairs) {
      if (a == b || !db->ExistsImage(a) || !db->ExistsImage(b)) __builtin_trap();
    }
  });
  return 0;
}
