// Extracts HDD-Net features from one image with the installed library, as COLMAP's own
// extractors are called, and prints the strongest keypoints.
//   extract_features <image> [max_num_features]
#include <cstdlib>
#include <iostream>

#include <hddnet/features/extractor.h>
#include <hddnet/image/bitmap.h>
#include <hddnet/package/version.h>
#include <hddnet/util/error.h>

int main(int argc, char** argv) {
  if (argc < 2) {
    std::cerr << "usage: extract_features <image> [max_num_features]\n";
    return 2;
  }
  try {
    hddnet::HDDNetExtractionOptions options;
    options.model_path = HDDNET_DEFAULT_MODEL;
    options.num_threads = 2;
    if (argc > 2) options.max_num_features = std::atoi(argv[2]);
    options.Check();
    auto extractor = hddnet::FeatureExtractor::Create(options);

    const hddnet::Bitmap bitmap = hddnet::ReadBitmap(argv[1]);
    hddnet::FeatureKeypoints keypoints;
    hddnet::FeatureDescriptors descriptors;
    extractor->Extract(hddnet::ToGrayFloat(bitmap), cv::Mat(), &keypoints, &descriptors);

    std::cout << "hddnet " << hddnet::PackageVersion() << ", " << extractor->descriptor_type()
              << ": " << keypoints.size() << " keypoints, descriptors " << descriptors.rows()
              << " x " << descriptors.cols() << "\n";
    for (size_t i = 0; i < keypoints.size() && i < 3; ++i) {
      std::cout << "  (" << keypoints[i].x << ", " << keypoints[i].y << ") scale "
                << keypoints[i].scale << " score " << keypoints[i].score << "\n";
    }
    return keypoints.empty() ? 1 : 0;
  } catch (const hddnet::Error& e) {
    std::cerr << "Error: " << e.what() << "\n";
    return 1;
  }
}
