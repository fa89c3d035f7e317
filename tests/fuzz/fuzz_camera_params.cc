// --ImageReader.camera_model and --ImageReader.camera_params: a model name, then the
// comma-separated parameters for every camera model.
#include "fuzz_util.h"
#include "image/camera_models.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace hddnet;
  const std::string text(reinterpret_cast<const char*>(data), size);
  fuzz::Tolerating([&] { CameraModelNameToId(text); });
  for (int model = -1; model <= 11; ++model) {
    fuzz::Tolerating([&] { ParseCameraParams(model, text); });
  }
  return 0;
}
