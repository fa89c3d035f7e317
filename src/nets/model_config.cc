#include "nets/model_config.h"

#include <cmath>
#include <iomanip>
#include <map>
#include <sstream>

#include "util/error.h"
#include "util/misc.h"

namespace hddnet::nets {

std::string DescriptorVariantName(DescriptorVariant v) {
  return v == DescriptorVariant::kPaper ? "paper" : "release";
}

DescriptorVariant DescriptorVariantFromName(const std::string& name) {
  if (name == "release") return DescriptorVariant::kRelease;
  if (name == "paper") return DescriptorVariant::kPaper;
  throw Error(Msg("unknown descriptor variant '", name, "' (expected 'release' or 'paper')"));
}

void DetectorConfig::Check() const {
  HDDNET_CHECK(num_filters > 0, "detector.num_filters must be > 0");
  HDDNET_CHECK(num_blocks > 0, "detector.num_blocks must be > 0");
  HDDNET_CHECK(num_levels > 0, "detector.num_levels must be > 0");
  HDDNET_CHECK(level_factor > 1.0, "detector.level_factor must be > 1");
  HDDNET_CHECK(kernel_size > 0 && kernel_size % 2 == 1, "detector.kernel_size must be odd");
  HDDNET_CHECK(local_norm_size > 0 && local_norm_size % 2 == 1,
               "detector.local_norm_size must be odd");
  HDDNET_CHECK(bn_eps > 0, "detector.bn_eps must be > 0");
}

DescriptorConfig DescriptorConfig::Release() { return DescriptorConfig(); }

DescriptorConfig DescriptorConfig::Paper() {
  DescriptorConfig c;
  c.variant = DescriptorVariant::kPaper;
  c.dim = 256;
  c.num_orientations = 16;
  c.pool_size = 3;
  c.pool_stride = 2;
  // The paper fuses the upsampled levels with a single final convolution.
  c.fusion_channels = {};
  return c;
}

int DescriptorConfig::NumHandcraftedChannels() const {
  if (variant == DescriptorVariant::kRelease) {
    // 5 responses [f, g*f, f^2, f+, f-] per group of pool_size rotations.
    return (num_orientations / pool_size) * 5;
  }
  // [h, h+, -h-] per pooled orientation.
  return (num_orientations / pool_stride) * 3;
}

void DescriptorConfig::Check() const {
  HDDNET_CHECK(dim > 0, "descriptor.dim must be > 0");
  HDDNET_CHECK(num_levels > 0, "descriptor.num_levels must be > 0");
  HDDNET_CHECK(level_factor > 1.0, "descriptor.level_factor must be > 1");
  HDDNET_CHECK(level_sigma > 0, "descriptor.level_sigma must be > 0");
  HDDNET_CHECK(local_norm_size > 0 && local_norm_size % 2 == 1,
               "descriptor.local_norm_size must be odd");
  HDDNET_CHECK(hc_kernel_size >= 3 && hc_kernel_size % 2 == 1,
               "descriptor.hc_kernel_size must be odd and >= 3");
  HDDNET_CHECK(pool_size > 0 && pool_stride > 0, "descriptor pooling sizes must be > 0");
  if (variant == DescriptorVariant::kRelease) {
    // Rotations span 180 deg; 90-degree exactness needs a multiple of 2 groups.
    HDDNET_CHECK(num_orientations % pool_size == 0 && num_orientations % 2 == 0,
                 "descriptor.num_orientations must be a multiple of pool_size and even");
    HDDNET_CHECK(pool_stride == pool_size, "release descriptor pools non-overlapping groups");
  } else {
    // Rotations span 360 deg; 90-degree exactness needs a multiple of 4.
    HDDNET_CHECK(num_orientations % 4 == 0, "paper descriptor: num_orientations % 4 == 0");
    HDDNET_CHECK(num_orientations % pool_stride == 0,
                 "paper descriptor: num_orientations must be a multiple of pool_stride");
    HDDNET_CHECK(gabor_sigma > 0 && gabor_lambda > 0 && gabor_gamma > 0,
                 "paper descriptor: Gabor parameters must be > 0");
  }
  HDDNET_CHECK(trunk_channels.size() == 6, "descriptor.trunk_channels needs 6 entries");
  for (int c : trunk_channels) HDDNET_CHECK(c > 0, "descriptor.trunk_channels must be > 0");
  for (int c : fusion_channels) HDDNET_CHECK(c > 0, "descriptor.fusion_channels must be > 0");
  HDDNET_CHECK(bn_eps > 0, "descriptor.bn_eps must be > 0");
}

ModelConfig ModelConfig::Release() { return ModelConfig(); }

ModelConfig ModelConfig::Paper() {
  ModelConfig c;
  c.descriptor = DescriptorConfig::Paper();
  return c;
}

void ModelConfig::Check() const {
  detector.Check();
  descriptor.Check();
}

namespace {

std::string JoinInts(const std::vector<int>& v) {
  std::ostringstream os;
  for (size_t i = 0; i < v.size(); ++i) os << (i ? "," : "") << v[i];
  return os.str();
}

std::string D(double v) {
  std::ostringstream os;
  os << std::setprecision(17) << v;
  return os.str();
}

}  // namespace

std::string ModelConfig::ToText() const {
  std::ostringstream os;
  const auto& d = detector;
  const auto& s = descriptor;
  os << "detector.num_filters = " << d.num_filters << "\n"
     << "detector.num_blocks = " << d.num_blocks << "\n"
     << "detector.num_levels = " << d.num_levels << "\n"
     << "detector.level_factor = " << D(d.level_factor) << "\n"
     << "detector.kernel_size = " << d.kernel_size << "\n"
     << "detector.local_norm_size = " << d.local_norm_size << "\n"
     << "detector.bn_eps = " << D(d.bn_eps) << "\n"
     << "descriptor.variant = " << DescriptorVariantName(s.variant) << "\n"
     << "descriptor.dim = " << s.dim << "\n"
     << "descriptor.num_levels = " << s.num_levels << "\n"
     << "descriptor.level_factor = " << D(s.level_factor) << "\n"
     << "descriptor.level_sigma = " << D(s.level_sigma) << "\n"
     << "descriptor.local_norm_size = " << s.local_norm_size << "\n"
     << "descriptor.local_norm_clip = " << D(s.local_norm_clip) << "\n"
     << "descriptor.hc_kernel_size = " << s.hc_kernel_size << "\n"
     << "descriptor.num_orientations = " << s.num_orientations << "\n"
     << "descriptor.pool_size = " << s.pool_size << "\n"
     << "descriptor.pool_stride = " << s.pool_stride << "\n"
     << "descriptor.gabor_sigma = " << D(s.gabor_sigma) << "\n"
     << "descriptor.gabor_lambda = " << D(s.gabor_lambda) << "\n"
     << "descriptor.gabor_gamma = " << D(s.gabor_gamma) << "\n"
     << "descriptor.trunk_channels = " << JoinInts(s.trunk_channels) << "\n"
     << "descriptor.fusion_channels = " << JoinInts(s.fusion_channels) << "\n"
     << "descriptor.bn_eps = " << D(s.bn_eps) << "\n";
  return os.str();
}

ModelConfig ModelConfig::FromText(const std::string& text) {
  std::map<std::string, std::string> kv;
  for (const auto& raw : Split(text, '\n')) {
    const std::string line = Trim(raw);
    if (line.empty() || line[0] == '#') continue;
    const auto eq = line.find('=');
    HDDNET_CHECK(eq != std::string::npos, "model configuration: bad line '", line, "'");
    kv[Trim(line.substr(0, eq))] = Trim(line.substr(eq + 1));
  }
  ModelConfig c;
  auto take = [&](const std::string& key) -> std::string {
    auto it = kv.find(key);
    HDDNET_CHECK(it != kv.end(), "model configuration: missing key '", key, "'");
    std::string v = it->second;
    kv.erase(it);
    return v;
  };
  auto i = [&](const std::string& key) { return ParseIntList(take(key), key).at(0); };
  auto f = [&](const std::string& key) { return ParseDoubleList(take(key), key).at(0); };
  auto& d = c.detector;
  d.num_filters = i("detector.num_filters");
  d.num_blocks = i("detector.num_blocks");
  d.num_levels = i("detector.num_levels");
  d.level_factor = f("detector.level_factor");
  d.kernel_size = i("detector.kernel_size");
  d.local_norm_size = i("detector.local_norm_size");
  d.bn_eps = f("detector.bn_eps");
  auto& s = c.descriptor;
  s.variant = DescriptorVariantFromName(take("descriptor.variant"));
  s.dim = i("descriptor.dim");
  s.num_levels = i("descriptor.num_levels");
  s.level_factor = f("descriptor.level_factor");
  s.level_sigma = f("descriptor.level_sigma");
  s.local_norm_size = i("descriptor.local_norm_size");
  s.local_norm_clip = f("descriptor.local_norm_clip");
  s.hc_kernel_size = i("descriptor.hc_kernel_size");
  s.num_orientations = i("descriptor.num_orientations");
  s.pool_size = i("descriptor.pool_size");
  s.pool_stride = i("descriptor.pool_stride");
  s.gabor_sigma = f("descriptor.gabor_sigma");
  s.gabor_lambda = f("descriptor.gabor_lambda");
  s.gabor_gamma = f("descriptor.gabor_gamma");
  s.trunk_channels = ParseIntList(take("descriptor.trunk_channels"), "descriptor.trunk_channels");
  s.fusion_channels =
      ParseIntList(take("descriptor.fusion_channels"), "descriptor.fusion_channels");
  s.bn_eps = f("descriptor.bn_eps");
  HDDNET_CHECK(kv.empty(), "model configuration: unknown key '", kv.begin()->first, "'");
  c.Check();
  return c;
}

}  // namespace hddnet::nets
