// DATASET.yaml: parsing (yaml-cpp through the batch runner's helpers, so
// errors name the key and its line as PIPELINE.yaml's do) and validation
// of meaning (dataset/dataset.h).

#include <cmath>
#include <set>

#include <fmt/format.h>

#include "core/atomic_file.h"
#include "core/config_file.h"
#include "core/error.h"
#include "core/rng.h"
#include "core/sha256.h"
#include "dataset/dataset.h"
#include "sim/cultivar.h"

namespace fs = std::filesystem;

namespace seereach::dataset {
namespace {

constexpr const char* kSchema = "dataset_config.schema.json";
constexpr uint64_t kSplitTag = 0x5350;

template <typename T>
T Get(const Json& object, const char* key, T fallback) {
  return object.contains(key) ? object.at(key).get<T>() : fallback;
}

Json Sub(const Json& object, const char* key) { return object.contains(key) ? object.at(key) : Json::object(); }

}  // namespace

bool DatasetConfig::IsValid(std::string* error) const {
  if (scene_seeds.empty()) {
    *error = "scenes: at least one scene";
    return false;
  }
  if (std::abs(train_fraction + valid_fraction + test_fraction - 1.0) > 1e-9) {
    *error =
        fmt::format("splits: train + valid + test must be 1, got {}", train_fraction + valid_fraction + test_fraction);
    return false;
  }
  if (!(expert_switch_delay_probability >= 0.0 && expert_switch_delay_probability < 1.0)) {
    *error = "expert_switch_delay_probability: must be in [0, 1)";
    return false;
  }
  if (!(rollout_fraction >= 0.0 && rollout_fraction <= 1.0)) {
    *error = "rollout/fraction: must be in [0, 1]";
    return false;
  }
  if (rollout_fraction > 0.0 && rollout_policy.empty()) {
    *error = "rollout/policy: a model file is needed when rollout/fraction > 0";
    return false;
  }
  if (rollout_fraction > 0.0 && expert_switch_delay_probability > 0.0) {
    *error =
        "rollout and expert_switch_delay_probability: choose one (a rollout episode runs the model's actions, not "
        "the expert's delayed ones)";
    return false;
  }
  if (harvest.slow_hz > harvest.tick_hz) {
    *error = "rates: slow_hz must not exceed tick_hz";
    return false;
  }
  if (harvest.start_distance_min_m >= harvest.start_distance_max_m) {
    *error = "sampling: start_distance_min_m must be below start_distance_max_m";
    return false;
  }
  return harvest.IsValid(error);
}

Json DatasetConfig::ToJson() const {
  Json assign_json = Json::object();
  for (const auto& [split, seeds] : assign) assign_json[split] = seeds;
  Json splits{{"train", train_fraction}, {"valid", valid_fraction}, {"test", test_fraction}, {"assign", assign_json}};
  if (!held_out_cultivar.empty()) splits["held_out_cultivar"] = held_out_cultivar;
  Json out{{"name", name},
           {"seed", seed},
           {"cultivars", cultivars},
           {"scenes", Json{{"first_seed", scene_seeds.front()}, {"count", scene_seeds.size()}}},
           {"episodes", Json{{"bunches_per_scene", bunches_per_scene}, {"per_bunch", episodes_per_bunch}}},
           {"sampling", Json{{"strategy", strategy == StartStrategy::kBoundary ? "boundary" : "uniform"},
                             {"boundary_fraction", boundary_fraction},
                             {"band_eps", band_eps},
                             {"start_distance_min_m", harvest.start_distance_min_m},
                             {"start_distance_max_m", harvest.start_distance_max_m}}},
           {"sign_source", sign_source},
           {"observation", Json{{"width", harvest.image_width}, {"height", harvest.image_height}}},
           {"rates", Json{{"tick_hz", harvest.tick_hz}, {"slow_hz", harvest.slow_hz}}},
           {"action_chunk", action_chunk},
           {"max_episode_s", harvest.max_episode_s},
           {"expert_budget_s", harvest.expert_budget_s},
           {"expert_cut_margin_m", harvest.expert_cut_margin_m},
           {"expert_switch_delay_probability", expert_switch_delay_probability},
           {"splits", splits},
           {"storage", Json{{"gzip_level", gzip_level}, {"frames_per_chunk", frames_per_chunk}}}};
  // Absent without rollouts, so earlier configurations keep their hash. The
  // model is named by its bytes' hash; the path is kept as written, so the
  // file's bytes do not depend on where the checkout is.
  if (rollout_fraction > 0.0) {
    out["rollout"] =
        Json{{"policy", rollout_policy}, {"policy_sha256", rollout_policy_sha256}, {"fraction", rollout_fraction}};
  }
  return out;
}

DatasetConfig DatasetConfigFromJson(const Json& document, const std::string& file,
                                    const std::map<std::string, int>& lines) {
  auto where = [&](const std::string& pointer) {
    for (std::string p = pointer;; p = p.substr(0, p.rfind('/'))) {
      if (lines.count(p) && !p.empty()) return file + ":" + std::to_string(lines.at(p));
      if (p.empty()) return file;
    }
  };
  CheckConfigAgainstSchema(document, kSchema, file, where);

  DatasetConfig c;
  c.document = document;
  c.name = Get<std::string>(document, "name", c.name);
  c.seed = Get<uint64_t>(document, "seed", c.seed);
  c.cultivars = Get<std::vector<std::string>>(document, "cultivars", c.cultivars);
  const Json scenes = Sub(document, "scenes");
  const uint64_t first = Get<uint64_t>(scenes, "first_seed", 1);
  const int count = Get<int>(scenes, "count", 1);
  for (int i = 0; i < count; ++i) c.scene_seeds.push_back(first + static_cast<uint64_t>(i));
  const Json episodes = Sub(document, "episodes");
  c.bunches_per_scene = Get<int>(episodes, "bunches_per_scene", c.bunches_per_scene);
  c.episodes_per_bunch = Get<int>(episodes, "per_bunch", c.episodes_per_bunch);
  const Json sampling = Sub(document, "sampling");
  c.strategy = Get<std::string>(sampling, "strategy", "boundary") == "uniform" ? StartStrategy::kUniform
                                                                               : StartStrategy::kBoundary;
  c.boundary_fraction = Get<double>(sampling, "boundary_fraction", c.strategy == StartStrategy::kUniform ? 0.0 : 0.6);
  c.band_eps = Get<double>(sampling, "band_eps", c.band_eps);
  c.harvest.start_distance_min_m = Get<double>(sampling, "start_distance_min_m", c.harvest.start_distance_min_m);
  c.harvest.start_distance_max_m = Get<double>(sampling, "start_distance_max_m", c.harvest.start_distance_max_m);
  if (c.strategy == StartStrategy::kUniform && c.boundary_fraction != 0.0) {
    throw UsageError(where("/sampling/boundary_fraction") +
                     ": key '/sampling/boundary_fraction': must be 0 (or absent) with strategy uniform");
  }
  c.sign_source = Get<std::string>(document, "sign_source", c.sign_source);
  const Json observation = Sub(document, "observation");
  c.harvest.image_width = Get<int>(observation, "width", 96);
  c.harvest.image_height = Get<int>(observation, "height", c.harvest.image_width);
  const Json rates = Sub(document, "rates");
  c.harvest.tick_hz = Get<double>(rates, "tick_hz", c.harvest.tick_hz);
  c.harvest.slow_hz = Get<double>(rates, "slow_hz", c.harvest.slow_hz);
  c.action_chunk =
      Get<int>(document, "action_chunk", static_cast<int>(std::lround(c.harvest.tick_hz / c.harvest.slow_hz)));
  c.harvest.max_episode_s = Get<double>(document, "max_episode_s", c.harvest.max_episode_s);
  c.harvest.expert_budget_s = Get<double>(document, "expert_budget_s", c.harvest.expert_budget_s);
  c.harvest.expert_cut_margin_m = Get<double>(document, "expert_cut_margin_m", c.harvest.expert_cut_margin_m);
  c.expert_switch_delay_probability =
      Get<double>(document, "expert_switch_delay_probability", c.expert_switch_delay_probability);
  const Json rollout = Sub(document, "rollout");
  c.rollout_fraction = Get<double>(rollout, "fraction", rollout.contains("policy") ? 1.0 : 0.0);
  c.rollout_policy = Get<std::string>(rollout, "policy", "");
  c.rollout_policy_file = c.rollout_policy;
  c.rollout_policy_sha256 = Get<std::string>(rollout, "policy_sha256", "");
  c.harvest.band_eps = c.band_eps;
  c.harvest.bunches_per_scene = c.bunches_per_scene;
  c.harvest.episodes_per_bunch = c.episodes_per_bunch;
  const Json splits = Sub(document, "splits");
  c.train_fraction = Get<double>(splits, "train", c.train_fraction);
  c.valid_fraction = Get<double>(splits, "valid", c.valid_fraction);
  c.test_fraction = Get<double>(splits, "test", c.test_fraction);
  c.held_out_cultivar = Get<std::string>(splits, "held_out_cultivar", "");
  const std::set<uint64_t> known(c.scene_seeds.begin(), c.scene_seeds.end());
  std::map<uint64_t, std::string> assigned;
  const Json assign = Sub(splits, "assign");
  for (const auto& [split, seeds] : assign.items()) {
    for (size_t i = 0; i < seeds.size(); ++i) {
      const uint64_t s = seeds[i].get<uint64_t>();
      const std::string at = fmt::format("/splits/assign/{}/{}", split, i);
      if (!known.count(s)) {
        throw UsageError(where(at) + ": key '" + at + "': scene seed " + std::to_string(s) +
                         " is not one of the configuration's scenes");
      }
      if (assigned.count(s) && assigned.at(s) != split) {
        throw UsageError(where(at) + ": key '" + at + "': scene seed " + std::to_string(s) + " is already in split '" +
                         assigned.at(s) + "': its bunches would be in two splits");
      }
      assigned[s] = split;
      c.assign[split].push_back(s);
    }
  }
  if (!c.held_out_cultivar.empty()) {
    if (std::find(c.cultivars.begin(), c.cultivars.end(), c.held_out_cultivar) == c.cultivars.end()) {
      throw UsageError(where("/splits/held_out_cultivar") + ": key '/splits/held_out_cultivar': '" +
                       c.held_out_cultivar + "' is not one of the cultivars");
    }
    if (c.cultivars.size() < 2) {
      throw UsageError(where("/splits/held_out_cultivar") +
                       ": key '/splits/held_out_cultivar': holding out the only cultivar leaves no training data");
    }
    if (!assigned.empty()) {
      throw UsageError(where("/splits/assign") +
                       ": key '/splits/assign': scene seeds are shared by every cultivar, so "
                       "assigning them puts the held-out cultivar's bunches of those scenes in two splits");
    }
  }
  for (size_t i = 0; i < c.cultivars.size(); ++i) {
    try {
      c.cultivars[i] = sim::LoadCultivar(c.cultivars[i]).name;
    } catch (const std::exception& e) {
      const std::string at = fmt::format("/cultivars/{}", i);
      throw UsageError(where(at) + ": key '" + at + "': " + e.what());
    }
  }
  const Json storage = Sub(document, "storage");
  c.gzip_level = Get<int>(storage, "gzip_level", c.gzip_level);
  c.frames_per_chunk = Get<int>(storage, "frames_per_chunk", c.frames_per_chunk);
  std::string error;
  if (!c.IsValid(&error)) throw UsageError(file + ": " + error);
  return c;
}

DatasetConfig LoadDatasetConfig(const fs::path& file) {
  if (!fs::is_regular_file(file)) throw UsageError("--config: no such file '" + file.string() + "'");
  std::map<std::string, int> lines;
  const Json document = YamlToJson(ReadFileBytes(file), file.string(), &lines);
  if (!document.is_object()) throw UsageError(file.string() + ": the configuration must be a mapping of keys");
  DatasetConfig c = DatasetConfigFromJson(document, file.string(), lines);
  ResolveRolloutPolicy(
      file.parent_path(),
      file.string() + (lines.count("/rollout/policy") ? ":" + std::to_string(lines.at("/rollout/policy")) : ""), &c);
  return c;
}

void ResolveRolloutPolicy(const fs::path& base_dir, const std::string& where, DatasetConfig* c) {
  if (c->rollout_fraction <= 0.0) return;
  if (c->rollout_policy_file.is_relative())
    c->rollout_policy_file = (base_dir / c->rollout_policy_file).lexically_normal();
  if (!fs::is_regular_file(c->rollout_policy_file)) {
    throw UsageError(where + ": key '/rollout/policy': no such model file '" + c->rollout_policy_file.string() + "'");
  }
  const std::string sha = Sha256OfFile(c->rollout_policy_file);
  if (!c->rollout_policy_sha256.empty() && c->rollout_policy_sha256 != sha) {
    throw UsageError(where + ": key '/rollout/policy_sha256': the model file " + c->rollout_policy_file.string() +
                     " has SHA-256 " + sha + ", not the " + c->rollout_policy_sha256 + " the configuration pins");
  }
  c->rollout_policy_sha256 = sha;
}

std::string BunchSplit(const DatasetConfig& config, const std::string& cultivar, uint64_t scene_seed, int bunch) {
  if (!config.held_out_cultivar.empty() && cultivar == config.held_out_cultivar) return "heldout_cultivar";
  for (const auto& [split, seeds] : config.assign) {
    if (std::find(seeds.begin(), seeds.end(), scene_seed) != seeds.end()) return split;
  }
  // A bunch's split is a function of its identity alone, so every episode at
  // the bunch lands in the same split.
  uint64_t h = MixSeed(MixSeed(config.seed, kSplitTag), scene_seed);
  for (char ch : cultivar) h = MixSeed(h, static_cast<uint8_t>(ch));
  h = MixSeed(h, static_cast<uint64_t>(bunch));
  const double u = static_cast<double>(h >> 11) * 0x1.0p-53;
  if (u < config.train_fraction) return "train";
  if (u < config.train_fraction + config.valid_fraction) return "valid";
  return "test";
}

}  // namespace seereach::dataset
