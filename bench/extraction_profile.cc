// Where extraction's time goes, per stage and per operator, on one image at a given size.
// For bench/ only: runs FeatureExtractor::Extract warm (after one untimed call), reports
// the wall time of each repetition, the process's peak RSS, and one profiled repetition
// folded by the `hddnet::extract.*` scopes and by LibTorch operator.
//
// Usage: hddnet_extraction_profile --image FILE [--width 1600 --height 1200] [--repeat 3]
//        [--profile 1] [--HDDNetExtraction.<option> value ...] (feature_extractor's)
#include <algorithm>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "colmap_plugin/option_manager.h"
#include "features/extractor.h"
#include "image/bitmap.h"
#include "training/op_profile.h"
#include "util/allocator.h"
#include "util/error.h"
#include "util/timer.h"

int main(int argc, char** argv) {
  using namespace hddnet;
  ConfigureAllocatorForLargeTensors();
  std::string image_path;
  int width = 1600, height = 1200, repeat = 3;
  bool profile = true;
  std::string write_image;
  HDDNetExtractionOptions e;
  OptionManager opts("extraction_profile");
  opts.AddRequired("image", &image_path, "image file (resized to width x height)");
  opts.Add("width", &width, "width the image is resized to (0: as it is)");
  opts.Add("height", &height, "height the image is resized to (0: as it is)");
  opts.Add("repeat", &repeat, "timed repetitions after one warm-up");
  opts.AddBool("profile", &profile, "one more repetition under the operator profiler");
  opts.Add("write_image", &write_image,
           "write the resized grey image here (8-bit PNG, for COLMAP SIFT on the same pixels) "
           "and exit");
  int exit_code = 0;
  try {
    opts.AddExtractionOptions(argc, argv, &e);
    if (!opts.Parse(argc, argv, &exit_code)) return exit_code;
    cv::Mat gray = ToGrayFloat(ReadBitmap(image_path));
    if (width > 0 && height > 0) cv::resize(gray, gray, cv::Size(width, height), 0, 0, cv::INTER_AREA);
    if (!write_image.empty()) {
      cv::Mat out;
      gray.convertTo(out, CV_8U, 255.0);
      HDDNET_CHECK(cv::imwrite(write_image, out), "cannot write '", write_image, "'");
      return 0;
    }
    auto extractor = FeatureExtractor::Create(e);
    FeatureKeypoints k;
    FeatureDescriptors d;
    Timer warm;
    extractor->Extract(gray, cv::Mat(), &k, &d);
    std::cout << "image " << gray.cols << "x" << gray.rows << ", " << k.size()
              << " keypoints; warm-up " << warm.ElapsedSeconds() << " s\n";
    std::vector<double> times;
    for (int r = 0; r < repeat; ++r) {
      Timer t;
      extractor->Extract(gray, cv::Mat(), &k, &d);
      times.push_back(t.ElapsedSeconds());
      std::cout << "repetition " << r + 1 << ": " << times.back() << " s\n";
    }
    std::sort(times.begin(), times.end());
    if (!times.empty())
      std::cout << "best " << times.front() << " s, median " << times[times.size() / 2]
                << " s; peak RSS " << PeakRssBytes() / (1 << 20) << " MiB\n";
    if (profile) {
      auto p = training::ProfileOps([&] { extractor->Extract(gray, cv::Mat(), &k, &d); });
      std::cout << "\n" << p.ToMarkdown(30);
    }
  } catch (const std::exception& ex) {
    std::cerr << "ERROR: " << ex.what() << "\n";
    return 1;
  }
  return 0;
}
