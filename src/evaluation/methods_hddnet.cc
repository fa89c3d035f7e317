// The `hddnet` evaluation method, in its own file: it is the only one that needs
// the HDD-Net extractor (and with it LibTorch), and it is built only when
// hddnet_features is (see CMakeLists.txt).
#include <algorithm>
#include <map>
#include <opencv2/imgcodecs.hpp>

#include "evaluation/methods.h"
#include "features/extractor.h"
#include "nets/model_file.h"
#include "util/error.h"

namespace hddnet {
namespace {

class HDDNetMethod : public LocalFeatureMethod {
 public:
  explicit HDDNetMethod(const HDDNetMethodOptions& options) : options_(options) {
    // Fail early (bad path, untrained model refused) rather than at the first image.
    try {
      Get(1);
    } catch (const Error& e) {
      throw Error(Msg("method hddnet: ", e.what(),
                      " (hddnet_eval options: --model_path, --allow_untrained_model)"));
    }
  }

  // An untrained model's numbers must never pass for HDD-Net's: label them.
  std::string name() const override {
    return extractors_.begin()->second->model_info().IsTrained() ? "hddnet" : "hddnet-UNTRAINED";
  }
  std::string description() const override {
    const auto& extractor = *extractors_.begin()->second;
    const nets::ModelFileInfo& info = extractor.model_info();
    return Msg("HDD-Net FeatureExtractor, model '", info.path, "' (hash ", info.hash, ", ",
               info.IsTrained() ? "trained" : "UNTRAINED: random weights", "), descriptor ",
               extractor.descriptor_type(), options_.single_scale ? ", single scale" : "");
  }

  void Extract(const std::string& image_path, int max_features, FeatureKeypoints* keypoints,
               FeatureDescriptors* descriptors) override {
    HDDNET_CHECK(max_features >= 1, "hddnet: the budget must be >= 1, got ", max_features);
    const auto& bs = options_.budgets;
    const bool shared = std::find(bs.begin(), bs.end(), max_features) != bs.end();
    // One network run per image for all budgets; each result is handed out once.
    const auto key = std::make_pair(image_path, max_features);
    auto it = cache_.find(key);
    if (it == cache_.end()) {
      const cv::Mat gray8 = cv::imread(image_path, cv::IMREAD_GRAYSCALE);
      HDDNET_CHECK(!gray8.empty(), "hddnet: cannot read image '", image_path, "'");
      cv::Mat gray;
      gray8.convertTo(gray, CV_32F, 1.0 / 255.0);
      if (!shared) {
        Get(max_features).Extract(gray, cv::Mat(), keypoints, descriptors);
        return;
      }
      std::vector<FeatureKeypoints> k;
      std::vector<FeatureDescriptors> d;
      Get(*std::max_element(bs.begin(), bs.end())).ExtractBudgets(gray, cv::Mat(), bs, &k, &d);
      for (size_t i = 0; i < bs.size(); ++i)
        cache_[std::make_pair(image_path, bs[i])] = {std::move(k[i]), std::move(d[i])};
      it = cache_.find(key);
    }
    *keypoints = std::move(it->second.first);
    *descriptors = std::move(it->second.second);
    cache_.erase(it);
  }

 private:
  // One extractor per budget: the per-level quotas depend on it, so the top 100 of
  // a 1000-point extraction is not what a 100-point extraction returns.
  FeatureExtractor& Get(int max_features) {
    auto it = extractors_.find(max_features);
    if (it == extractors_.end()) {
      HDDNetExtractionOptions o;
      o.max_num_features = max_features;
      o.model_path = options_.model_path;
      o.num_threads = options_.num_threads;
      o.allow_untrained_model = options_.allow_untrained_model;
      o.single_scale = options_.single_scale;
      o.Check();
      it = extractors_.emplace(max_features, FeatureExtractor::Create(o)).first;
    }
    return *it->second;
  }

  HDDNetMethodOptions options_;
  std::map<int, std::unique_ptr<FeatureExtractor>> extractors_;
  std::map<std::pair<std::string, int>, std::pair<FeatureKeypoints, FeatureDescriptors>> cache_;
};

}  // namespace

bool HaveHDDNetMethod() { return true; }

std::unique_ptr<LocalFeatureMethod> CreateHDDNetMethod(const HDDNetMethodOptions& options) {
  return std::make_unique<HDDNetMethod>(options);
}

}  // namespace hddnet
