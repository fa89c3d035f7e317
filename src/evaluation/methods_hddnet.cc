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
      options_.extraction.Check();
      extractor_ = FeatureExtractor::Create(options_.extraction);
    } catch (const Error& e) {
      throw Error(Msg("method hddnet: ", e.what(),
                      " (hddnet_eval options: --HDDNetExtraction.model_path, --HDDNetExtraction.allow_untrained_model)"));
    }
  }

  // An untrained model's numbers must never pass for HDD-Net's: label them.
  std::string name() const override {
    return extractor_->model_info().IsTrained() ? "hddnet" : "hddnet-UNTRAINED";
  }
  std::string description() const override {
    const nets::ModelFileInfo& info = extractor_->model_info();
    return Msg("HDD-Net FeatureExtractor, model '", info.path, "' (hash ", info.hash, ", ",
               info.IsTrained() ? "trained" : "UNTRAINED: random weights", "), descriptor ",
               extractor_->descriptor_type(), ", ", options_.extraction.SchemeText());
  }

  // The per-level quotas depend on the budget, so the top 100 of a 1000-point extraction
  // is not what a 100-point extraction returns: every budget is extracted as such
  // (ExtractBudgets), but the declared budgets of an image share one network run and are
  // handed out once each from the cache.
  void Extract(const std::string& image_path, int max_features, FeatureKeypoints* keypoints,
               FeatureDescriptors* descriptors) override {
    HDDNET_CHECK(max_features >= 1, "hddnet: the budget must be >= 1, got ", max_features);
    const auto key = std::make_pair(image_path, max_features);
    auto it = cache_.find(key);
    if (it == cache_.end()) {
      const cv::Mat gray8 = cv::imread(image_path, cv::IMREAD_GRAYSCALE);
      HDDNET_CHECK(!gray8.empty(), "hddnet: cannot read image '", image_path, "'");
      cv::Mat gray;
      gray8.convertTo(gray, CV_32F, 1.0 / 255.0);
      const auto& declared = options_.budgets;
      const bool shared =
          std::find(declared.begin(), declared.end(), max_features) != declared.end();
      const std::vector<int> budgets = shared ? declared : std::vector<int>{max_features};
      std::vector<FeatureKeypoints> k;
      std::vector<FeatureDescriptors> d;
      extractor_->ExtractBudgets(gray, cv::Mat(), budgets, &k, &d);
      for (size_t i = 0; i < budgets.size(); ++i)
        cache_[std::make_pair(image_path, budgets[i])] = {std::move(k[i]), std::move(d[i])};
      it = cache_.find(key);
    }
    *keypoints = std::move(it->second.first);
    *descriptors = std::move(it->second.second);
    cache_.erase(it);
  }

 private:
  HDDNetMethodOptions options_;
  std::unique_ptr<FeatureExtractor> extractor_;  // any budget: ExtractBudgets
  std::map<std::pair<std::string, int>, std::pair<FeatureKeypoints, FeatureDescriptors>> cache_;
};

}  // namespace

bool HaveHDDNetMethod() { return true; }

std::unique_ptr<LocalFeatureMethod> CreateHDDNetMethod(const HDDNetMethodOptions& options) {
  return std::make_unique<HDDNetMethod>(options);
}

}  // namespace hddnet
