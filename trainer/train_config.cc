// TRAIN.yaml: parsing through the batch runner's YAML helpers (errors name
// the key and its line) and validation of meaning.

#include <cmath>
#include <cstdlib>

#include <fmt/format.h>

#include "core/atomic_file.h"
#include "core/config_file.h"
#include "core/error.h"
#include "trainer/train.h"

namespace fs = std::filesystem;

namespace seereach::trainer {
namespace {

constexpr const char* kSchema = "train_config.schema.json";

template <typename T>
T Get(const Json& object, const char* key, T fallback) {
  return object.contains(key) ? object.at(key).get<T>() : fallback;
}

Json Sub(const Json& object, const char* key) { return object.contains(key) ? object.at(key) : Json::object(); }

}  // namespace

bool TrainConfig::IsValid(std::string* error) const {
  auto fail = [&](const std::string& e) {
    *error = e;
    return false;
  };
  if (threads < 1) return fail("threads: must be at least 1");
  if (!(width > 0.0) || width > 16.0) return fail("model/width: must be in (0, 16]");
  if (!(lr > 0.0)) return fail("optimizer/lr: must be positive");
  if (!(sign_class_balance >= 0.0 && sign_class_balance <= 1.0))
    return fail("loss/sign_class_balance: must be in [0, 1]");
  if (action_ticks != "every_fast_tick" && action_ticks != "slow_tick") {
    return fail("loss/action_ticks: every_fast_tick or slow_tick");
  }
  if (schedule != "cosine" && schedule != "step" && schedule != "constant") {
    return fail("optimizer/schedule: cosine, step or constant");
  }
  if (steps < 1 || batch_size < 1) return fail("train/steps, train/batch_size: must be at least 1");
  if (eval_every < 1 || checkpoint_every < 1 || log_every < 1) {
    return fail("train/eval_every, checkpoint_every, log_every: must be at least 1");
  }
  if (train_split == valid_split) return fail("data/valid_split: must differ from data/train_split");
  return true;
}

Json TrainConfig::ToJson() const {
  Json out{{"dataset", dataset.string()},
           {"data", Json{{"train_split", train_split}, {"valid_split", valid_split}}},
           {"seed", seed},
           {"threads", threads},
           {"model", Json{{"variant", VariantName(variant)}, {"width", width}}},
           {"loss", Json{{"lambda_sign", lambda_sign},
                         {"lambda_gate", lambda_gate},
                         {"lambda_cmd", lambda_cmd},
                         {"sign_class_balance", sign_class_balance},
                         {"action_ticks", action_ticks}}},
           {"optimizer", Json{{"lr", lr},
                              {"weight_decay", weight_decay},
                              {"beta1", beta1},
                              {"beta2", beta2},
                              {"grad_clip", grad_clip},
                              {"schedule", schedule},
                              {"warmup_steps", warmup_steps},
                              {"min_lr_fraction", min_lr_fraction},
                              {"step_size", step_size},
                              {"gamma", gamma}}},
           {"train", Json{{"steps", steps},
                          {"batch_size", batch_size},
                          {"eval_every", eval_every},
                          {"checkpoint_every", checkpoint_every},
                          {"log_every", log_every},
                          {"early_stopping_patience", early_stopping_patience}}},
           {"augment", Json{{"color_jitter", color_jitter}, {"depth_noise_mm", depth_noise_mm}}}};
  // Absent without extra datasets, so earlier runs keep their documents.
  if (!extra_datasets.empty()) {
    Json extra = Json::array();
    for (const fs::path& d : extra_datasets) extra.push_back(d.string());
    out["extra_datasets"] = extra;
  }
  return out;
}

TrainConfig TrainConfigFromJson(const Json& document, const std::string& file, const fs::path& base_dir,
                                const std::map<std::string, int>& lines) {
  auto where = [&](const std::string& pointer) {
    for (std::string p = pointer;; p = p.substr(0, p.rfind('/'))) {
      if (lines.count(p) && !p.empty()) return file + ":" + std::to_string(lines.at(p));
      if (p.empty()) return file;
    }
  };
  CheckConfigAgainstSchema(document, kSchema, file, where);
  TrainConfig c;
  const fs::path dataset = Get<std::string>(document, "dataset", "");
  c.dataset = dataset.is_absolute() ? dataset : (base_dir / dataset).lexically_normal();
  if (document.contains("extra_datasets")) {
    for (const std::string& e : document.at("extra_datasets").get<std::vector<std::string>>()) {
      const fs::path extra(e);
      c.extra_datasets.push_back(extra.is_absolute() ? extra : (base_dir / extra).lexically_normal());
    }
  }
  const Json data = Sub(document, "data");
  c.train_split = Get<std::string>(data, "train_split", c.train_split);
  c.valid_split = Get<std::string>(data, "valid_split", c.valid_split);
  c.seed = Get<uint64_t>(document, "seed", c.seed);
  c.threads = Get<int>(document, "threads", c.threads);
  const Json model = Sub(document, "model");
  try {
    c.variant = ParseVariant(Get<std::string>(model, "variant", "full"), "variant");
  } catch (const UsageError& e) {
    throw UsageError(where("/model/variant") + ": key '/model/variant': " + e.what());
  }
  c.width = Get<double>(model, "width", c.width);
  const Json loss = Sub(document, "loss");
  c.lambda_sign = Get<double>(loss, "lambda_sign", c.lambda_sign);
  c.lambda_gate = Get<double>(loss, "lambda_gate", c.lambda_gate);
  c.lambda_cmd = Get<double>(loss, "lambda_cmd", c.lambda_cmd);
  c.sign_class_balance = Get<double>(loss, "sign_class_balance", c.sign_class_balance);
  c.action_ticks = Get<std::string>(loss, "action_ticks", c.action_ticks);
  // The variants that have no head train no head: their lambda would
  // weight a zero term, so they are recorded as 0.
  if (c.variant == Variant::kNoSignHead) c.lambda_sign = 0.0;
  // Only the sign head's classes are weighted (presence has other classes).
  if (c.variant == Variant::kNoSignHead || c.variant == Variant::kPresence) c.sign_class_balance = 0.0;
  if (c.variant != Variant::kFull) c.lambda_gate = 0.0;
  const Json opt = Sub(document, "optimizer");
  c.lr = Get<double>(opt, "lr", c.lr);
  c.weight_decay = Get<double>(opt, "weight_decay", c.weight_decay);
  c.beta1 = Get<double>(opt, "beta1", c.beta1);
  c.beta2 = Get<double>(opt, "beta2", c.beta2);
  c.grad_clip = Get<double>(opt, "grad_clip", c.grad_clip);
  c.schedule = Get<std::string>(opt, "schedule", c.schedule);
  c.warmup_steps = Get<int>(opt, "warmup_steps", c.warmup_steps);
  c.min_lr_fraction = Get<double>(opt, "min_lr_fraction", c.min_lr_fraction);
  c.step_size = Get<int>(opt, "step_size", c.step_size);
  c.gamma = Get<double>(opt, "gamma", c.gamma);
  const Json train = Sub(document, "train");
  c.steps = Get<int64_t>(train, "steps", c.steps);
  c.batch_size = Get<int>(train, "batch_size", c.batch_size);
  c.eval_every = Get<int>(train, "eval_every", c.eval_every);
  c.checkpoint_every = Get<int>(train, "checkpoint_every", c.checkpoint_every);
  c.log_every = Get<int>(train, "log_every", c.log_every);
  c.early_stopping_patience = Get<int>(train, "early_stopping_patience", c.early_stopping_patience);
  const Json augment = Sub(document, "augment");
  c.color_jitter = Get<double>(augment, "color_jitter", c.color_jitter);
  c.depth_noise_mm = Get<double>(augment, "depth_noise_mm", c.depth_noise_mm);
  if (c.train_split == c.valid_split) {
    throw UsageError(where("/data/valid_split") + ": key '/data/valid_split': must differ from data/train_split");
  }
  std::string error;
  if (!c.IsValid(&error)) throw UsageError(file + ": " + error);
  c.document = c.ToJson();
  return c;
}

TrainConfig LoadTrainConfig(const fs::path& file) {
  if (!fs::is_regular_file(file)) throw UsageError("--config: no such file '" + file.string() + "'");
  std::map<std::string, int> lines;
  const Json document = YamlToJson(ReadFileBytes(file), file.string(), &lines);
  if (!document.is_object()) throw UsageError(file.string() + ": the configuration must be a mapping of keys");
  return TrainConfigFromJson(document, file.string(), file.parent_path(), lines);
}

bool DistributedOptions::IsValid(std::string* error) const {
  if (world_size < 1 || rank < 0 || rank >= world_size) {
    *error = fmt::format("--rank {} / --world-size {}: need 0 <= rank < world size", rank, world_size);
    return false;
  }
  if (master_port < 1 || master_port > 65535) {
    *error = "--master-port: must be in 1..65535";
    return false;
  }
  return true;
}

DistributedOptions DistributedFromEnvironment(DistributedOptions options) {
  const char* procid = std::getenv("SLURM_PROCID");
  const char* ntasks = std::getenv("SLURM_NTASKS");
  if (options.world_size == 1 && procid && ntasks) {
    options.rank = std::atoi(procid);
    options.world_size = std::atoi(ntasks);
  }
  return options;
}

}  // namespace seereach::trainer
