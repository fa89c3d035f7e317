// Writes the fuzzers' seed corpora: small images from OpenCV's own encoders (8- and
// 16-bit, gray and colour, 1x1, every format we read), model files (a small one from
// the format's encoder and the head of a real model), and list and parameter files.
// Usage: make_fuzz_seeds OUTPUT_DIR [REAL_MODEL_FILE]
#include <opencv2/imgcodecs.hpp>

#include <filesystem>
#include <iostream>
#include <random>

#include "nets/model_format.h"
#include "util/misc.h"

namespace fs = std::filesystem;
using namespace hddnet;

namespace {

cv::Mat Pattern(int rows, int cols, int type) {
  cv::Mat m(rows, cols, type);
  std::mt19937 rng(7);
  cv::randu(m, 0, CV_MAT_DEPTH(type) == CV_16U ? 65535 : 255);
  return m;
}

void Write(const fs::path& dir, const std::string& name, const std::string& bytes) {
  fs::create_directories(dir);
  WriteFileAtomic((dir / name).string(), bytes);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::cerr << "usage: make_fuzz_seeds OUTPUT_DIR [REAL_MODEL_FILE]\n";
    return 2;
  }
  const fs::path out = argv[1];
  const fs::path images = out / "image_reader";
  fs::create_directories(images);
  struct Case {
    const char* name;
    int rows, cols, type;
  };
  for (const Case& c : {Case{"gray.jpg", 13, 17, CV_8UC1}, Case{"colour.jpg", 12, 16, CV_8UC3},
                        Case{"gray.png", 13, 17, CV_8UC1}, Case{"rgba.png", 9, 7, CV_8UC4},
                        Case{"deep.png", 8, 8, CV_16UC1}, Case{"one.png", 1, 1, CV_8UC1},
                        Case{"gray.pgm", 13, 17, CV_8UC1}, Case{"deep.pgm", 5, 6, CV_16UC1},
                        Case{"colour.ppm", 6, 5, CV_8UC3}, Case{"gray.bmp", 7, 9, CV_8UC1},
                        Case{"colour.tif", 6, 7, CV_8UC3}, Case{"deep.tif", 4, 4, CV_16UC1},
                        Case{"colour.webp", 8, 8, CV_8UC3}, Case{"strip.png", 1, 300, CV_8UC1}}) {
    if (!cv::imwrite((images / c.name).string(), Pattern(c.rows, c.cols, c.type)))
      std::cerr << "warning: OpenCV cannot write " << c.name << "\n";
  }

  const nets::ModelConfig config = nets::ModelConfig::Release();
  std::vector<float> values = {0.5f, -1.0f, 2.0f, 0.0f, 1e-3f, 7.0f};
  std::vector<nets::ModelFileTensor> tensors(2);
  tensors[0].name = "detector.conv.weight";
  tensors[0].shape = {2, 3};
  tensors[0].data = values.data();
  tensors[1].name = "descriptor.bias";
  tensors[1].shape = {1};
  tensors[1].data = values.data();
  Write(out / "model_file", "small.hddnet",
        nets::EncodeModelFile(config, {{"training_steps", "10"}, {"name", "seed"}}, tensors));
  Write(out / "model_file", "no_tensors.hddnet", nets::EncodeModelFile(config, {}, {}));
  if (argc > 2 && fs::exists(argv[2])) {
    // The head of a real model: configuration, metadata and the first tensors.
    Write(out / "model_file", "real_head.hddnet", ReadFileToString(argv[2]).substr(0, 16384));
  }

  Write(out / "image_list", "plain.txt", "a.jpg\nb.png\n# comment\n\n  sub/c.JPG  \n");
  Write(out / "image_list", "bad.txt", "../a.jpg\n/abs/a.jpg\na.jpg\na.jpg\nmissing.jpg\n");
  Write(out / "pair_list", "plain.txt", "a.jpg b.jpg\nb.jpg sub/c.jpg\n# x\n\na.jpg sub/c.jpg\n");
  Write(out / "pair_list", "bad.txt", "a.jpg a.jpg\na.jpg\nmissing.jpg b.jpg\nb.jpg a.jpg\n");
  Write(out / "camera_params", "model.txt", "SIMPLE_RADIAL");
  Write(out / "camera_params", "params.txt", "1000,500,400,0.01");
  Write(out / "camera_params", "opencv.txt", "800, 810, 320, 240, 0.1, -0.02, 0.001, 0.002");
  Write(out / "camera_params", "odd.txt", "1e308,nan,-inf,,0x10");
  std::cout << "seeds written to " << out << "\n";
  return 0;
}
