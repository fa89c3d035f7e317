#include "nets/model_file.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "test_images.h"
#include "util/error.h"
#include "util/hash.h"
#include "util/misc.h"

namespace hddnet::nets {
namespace {

std::string TmpDir() {
  const std::string d = HDDNET_TEST_TMP_DIR "/model_file";
  std::filesystem::create_directories(d);
  return d;
}

void ExpectErrorContaining(const std::string& path, const std::string& needle) {
  try {
    LoadModelFile(path);
    FAIL() << "no error for " << path;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
}

TEST(ModelFile, RoundTripGivesIdenticalOutputs) {
  torch::NoGradGuard g;
  for (const auto& cfg : {ModelConfig::Release(), ModelConfig::Paper()}) {
    HDDNet a(cfg);
    a->train();
    a->detector->forward(testing::SmoothNoise(40, 40, 1));  // move BN statistics
    a->eval();
    const std::string path = TmpDir() + "/m_" + DescriptorVariantName(cfg.descriptor.variant) + ".hddnet";
    SaveModelFile(path, a, {{"training_steps", "12"}, {"name", "test\nmodel"}});
    ModelFileInfo info;
    HDDNet b = LoadModelFile(path, &info);
    b->eval();
    EXPECT_EQ(info.config.ToText(), cfg.ToText());
    EXPECT_EQ(info.metadata.at("name"), "test\nmodel");
    EXPECT_TRUE(info.IsTrained());
    EXPECT_EQ(info.hash.size(), 16u);
    auto x = testing::SmoothNoise(48, 48, 2);
    EXPECT_TRUE(torch::equal(a->detector->forward(x), b->detector->forward(x)));
    EXPECT_TRUE(torch::equal(a->descriptor->forward(x), b->descriptor->forward(x)));
  }
}

TEST(ModelFile, RejectsTruncatedVersionedAndForeignFiles) {
  HDDNet a(ModelConfig::Release());
  const std::string path = TmpDir() + "/good.hddnet";
  SaveModelFile(path, a, {});
  EXPECT_FALSE(ReadModelFileInfo(path).IsTrained());
  // A detector-only stage leaves the descriptor untrained.
  const std::string partial = TmpDir() + "/detector_only.hddnet";
  SaveModelFile(partial, a, {{"training_steps", "100"}, {"trained_parts", "detector"}});
  EXPECT_FALSE(ReadModelFileInfo(partial).IsTrained());
  EXPECT_EQ(ReadModelFileInfo(partial).UntrainedParts(), "descriptor");
  SaveModelFile(partial, a, {{"training_steps", "100"}, {"trained_parts", "detector,descriptor"}});
  EXPECT_TRUE(ReadModelFileInfo(partial).IsTrained());
  const std::string bytes = ReadFileToString(path);

  const std::string truncated = TmpDir() + "/truncated.hddnet";
  WriteFileAtomic(truncated, bytes.substr(0, bytes.size() / 2));
  ExpectErrorContaining(truncated, "truncated");

  std::string v2 = bytes;
  v2[8] = 2;  // format version field
  const std::string version = TmpDir() + "/v2.hddnet";
  WriteFileAtomic(version, v2);
  ExpectErrorContaining(version, "format version 2");

  const std::string foreign = TmpDir() + "/foreign.hddnet";
  WriteFileAtomic(foreign, "PK\x03\x04 not a model");
  ExpectErrorContaining(foreign, "not an HDD-Net model file");

  std::string flipped = bytes;
  flipped[bytes.size() / 2] ^= 0x40;
  const std::string corrupt = TmpDir() + "/corrupt.hddnet";
  WriteFileAtomic(corrupt, flipped);
  ExpectErrorContaining(corrupt, "checksum");

  ExpectErrorContaining(TmpDir() + "/missing.hddnet", "cannot open");
}

// A file whose tensors do not fit its configuration text is rejected: write a paper
// model's tensors under a release configuration (checksum recomputed, so only the
// configuration check can catch it).
TEST(ModelFile, RejectsTensorsThatDoNotMatchTheConfiguration) {
  HDDNet paper(ModelConfig::Paper());
  const std::string path = TmpDir() + "/mismatch.hddnet";
  SaveModelFile(path, paper, {});
  std::string bytes = ReadFileToString(path);
  const std::string from = "descriptor.variant = paper", to = "descriptor.variant = release";
  ASSERT_NE(bytes.find(from), std::string::npos);
  // Same-length-preserving edit is not possible ("paper" vs "release"), so rebuild the
  // config string with its length prefix.
  const std::string paper_text = ModelConfig::Paper().ToText();
  auto release_like = ModelConfig::Paper();
  release_like.descriptor.variant = DescriptorVariant::kRelease;
  release_like.descriptor.num_orientations = 40;
  release_like.descriptor.pool_size = 5;
  release_like.descriptor.pool_stride = 5;
  const std::string new_text = release_like.ToText();
  const size_t at = bytes.find(paper_text);
  ASSERT_NE(at, std::string::npos);
  uint64_t len = new_text.size();
  bytes.replace(at - 8, 8 + paper_text.size(),
                std::string(reinterpret_cast<const char*>(&len), 8) + new_text);
  // Recompute the trailing checksum.
  bytes.resize(bytes.size() - 8);
  Fnv1a64 h;
  h.Update(bytes.data(), bytes.size());
  const uint64_t d = h.Digest();
  bytes.append(reinterpret_cast<const char*>(&d), 8);
  WriteFileAtomic(path, bytes);
  ExpectErrorContaining(path, "does not match its configuration");
}

// The model the extractor loads by default (models/hddnet_default.hddnet, committed):
// valid, trained in every part, and saying what it was trained on and under which terms.
TEST(ShippedModel, DefaultModelIsTrainedAndNamesItsDataAndLicence) {
  const std::string path = FindDefaultModelFile(kDefaultModelFileName);
  if (path.empty()) GTEST_SKIP() << "no default model in this checkout";
  ModelFileInfo info;
  HDDNet model = LoadModelFile(path, &info);
  EXPECT_TRUE(info.IsTrained()) << path;
  EXPECT_EQ(info.UntrainedParts(), "") << path;
  EXPECT_GT(std::stoll(info.metadata.at("training_steps")), 0);
  EXPECT_FALSE(info.metadata["training_data"].empty());
  EXPECT_NE(info.metadata["licence"].find("non-commercial"), std::string::npos);
  torch::NoGradGuard g;
  model->eval();
  auto x = testing::SmoothNoise(64, 64, 3);
  auto score = model->detector->forward(x);
  EXPECT_TRUE(torch::isfinite(score).all().item<bool>());
  EXPECT_GT(score.max().item<float>(), 0.f);  // a trained detector responds to texture
}

}  // namespace
}  // namespace hddnet::nets
