#include "training/trainer.h"

#include <gtest/gtest.h>

#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <iomanip>
#include <sstream>
#include <thread>
#include <fstream>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "nets/hddnet.h"
#include "nets/model_file.h"
#include "util/cpu_isa.h"
#include "util/error.h"
#include "util/hash.h"
#include "util/misc.h"

#ifdef HDDNET_TRAINING_TEST_WITH_EXTRACTOR
#include "features/extractor.h"
#endif

namespace hddnet::training {
namespace {
namespace fs = std::filesystem;

std::string TmpDir(const std::string& name) {
  const std::string dir = std::string(HDDNET_TEST_TMP_DIR) + "/training_trainer/" + name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// A folder of textured synthetic images: smoothed noise plus a few shapes, so that
// crops have corners and edges at several scales.
std::string ImageFolder(const std::string& name, int n) {
  const std::string dir = TmpDir(name);
  for (int i = 0; i < n; ++i) {
    cv::Mat noise(200, 200, CV_8UC3);
    cv::RNG rng(1000 + i);
    rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
    cv::GaussianBlur(noise, noise, cv::Size(), 2.0);
    cv::normalize(noise, noise, 0, 255, cv::NORM_MINMAX);
    for (int k = 0; k < 12; ++k) {
      const cv::Point c(rng.uniform(10, 190), rng.uniform(10, 190));
      const cv::Scalar col(rng.uniform(0, 255), rng.uniform(0, 255), rng.uniform(0, 255));
      if (k % 2) {
        cv::rectangle(noise, c, c + cv::Point(rng.uniform(8, 30), rng.uniform(8, 30)), col, cv::FILLED);
      } else {
        cv::circle(noise, c, rng.uniform(4, 15), col, cv::FILLED);
      }
    }
    cv::imwrite(dir + "/img" + std::to_string(i) + ".png", noise);
  }
  return dir;
}

// Small and fast: 64 x 64 crops, batch 2, borders and windows that fit.
TrainerOptions TinyOptions(const std::string& data_dir, const std::string& out) {
  Config c = Config::Parse(R"(
[data]
crop_size = 64
pairs_per_image = 1
val_pairs_per_image = 2
val_fraction = 0.25
[loss]
msip_windows = [8, 16, 32]
msip_lambdas = [16, 4, 1]
mstrip_windows = [8, 16, 32]
mstrip_lambdas = [16, 4, 1]
msip_border = 8
mstrip_border = 8
hardnet_border = 8
hardnet_nms_size = 5
hardnet_top_k = 10
[train]
batch_size = 2
max_steps = 20
random_swap = false
num_threads = 1
log_every = 5
checkpoint_every = 5
[validation]
every = 10
max_pairs = 4
num_keypoints = 30
[output]
plot = false
)");
  c.Set("data.data_dir", "\"" + data_dir + "\"");
  c.Set("output.output_dir", "\"" + out + "\"");
  return TrainerOptions::FromConfig(c);
}

double MeanOf(const std::vector<StepRecord>& steps, size_t from, size_t to, double StepRecord::*field) {
  double s = 0;
  for (size_t i = from; i < to; ++i) s += steps[i].*field;
  return s / (to - from);
}

int CountLines(const std::string& path) {
  std::ifstream in(path);
  int lines = 0;
  for (std::string l; std::getline(in, l);) ++lines;
  return lines;
}

TEST(Trainer, OptionsRoundTripAndNameBadKeys) {
  TrainerOptions o;
  o.data_dir = "x";
  o.output_dir = "y";
  o.mstrip.windows = {8, 16};
  o.mstrip.lambdas = {2, 1};
  o.lr_detector = 3e-4;
  const std::string text = o.ToText();
  EXPECT_NE(text.find("[loss]"), std::string::npos);
  EXPECT_NE(text.find("mstrip_weight = 0.4"), std::string::npos);  // the paper's beta
  const TrainerOptions back = TrainerOptions::FromConfig(Config::Parse(text));
  EXPECT_EQ(back.ToText(), text);
  EXPECT_EQ(back.mstrip.windows, (std::vector<int>{8, 16}));
  try {
    TrainerOptions::FromConfig(Config::Parse("[train]\nbatchsize = 4\n", "x.toml"));
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("train.batchsize"), std::string::npos);
  }
  TrainerOptions bad = o;
  bad.schedule = "sometimes";
  try {
    bad.Check();
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("train.schedule"), std::string::npos);
  }
  bad = o;
  bad.msip_weight = bad.mstrip_weight = bad.hardnet_weight = 0;
  EXPECT_THROW(bad.Check(), Error);
  EXPECT_NO_THROW(o.Check());
  EXPECT_EQ(o.SelectedMetric(), "mma3");
  o.hardnet_weight = 0;
  EXPECT_EQ(o.SelectedMetric(), "repeatability");
}

TEST(Trainer, CommandLineLayersConfigFileAndOverrides) {
  const std::string dir = TmpDir("cli");
  const std::string cfg = dir + "/c.toml";
  std::ofstream(cfg) << "[train]\nbatch_size = 4\nmax_steps = 100\n[loss]\nmstrip_weight = 0\n";
  const TrainCommandLine cl = ParseTrainCommandLine(
      {"--config", cfg, "--data_dir", "/imgs", "--output_dir=/out", "--resume", "1", "--train.max_steps=7"});
  EXPECT_TRUE(cl.resume);
  EXPECT_EQ(cl.options.batch_size, 4);
  EXPECT_EQ(cl.options.max_steps, 7);
  EXPECT_EQ(cl.options.mstrip_weight, 0.0);
  EXPECT_EQ(cl.options.data_dir, "/imgs");
  EXPECT_EQ(cl.options.output_dir, "/out");
  EXPECT_THROW(ParseTrainCommandLine({"--bogus", "1"}), Error);
  EXPECT_THROW(ParseTrainCommandLine({"--train.nope=1"}), Error);
  EXPECT_THROW(ParseTrainCommandLine({"--config", dir + "/missing.toml"}), Error);
  EXPECT_TRUE(ParseTrainCommandLine({"--help"}).help);
}

TEST(Trainer, ShippedConfigsParseAndCheck) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(HDDNET_TRAIN_CONFIG_DIR)) {
    if (e.path().extension() != ".toml") continue;
    const TrainCommandLine cl = ParseTrainCommandLine(
        {"--config", e.path().string(), "--data_dir", "/imgs", "--output_dir", "/out"});
    EXPECT_NO_THROW(cl.options.Check()) << e.path();
    ++n;
  }
  EXPECT_GE(n, 5);
  // The ablation configs differ only in the detector's loss weights.
  auto text = [](const std::string& name) {
    TrainerOptions o = ParseTrainCommandLine({"--config", std::string(HDDNET_TRAIN_CONFIG_DIR) + "/" + name,
                                              "--data_dir", "/imgs", "--output_dir", "/out"})
                           .options;
    o.msip_weight = o.mstrip_weight = 0;
    o.name.clear();
    return o.ToText();
  };
  EXPECT_EQ(text("ablation_msip_only.toml"), text("ablation_both.toml"));
  EXPECT_EQ(text("ablation_mstrip_only.toml"), text("ablation_both.toml"));
}

TEST(Trainer, EmptyImageFolderIsAClearError) {
  const std::string empty = TmpDir("empty_images");
  TrainerOptions o = TinyOptions(empty, TmpDir("empty_out"));
  try {
    Trainer(o).Run(false);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(empty), std::string::npos) << e.what();
  }
}

// The issue's end-to-end check: a 20-step run on a few generated images lowers the
// losses and writes a model file that loads (and that the extractor runs, when built).
TEST(Trainer, TwentyStepsLowerTheLossAndWriteALoadableModel) {
  const std::string images = ImageFolder("images20", 4);
  const std::string out = TmpDir("run20");
  TrainerOptions o = TinyOptions(images, out);
  const TrainingSummary s = Trainer(o).Run(false);
  ASSERT_EQ(s.steps.size(), 20u);
  EXPECT_EQ(s.last_step, 20);
  const double det_first = MeanOf(s.steps, 0, 5, &StepRecord::detector);
  const double det_last = MeanOf(s.steps, 15, 20, &StepRecord::detector);
  const double desc_first = MeanOf(s.steps, 0, 5, &StepRecord::descriptor);
  const double desc_last = MeanOf(s.steps, 15, 20, &StepRecord::descriptor);
  EXPECT_LT(det_last, det_first) << "detector loss did not go down";
  EXPECT_LT(desc_last, desc_first) << "descriptor loss did not go down";
  EXPECT_GT(s.steps_per_second, 0.0);
  for (const char* f : {"config.toml", "log.csv", "validation.csv", "final.hddnet", "checkpoints/latest"}) {
    EXPECT_TRUE(fs::exists(fs::path(out) / f)) << f;
  }
  // The resolved config parses back into the same options.
  const std::string resolved = ReadFileToString(out + "/config.toml");
  EXPECT_EQ(TrainerOptions::FromConfig(Config::Parse(resolved)).ToText(), o.ToText());
  // log.csv: a header and one row per step.
  EXPECT_EQ(CountLines(out + "/log.csv"), 21);

  nets::ModelFileInfo info;
  nets::HDDNet model = nets::LoadModelFile(s.final_model_path, &info);
  EXPECT_TRUE(info.IsTrained());
  EXPECT_EQ(info.metadata.at("training_steps"), "20");
  for (const char* key : {"training_data", "licence", "created", "name", "config"}) {
    EXPECT_TRUE(info.metadata.count(key)) << key;
  }
  EXPECT_EQ(info.metadata.at("trained_parts"), "detector+descriptor");
  // The loaded model runs and gives the same maps as a second load (weights restored).
  auto x = torch::rand({1, 1, 64, 64});
  model->eval();
  nets::HDDNet again = nets::LoadModelFile(s.final_model_path);
  again->eval();
  torch::NoGradGuard no_grad;
  EXPECT_TRUE(torch::allclose(model->detector->forward(x), again->detector->forward(x)));
  EXPECT_EQ(model->descriptor->forward(x).size(1), info.config.descriptor.dim);
  if (!s.best_model_path.empty()) {
    EXPECT_TRUE(nets::ReadModelFileInfo(s.best_model_path).IsTrained());
  }

#ifdef HDDNET_TRAINING_TEST_WITH_EXTRACTOR
  HDDNetExtractionOptions eo;
  eo.model_path = s.final_model_path;
  eo.num_threads = 1;
  eo.max_num_features = 100;
  eo.num_levels_down = 1;
  eo.num_levels_up = 0;
  auto extractor = FeatureExtractor::Create(eo);
  cv::Mat img = cv::imread(images + "/img0.png", cv::IMREAD_GRAYSCALE), gray;
  img.convertTo(gray, CV_32F, 1.0 / 255.0);
  FeatureKeypoints kps;
  FeatureDescriptors desc;
  extractor->Extract(gray, cv::Mat(), &kps, &desc);
  EXPECT_GT(kps.size(), 0u);
  EXPECT_EQ(static_cast<size_t>(desc.rows()), kps.size());
#endif
}

// The paper variant's descriptor trained from a release model's detector: the detector
// is copied (and, with the detector losses off, stays as it was), the descriptor starts
// random; copying "all" of a release model into the paper variant is refused.
TEST(Trainer, InitPartsDetectorCopiesOnlyTheDetectorAcrossVariants) {
  const std::string images = ImageFolder("images_init_parts", 4);
  const std::string init_path = TmpDir("init_parts_model") + "/release.hddnet";
  torch::manual_seed(7);
  nets::HDDNet release(nets::ModelConfig::Release());
  nets::SaveModelFile(init_path, release, {{"trained_parts", "detector+descriptor"}});

  TrainerOptions o = TinyOptions(images, TmpDir("init_parts_paper"));
  o.model_variant = "paper";
  o.init_model = init_path;
  o.msip_weight = 0;
  o.mstrip_weight = 0;
  o.max_steps = 2;
  o.init_parts = "all";
  EXPECT_THROW(Trainer(o).Run(false), Error);

  o.init_parts = "detector";
  const TrainingSummary s = Trainer(o).Run(false);
  nets::ModelFileInfo info;
  nets::HDDNet trained = nets::LoadModelFile(s.final_model_path, &info);
  EXPECT_EQ(info.config.descriptor.variant, nets::DescriptorVariant::kPaper);
  EXPECT_NE(info.metadata.at("initialised_from").find("(detector only)"), std::string::npos);
  torch::NoGradGuard no_grad;
  auto want = release->detector->named_parameters(true);
  int compared = 0;
  for (const auto& item : trained->detector->named_parameters(true)) {
    EXPECT_TRUE(torch::equal(item.value(), want[item.key()])) << item.key();
    ++compared;
  }
  EXPECT_GT(compared, 0);

  o.init_parts = "everything";
  EXPECT_THROW(o.Check(), Error);
}

TEST(Trainer, ResumeContinuesExactlyWhereItStopped) {
  const std::string images = ImageFolder("images_resume", 4);
  // Straight run of 8 steps.
  TrainerOptions straight = TinyOptions(images, TmpDir("straight"));
  straight.max_steps = 8;
  straight.validate_every = 0;
  straight.checkpoint_every = 4;
  const TrainingSummary a = Trainer(straight).Run(false);
  // 4 steps, then resume to 8.
  TrainerOptions first = straight;
  first.output_dir = TmpDir("resumed");
  first.max_steps = 4;
  Trainer(first).Run(false);
  TrainerOptions second = first;
  second.max_steps = 8;
  const TrainingSummary b = Trainer(second).Run(true);
  EXPECT_EQ(b.first_step, 4);
  ASSERT_EQ(b.steps.size(), 4u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_DOUBLE_EQ(b.steps[i].detector, a.steps[4 + i].detector) << "step " << 5 + i;
    EXPECT_DOUBLE_EQ(b.steps[i].descriptor, a.steps[4 + i].descriptor) << "step " << 5 + i;
  }
  EXPECT_EQ(CountLines(first.output_dir + "/log.csv"), 9);  // header + steps 1..8, no duplicates
  // Resuming without a checkpoint is an error naming the folder.
  TrainerOptions none = straight;
  none.output_dir = TmpDir("no_ckpt");
  EXPECT_THROW(Trainer(none).Run(true), Error);
}

TEST(Trainer, InterruptStopsAfterTheStepWithACheckpointAndResumes) {
  const std::string images = ImageFolder("images_interrupt", 4);
  TrainerOptions o = TinyOptions(images, TmpDir("interrupt"));
  o.max_steps = 400;
  o.validate_every = 0;
  o.checkpoint_every = 0;
  // SIGINT to the process once two steps are logged, as `kill -INT` would send it.
  std::atomic<bool> done{false};
  std::thread killer([&] {
    while (!done.load() && CountLines(o.output_dir + "/log.csv") < 3)
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    if (!done.load()) kill(getpid(), SIGINT);
  });
  const TrainingSummary a = Trainer(o).Run(false);
  done.store(true);
  killer.join();
  ASSERT_GE(a.last_step, 2);
  ASSERT_LT(a.last_step, 400) << "the run did not stop on SIGINT";
  // The checkpoint is the last step's (checkpoint_every = 0 writes none otherwise).
  std::ostringstream name;
  name << "ckpt-" << std::setw(8) << std::setfill('0') << a.last_step << ".pt";
  EXPECT_EQ(Trim(ReadFileToString(o.output_dir + "/checkpoints/latest")), name.str());
  EXPECT_EQ(CountLines(o.output_dir + "/log.csv"), a.last_step + 1);
  // The handler is gone after the run: resuming continues from that step.
  TrainerOptions more = o;
  more.max_steps = a.last_step + 2;
  const TrainingSummary b = Trainer(more).Run(true);
  EXPECT_EQ(b.first_step, a.last_step);
  EXPECT_EQ(b.last_step, a.last_step + 2);
}

// The final validation comes after the last checkpoint: the checkpoint must still learn
// its best, or a resumed run would overwrite best.hddnet with a worse model.
// Three steps validated only at the end (whose checkpoint is the last step's).
TrainerOptions ThreeStepsValidatedAtTheEnd(const std::string& name) {
  TrainerOptions o = TinyOptions(ImageFolder("images_" + name, 4), TmpDir(name));
  o.max_steps = 3;
  o.validate_every = 0;
  o.validate_at_start = false;
  o.checkpoint_every = 0;
  return o;
}

TEST(Trainer, CheckpointKnowsTheFinalValidationsBest) {
  const TrainerOptions o = ThreeStepsValidatedAtTheEnd("final_best");
  const TrainingSummary a = Trainer(o).Run(false);
  ASSERT_EQ(a.best_step, 3);
  torch::serialize::InputArchive root;
  root.load_from(o.output_dir + "/checkpoints/ckpt-00000003.pt");
  c10::IValue best;
  root.read("best", best);
  EXPECT_DOUBLE_EQ(best.toDouble(), a.best_metric);
}

// Resuming with other pair options (a fork with another augmentation) validates on other
// pairs: the old best must neither block the new run's best.hddnet nor be overwritten.
TEST(Trainer, ResumeWithOtherPairsSelectsTheBestAnewAndKeepsTheOldOne) {
  const TrainerOptions o = ThreeStepsValidatedAtTheEnd("fork");
  const TrainingSummary a = Trainer(o).Run(false);
  ASSERT_EQ(a.best_step, 3);
  const std::string best = o.output_dir + "/best.hddnet";
  ASSERT_TRUE(fs::exists(best));
  // Same pairs: the best carries over (a resumed run may end below it).
  TrainerOptions same = o;
  same.max_steps = 4;
  const TrainingSummary b = Trainer(same).Run(true);
  EXPECT_GE(b.best_metric, a.best_metric);
  EXPECT_FALSE(fs::exists(o.output_dir + "/best-before-step-3.hddnet"));
  // Other pairs (blur added): the best restarts from the new validation.
  TrainerOptions fork = same;
  fork.max_steps = 5;
  fork.data.blur_prob = 0.5;
  const std::string before = HashFile(best);
  const TrainingSummary c = Trainer(fork).Run(true);
  EXPECT_EQ(c.best_step, 5);  // whatever its value, the only validation on these pairs
  const std::string kept = o.output_dir + "/best-before-step-4.hddnet";
  ASSERT_TRUE(fs::exists(kept));
  EXPECT_EQ(HashFile(kept), before);
  EXPECT_NE(HashFile(best), before);
}

TEST(Trainer, ProfileStepsWriteWhereTheStepTimeGoes) {
  const std::string images = ImageFolder("images_profile", 4);
  TrainerOptions o = TinyOptions(images, TmpDir("profile"));
  o.max_steps = 5;
  o.validate_every = 0;
  o.profile_steps = 2;
  o.schedule = "joint";
  Trainer(o).Run(false);
  const std::string p = ReadFileToString(o.output_dir + "/profile.md");
  EXPECT_NE(p.find("steps 3-4"), std::string::npos) << p;
  for (const char* scope : {"hddnet::step.detector_forward", "hddnet::step.descriptor_forward",
                            "hddnet::step.loss_msip", "hddnet::step.loss_mstrip",
                            "hddnet::step.loss_hardnet", "hddnet::step.backward",
                            "aten::convolution_backward"}) {
    EXPECT_NE(p.find(scope), std::string::npos) << scope;
  }
}

// bf16 autocast: the first step (same batch, same weights) gives losses close to float's,
// and the run still learns.
TEST(Trainer, Bf16StepsStayCloseToFloatAndLearn) {
  const std::string images = ImageFolder("images_bf16", 4);
  TrainerOptions f = TinyOptions(images, TmpDir("fp32"));
  f.schedule = "joint";
  f.validate_every = 0;
  TrainerOptions b = f;
  b.output_dir = TmpDir("bf16");
  b.precision = "bf16";
  const TrainingSummary sf = Trainer(f).Run(false);
  const TrainingSummary sb = Trainer(b).Run(false);
  ASSERT_EQ(sb.steps.size(), 20u);
  const StepRecord &rf = sf.steps[0], &rb = sb.steps[0];
  EXPECT_NEAR(rb.msip, rf.msip, 0.05 * rf.msip);
  EXPECT_NEAR(rb.mstrip, rf.mstrip, 0.05 * rf.mstrip);
  EXPECT_NEAR(rb.descriptor, rf.descriptor, 0.05 * rf.descriptor);
  EXPECT_LT(MeanOf(sb.steps, 15, 20, &StepRecord::descriptor), MeanOf(sb.steps, 0, 5, &StepRecord::descriptor));
  TrainerOptions bad = f;
  bad.precision = "fp16";
  EXPECT_THROW(bad.Check(), Error);
  // "auto" is bf16 only where the CPU runs it natively (emulated bf16 is 25-30x slower).
  TrainerOptions a = f;
  a.precision = "auto";
  EXPECT_NO_THROW(a.Check());
  EXPECT_EQ(a.ResolvedPrecision(), NativeBf16Allowed() ? "bf16" : "fp32");
  a.device = "cuda";
  EXPECT_EQ(a.ResolvedPrecision(), "fp32");
  EXPECT_EQ(b.ResolvedPrecision(), "bf16");
}

TEST(Trainer, ValidationMetricsOnIdenticalAndMisregisteredPairs) {
  // Pairs whose destination is the source itself: every detection repeats and every
  // descriptor matches itself. With a wrong homography, nothing is correct.
  const std::string dir = TmpDir("validate");
  torch::manual_seed(4);
  nets::HDDNet model(nets::ModelConfig::Release());
  nets::SaveModelFile(dir + "/m.hddnet", model, {{"training_steps", "1"}});
  PairSet pairs;
  pairs.crop_size = 64;
  cv::RNG rng(3);
  for (int i = 0; i < 3; ++i) {
    cv::Mat img(64, 64, CV_8UC1);
    rng.fill(img, cv::RNG::UNIFORM, 0, 256);
    cv::GaussianBlur(img, img, cv::Size(), 1.5);
    cv::normalize(img, img, 0, 255, cv::NORM_MINMAX);
    TrainingPair p;
    p.src = img;
    p.dst = img.clone();
    p.dst_to_src = p.src_to_dst = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    pairs.Add(p, i);
  }
  TrainerOptions o;
  o.val_num_keypoints = 30;
  const ValidationRecord good = ValidateModelFile(dir + "/m.hddnet", pairs, o);
  EXPECT_GT(good.keypoints, 5.0);
  EXPECT_NEAR(good.repeatability, 1.0, 1e-6);
  EXPECT_NEAR(good.mma1, 1.0, 1e-6);
  for (size_t i = 0; i < pairs.size(); ++i) pairs.src_to_dst[i] = {1, 0, 9, 0, 1, 9, 0, 0, 1};
  const ValidationRecord bad = ValidateModelFile(dir + "/m.hddnet", pairs, o);
  EXPECT_LT(bad.mma5, 0.2);
  EXPECT_LT(bad.repeatability, 0.5);
}

}  // namespace
}  // namespace hddnet::training
