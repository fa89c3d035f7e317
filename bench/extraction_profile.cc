// Where extraction's time goes, per stage and per operator, on one image at a given size.
// For bench/ only: runs FeatureExtractor::Extract warm (after one untimed call), reports
// the wall time of each repetition, the process's peak RSS, and one profiled repetition
// folded by the `hddnet::extract.*` scopes and by LibTorch operator.
//
// Also the stages around Extract that feature_extractor runs: decoding the image file
// (ReadBitmap + grey, the file as it is) and writing the features into a new database
// in a temporary folder (one transaction per image: camera, image, keypoints,
// descriptors, hddnet_features row), each best of the repetitions.
//
// Usage: hddnet_extraction_profile --image FILE [--width 1600 --height 1200] [--repeat 3]
//        [--profile 1] [--HDDNetExtraction.<option> value ...] (feature_extractor's)
#include <algorithm>
#include <filesystem>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "colmap_plugin/option_manager.h"
#include "database/database.h"
#include "features/extractor.h"
#include "image/bitmap.h"
#include "training/op_profile.h"
#include "util/cpu_isa.h"
#include "util/allocator.h"
#include "util/error.h"
#include "util/timer.h"

int main(int argc, char** argv) {
  using namespace hddnet;
  ConfigureAllocatorForLargeTensors();
  ApplyIsaCapToLibraries();  // HDDNET_MAX_ISA, before LibTorch's first use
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
    // The stages outside Extract, best of max(repeat, 1).
    double decode = 1e30, write = 1e30;
    const auto dir = std::filesystem::temp_directory_path() /
                     ("hddnet_extraction_profile_" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    {
      auto db = Database::Open((dir / "profile.db").string());
      for (int r = 0; r < std::max(repeat, 1); ++r) {
        Timer td;
        const cv::Mat decoded = ToGrayFloat(ReadBitmap(image_path));
        decode = std::min(decode, td.ElapsedSeconds());
        HDDNET_CHECK(!decoded.empty(), "cannot decode '", image_path, "'");
        Timer tw;
        Database::Transaction txn(db.get());
        Camera camera;
        camera.width = static_cast<uint64_t>(gray.cols);
        camera.height = static_cast<uint64_t>(gray.rows);
        camera.params = {1.2 * gray.cols, gray.cols / 2.0, gray.rows / 2.0};
        camera.model_id = kSimplePinhole;
        ImageRecord image;
        image.name = "image" + std::to_string(r) + ".png";
        image.camera_id = db->WriteCamera(camera);
        const image_t id = db->WriteImage(image);
        db->WriteKeypoints(id, k);
        db->WriteDescriptors(id, d);
        FeatureRecord record;
        record.image_id = id;
        record.descriptor_dim = static_cast<int>(d.cols());
        record.num_keypoints = static_cast<int>(k.size());
        record.created_utc = "2000-01-01T00:00:00Z";
        db->WriteFeatureRecord(record);
        txn.Commit();
        write = std::min(write, tw.ElapsedSeconds());
      }
    }
    std::filesystem::remove_all(dir);
    std::cout << "decode (the file as it is, " << image_path << "): " << decode * 1e3
              << " ms; database write (" << k.size() << " keypoints, " << d.cols()
              << "-d descriptors, one transaction): " << write * 1e3 << " ms\n";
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
