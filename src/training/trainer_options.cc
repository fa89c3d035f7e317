#include "training/trainer.h"

#include <filesystem>
#include <iostream>
#include <sstream>

#include "util/cpu_isa.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet::training {
namespace fs = std::filesystem;

void TrainerOptions::Visit(ConfigBinder& b) {
  b.Bind("model.variant", &model_variant);
  b.Bind("model.init", &init_model);
  b.Bind("model.init_parts", &init_parts);
  b.Bind("model.name", &name);

  b.Bind("data.data_dir", &data_dir);
  b.Bind("data.cache_path", &cache_path);
  b.Bind("data.training_data", &training_data);
  b.Bind("data.licence", &licence);
  PairGeneratorOptions& d = data;
  b.Bind("data.crop_size", &d.crop_size);
  b.Bind("data.max_rotation_deg", &d.max_rotation_deg);
  b.Bind("data.large_rotation_fraction", &d.large_rotation_fraction);
  b.Bind("data.min_scale", &d.min_scale);
  b.Bind("data.max_scale", &d.max_scale);
  b.Bind("data.max_skew", &d.max_skew);
  b.Bind("data.max_perspective", &d.max_perspective);
  b.Bind("data.min_source_step", &d.min_source_step);
  b.Bind("data.antialias", &d.antialias);
  b.Bind("data.illumination_pair_fraction", &d.illumination_pair_fraction);
  b.Bind("data.photometric", &d.photometric);
  b.Bind("data.photometric_prob", &d.photometric_prob);
  b.Bind("data.max_brightness", &d.max_brightness);
  b.Bind("data.min_contrast", &d.min_contrast);
  b.Bind("data.max_contrast", &d.max_contrast);
  b.Bind("data.min_saturation", &d.min_saturation);
  b.Bind("data.max_saturation", &d.max_saturation);
  b.Bind("data.max_hue", &d.max_hue);
  b.Bind("data.max_gamma", &d.max_gamma);
  b.Bind("data.max_shading", &d.max_shading);
  b.Bind("data.max_noise_sigma", &d.max_noise_sigma);
  b.Bind("data.blur_prob", &d.blur_prob);
  b.Bind("data.max_blur_sigma", &d.max_blur_sigma);
  b.Bind("data.texture_gradient", &d.texture_gradient);
  b.Bind("data.min_textured_fraction", &d.min_textured_fraction);
  b.Bind("data.max_attempts", &d.max_attempts);
  b.Bind("data.pairs_per_image", &d.pairs_per_image);
  b.Bind("data.val_pairs_per_image", &d.val_pairs_per_image);
  b.Bind("data.val_fraction", &d.val_fraction);
  b.Bind("data.max_images", &d.max_images);
  b.Bind("data.seed", &d.seed);

  b.Bind("loss.msip_weight", &msip_weight);
  b.Bind("loss.mstrip_weight", &mstrip_weight);
  b.Bind("loss.hardnet_weight", &hardnet_weight);
  b.Bind("loss.msip_windows", &msip.windows);
  b.Bind("loss.msip_lambdas", &msip.lambdas);
  b.Bind("loss.msip_border", &msip.border);
  b.Bind("loss.msip_weight_coordinates", &msip.weight_coordinates);
  b.Bind("loss.mstrip_windows", &mstrip.windows);
  b.Bind("loss.mstrip_lambdas", &mstrip.lambdas);
  b.Bind("loss.mstrip_margin", &mstrip.margin);
  b.Bind("loss.mstrip_temperature", &mstrip.temperature);
  b.Bind("loss.mstrip_neighbour_radius", &mstrip.neighbour_radius);
  b.Bind("loss.mstrip_anchor_swap", &mstrip.anchor_swap);
  b.Bind("loss.mstrip_border", &mstrip.border);
  b.Bind("loss.mstrip_min_visible", &mstrip.min_visible);
  b.Bind("loss.hardnet_top_k", &hardnet.detection.top_k);
  b.Bind("loss.hardnet_nms_size", &hardnet.detection.nms_size);
  b.Bind("loss.hardnet_border", &hardnet.detection.border);
  b.Bind("loss.hardnet_margin", &hardnet.margin);
  b.Bind("loss.hardnet_anchor_swap", &hardnet.anchor_swap);
  b.Bind("loss.hardnet_negative_radius", &hardnet.negative_radius);

  b.Bind("train.batch_size", &batch_size);
  b.Bind("train.max_steps", &max_steps);
  b.Bind("train.schedule", &schedule);
  b.Bind("train.lr_detector", &lr_detector);
  b.Bind("train.lr_descriptor", &lr_descriptor);
  b.Bind("train.weight_decay", &weight_decay);
  b.Bind("train.lr_decay", &lr_decay);
  b.Bind("train.lr_decay_steps", &lr_decay_steps);
  b.Bind("train.clip_grad_norm", &clip_grad_norm);
  b.Bind("train.random_swap", &random_swap);
  b.Bind("train.num_threads", &num_threads);
  b.Bind("train.channels_last", &channels_last);
  b.Bind("train.precision", &precision);
  b.Bind("train.device", &device);
  b.Bind("train.seed", &seed);
  b.Bind("train.log_every", &log_every);
  b.Bind("train.checkpoint_every", &checkpoint_every);
  b.Bind("train.keep_checkpoints", &keep_checkpoints);
  b.Bind("train.max_seconds", &max_seconds);
  b.Bind("train.profile_steps", &profile_steps);

  b.Bind("validation.every", &validate_every);
  b.Bind("validation.at_start", &validate_at_start);
  b.Bind("validation.max_pairs", &val_max_pairs);
  b.Bind("validation.num_keypoints", &val_num_keypoints);
  b.Bind("validation.nms_size", &val_nms_size);
  b.Bind("validation.border", &val_border);
  b.Bind("validation.select_metric", &select_metric);

  b.Bind("output.output_dir", &output_dir);
  b.Bind("output.plot", &plot);
}

TrainerOptions TrainerOptions::FromConfig(const Config& config) {
  TrainerOptions o;
  ConfigBinder b = ConfigBinder::Reader(config);
  o.Visit(b);
  b.Finish();
  return o;
}

std::string TrainerOptions::ToText() const {
  TrainerOptions copy = *this;
  ConfigBinder b = ConfigBinder::Writer();
  copy.Visit(b);
  return b.ToText();
}

std::string TrainerOptions::ResolvedCachePath() const {
  if (cache_path == "none") return "";
  if (!cache_path.empty()) return cache_path;
  return (fs::path(output_dir) / "pairs.cache").string();
}

std::string TrainerOptions::SelectedMetric() const {
  if (select_metric != "auto") return select_metric;
  return TrainsDescriptor() || !init_model.empty() ? "mma3" : "repeatability";
}

void TrainerOptions::Check() const {
  HDDNET_CHECK(model_variant == "release" || model_variant == "paper",
               "model.variant must be 'release' or 'paper', got '", model_variant, "'");
  HDDNET_CHECK(init_parts == "all" || init_parts == "detector",
               "model.init_parts must be 'all' or 'detector', got '", init_parts, "'");
  HDDNET_CHECK(!data_dir.empty(), "data.data_dir is not set (--data_dir DIR)");
  HDDNET_CHECK(!output_dir.empty(), "output.output_dir is not set (--output_dir DIR)");
  data.Check();
  HDDNET_CHECK(msip_weight >= 0, "loss.msip_weight must be >= 0");
  HDDNET_CHECK(mstrip_weight >= 0, "loss.mstrip_weight must be >= 0");
  HDDNET_CHECK(hardnet_weight >= 0, "loss.hardnet_weight must be >= 0");
  HDDNET_CHECK(TrainsDetector() || TrainsDescriptor(),
               "loss.msip_weight, loss.mstrip_weight and loss.hardnet_weight are all 0: nothing to train");
  msip.Check();
  mstrip.Check();
  hardnet.Check();
  HDDNET_CHECK(batch_size >= 1, "train.batch_size must be >= 1");
  HDDNET_CHECK(max_steps >= 1, "train.max_steps must be >= 1");
  HDDNET_CHECK(schedule == "alternate" || schedule == "joint",
               "train.schedule must be 'alternate' or 'joint', got '", schedule, "'");
  HDDNET_CHECK(lr_detector > 0 && lr_descriptor > 0, "train.lr_detector and train.lr_descriptor must be > 0");
  HDDNET_CHECK(weight_decay >= 0, "train.weight_decay must be >= 0");
  HDDNET_CHECK(lr_decay > 0 && lr_decay <= 1, "train.lr_decay must be in (0, 1]");
  HDDNET_CHECK(lr_decay_steps >= 0, "train.lr_decay_steps must be >= 0");
  HDDNET_CHECK(clip_grad_norm >= 0, "train.clip_grad_norm must be >= 0");
  HDDNET_CHECK(num_threads >= 1, "train.num_threads must be >= 1");
  HDDNET_CHECK(precision == "fp32" || precision == "bf16" || precision == "auto",
               "train.precision must be 'fp32', 'bf16' or 'auto', got '", precision, "'");
  HDDNET_CHECK(device == "cpu" || device == "cuda", "train.device must be 'cpu' or 'cuda', got '", device, "'");
  HDDNET_CHECK(log_every >= 1, "train.log_every must be >= 1");
  HDDNET_CHECK(checkpoint_every >= 0, "train.checkpoint_every must be >= 0");
  HDDNET_CHECK(keep_checkpoints >= 1, "train.keep_checkpoints must be >= 1");
  HDDNET_CHECK(max_seconds >= 0, "train.max_seconds must be >= 0");
  HDDNET_CHECK(profile_steps >= 0, "train.profile_steps must be >= 0");
  HDDNET_CHECK(validate_every >= 0, "validation.every must be >= 0");
  HDDNET_CHECK(val_max_pairs >= 0, "validation.max_pairs must be >= 0");
  HDDNET_CHECK(val_num_keypoints >= 1, "validation.num_keypoints must be >= 1");
  HDDNET_CHECK(val_nms_size >= 1 && val_nms_size % 2 == 1, "validation.nms_size must be odd");
  HDDNET_CHECK(val_border >= 0 && 2 * val_border < data.crop_size, "validation.border must be in [0, crop_size/2)");
  HDDNET_CHECK(select_metric == "auto" || select_metric == "mma3" || select_metric == "mma5" ||
                   select_metric == "repeatability",
               "validation.select_metric must be auto, mma3, mma5 or repeatability, got '", select_metric, "'");
}

std::string TrainerOptions::ResolvedPrecision() const {
  if (precision != "auto") return precision;
  return device == "cpu" && NativeBf16Allowed() ? "bf16" : "fp32";
}

std::string TrainUsage() {
  return "Usage: hddnet_train --config FILE.toml --data_dir DIR --output_dir DIR [--resume 1]\n"
         "                    [--print_config 1] [--section.key=value ...]\n"
         "Trains HDD-Net (detector and/or descriptor) on synthetic pairs made from a folder of\n"
         "natural images; every config key can be overridden, e.g. --train.max_steps=2000.\n";
}

TrainCommandLine ParseTrainCommandLine(const std::vector<std::string>& args) {
  TrainCommandLine cl;
  std::vector<std::string> overrides;
  std::string data_dir, output_dir;
  for (size_t i = 0; i < args.size(); ++i) {
    std::string arg = args[i], value;
    if (arg == "-h" || arg == "--help") {
      cl.help = true;
      continue;
    }
    HDDNET_CHECK(arg.rfind("--", 0) == 0, "unexpected argument '", arg, "'\n", TrainUsage());
    const size_t eq = arg.find('=');
    std::string name = arg.substr(2, eq == std::string::npos ? std::string::npos : eq - 2);
    const bool simple = name == "config" || name == "data_dir" || name == "output_dir" ||
                        name == "resume" || name == "print_config";
    if (!simple) {
      HDDNET_CHECK(name.find('.') != std::string::npos && eq != std::string::npos,
                   "unknown option '", arg, "' (config keys are given as --section.key=value)\n",
                   TrainUsage());
      overrides.push_back(arg);
      continue;
    }
    if (eq != std::string::npos) {
      value = arg.substr(eq + 1);
    } else {
      HDDNET_CHECK(i + 1 < args.size(), "option --", name, " needs a value");
      value = args[++i];
    }
    auto flag = [&](const std::string& v) {
      HDDNET_CHECK(v == "0" || v == "1" || v == "true" || v == "false", "--", name,
                   " takes 0 or 1, got '", v, "'");
      return v == "1" || v == "true";
    };
    if (name == "config") cl.config_path = value;
    if (name == "data_dir") data_dir = value;
    if (name == "output_dir") output_dir = value;
    if (name == "resume") cl.resume = flag(value);
    if (name == "print_config") cl.print_config = flag(value);
  }
  if (cl.help) return cl;
  Config config = cl.config_path.empty() ? Config() : Config::FromFile(cl.config_path);
  if (!data_dir.empty()) config.Set("data.data_dir", "\"" + data_dir + "\"");
  if (!output_dir.empty()) config.Set("output.output_dir", "\"" + output_dir + "\"");
  config.ApplyOverrides(overrides);
  cl.options = TrainerOptions::FromConfig(config);
  return cl;
}

}  // namespace hddnet::training
