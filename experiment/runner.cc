// `seereach experiment` as a library function (experiment/runner.h): the
// stage plan, the content-hash cache, the phases and shards, and the stages
// themselves (dataset build, training, export, bench, offline sign accuracy,
// closed-loop evaluation cells).

#include "experiment/runner.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <mutex>
#include <set>

#include <fmt/format.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/log.h"
#include "core/parallel.h"
#include "core/progress.h"
#include "core/rng.h"
#include "core/sha256.h"
#include "dataset/dataset.h"
#include "experiment/policy_table.h"
#include "experiment/report.h"
#include "experiment/results.h"
#include "policy/bench.h"
#include "policy/runtime.h"
#include "policy_export/export_model.h"
#include "sim/harvest.h"
#include "trainer/dataset_reader.h"
#include "trainer/train.h"

namespace fs = std::filesystem;

namespace seereach::experiment {
namespace {

constexpr uint64_t kStartTag = 0x45535452;
constexpr uint64_t kEpisodeTag = 0x45455049;
constexpr uint64_t kJsonSeedMask = (1ull << 53) - 1;
constexpr int kStartAttempts = 50;
constexpr int kBandStartAttempts = 400;

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

std::string Key(const std::string& kind, const Json& inputs) {
  return Sha256OfBytes(Json{{"kind", kind}, {"program_version", SEEREACH_VERSION}, {"inputs", inputs}}.dump());
}

// ---- Stage folders ----------------------------------------------------------

struct Stage {
  std::string kind;
  std::string key;
  Json inputs;
  fs::path dir;   // DIR/stages/<kind>/<key>
  int index = 0;  // within its phase, for shards
};

bool StageDone(const Stage& s) {
  const fs::path stamp = s.dir / "stamp.json";
  if (!fs::is_regular_file(stamp)) return false;
  const Json j = ReadJsonFile(stamp);
  RequireJsonSchema(j, "experiment_stage.schema.json", stamp.string());
  if (j.at("key").get<std::string>() != s.key) {
    throw InputError(Issue{stamp.string(), s.kind, "/key", "the stamp's key is not its folder's: a foreign folder"});
  }
  return true;
}

Json ReadStamp(const Stage& s) { return ReadJsonFile(s.dir / "stamp.json"); }

// Fills a staging folder with `produce`, writes the stamp last and renames
// the folder into place: a stage folder exists whole or not at all. The
// stamp's seconds count from `started` (the stage's work before the commit).
void CommitStage(const Stage& s, Clock::time_point started,
                 const std::function<Json(const fs::path& staging)>& produce) {
  fs::create_directories(s.dir.parent_path());
  AtomicDirectory out(s.dir, /*replace=*/true);
  const Json result = produce(out.staging());
  const Json stamp{{"format", "seereach.experiment_stage"},
                   {"format_version", 1},
                   {"kind", s.kind},
                   {"key", s.key},
                   {"program_version", SEEREACH_VERSION},
                   {"inputs", s.inputs},
                   {"result", result},
                   {"seconds", SecondsSince(started)}};
  RequireJsonSchema(stamp, "experiment_stage.schema.json", (s.dir / "stamp.json").string());
  WriteJsonFile(out.staging() / "stamp.json", stamp);
  out.Commit();
}

// ---- The plan ----------------------------------------------------------------

struct ModelUnit {
  const PolicySpec* policy = nullptr;
  const DatasetEntry* dataset = nullptr;
  double width = 1.0;
  uint64_t seed = 1;
  Json train_document;
  Stage train, exported, bench, sign;
  // A DAgger round 0 is trained and exported only: it drives the rollouts
  // of the round-1 model's dataset (plan.rollouts[rollout]).
  bool evaluated = true;
  int rollout = -1;
};

// The dataset of a DAgger round 1: `base` with rollouts of round 0's model.
struct RolloutUnit {
  size_t round0 = 0;  // index into plan.models
  const DatasetEntry* base = nullptr;
  double fraction = 0.5;
  Stage stage;
};

struct CellUnit {
  const PolicySpec* policy = nullptr;
  const ModelUnit* model = nullptr;  // learned policies
  const SuiteSpec* suite = nullptr;
  double gate_scale = 1.0;
  std::optional<double> sweep_slow_ms;
  Stage stage;  // key known once the model's bench is done
};

struct Plan {
  std::map<std::string, Stage> datasets;  // by dataset name
  std::vector<RolloutUnit> rollouts;
  std::vector<ModelUnit> models;
  std::vector<CellUnit> cells;
};

Json TrainDocument(const ExperimentConfig& c, const PolicySpec& p, double width, uint64_t seed, int threads) {
  Json doc = c.train_document;
  doc["dataset"] = "";  // the dataset stage's file, set when the stage runs
  doc["seed"] = seed;
  doc["threads"] = threads;
  doc["model"]["variant"] = p.variant;
  doc["model"]["width"] = width;
  const int64_t steps = p.steps > 0 ? p.steps : c.train_steps;
  if (steps > 0) doc["train"]["steps"] = steps;
  return doc;
}

Plan MakePlan(const ExperimentConfig& c, const fs::path& out, int threads) {
  Plan plan;
  const fs::path stages = out / "stages";
  auto dataset_stage = [&](const DatasetEntry& d) -> const Stage& {
    auto it = plan.datasets.find(d.name);
    if (it != plan.datasets.end()) return it->second;
    Stage s;
    s.kind = "dataset";
    s.inputs = Json{{"name", d.name}, {"config", d.config.ToJson()}, {"config_hash", d.config_hash}};
    s.key = Key(s.kind, s.inputs);
    s.dir = stages / "dataset" / s.key.substr(0, 16);
    s.index = static_cast<int>(plan.datasets.size());
    return plan.datasets.emplace(d.name, s).first->second;
  };
  const DatasetEntry& split = *c.FindDataset(c.evaluation.split_dataset);
  const Stage& split_stage = dataset_stage(split);

  std::map<std::string, size_t> model_by_key;
  std::map<std::string, int> train_index;
  // rollout >= 0: trained on plan.rollouts[rollout]'s dataset, in round 0's shard.
  auto add_model = [&](const PolicySpec& p, const DatasetEntry& d, double width, uint64_t seed, bool evaluated = true,
                       int rollout = -1) {
    ModelUnit m;
    m.policy = &p;
    m.dataset = &d;
    m.width = width;
    m.seed = seed;
    m.evaluated = evaluated;
    m.rollout = rollout;
    if (p.checkpoint.empty()) {
      const std::string dataset_key = rollout >= 0 ? plan.rollouts[rollout].stage.key : dataset_stage(d).key;
      m.train_document = TrainDocument(c, p, width, seed, threads);
      Json doc = m.train_document;
      doc.erase("threads");  // the thread count changes nothing the trainer writes
      m.train.kind = "train";
      m.train.inputs = Json{{"dataset", dataset_key}, {"train_config", doc}};
      // An aggregated round also trains on round 0's dataset.
      if (rollout >= 0 && p.dagger_aggregate) m.train.inputs["extra_datasets"] = Json::array({dataset_stage(d).key});
    } else {
      m.train.kind = "checkpoint";
      m.train.inputs =
          Json{{"checkpoint", fs::absolute(p.checkpoint).lexically_normal().string()}, {"dataset_hash", d.config_hash}};
    }
    m.train.key = Key(m.train.kind, m.train.inputs);
    m.train.dir = stages / "train" / m.train.key.substr(0, 16);
    m.exported.kind = "export";
    m.exported.inputs = Json{{"train", m.train.key}};
    m.exported.key = Key(m.exported.kind, m.exported.inputs);
    m.exported.dir = stages / "export" / m.exported.key.substr(0, 16);
    m.bench.kind = "bench";
    m.bench.inputs = Json{{"export", m.exported.key},
                          {"slow_iterations", c.latency.slow_iterations},
                          {"fast_iterations", c.latency.fast_iterations},
                          {"host_core_peak_gflops", c.latency.host_core_peak_gflops},
                          {"orin_core_peak_gflops", c.latency.orin_core_peak_gflops}};
    m.bench.key = Key(m.bench.kind, m.bench.inputs);
    m.bench.dir = stages / "bench" / m.bench.key.substr(0, 16);
    m.sign.kind = "sign";
    m.sign.inputs = Json{{"export", m.exported.key}, {"dataset", split_stage.key}, {"split", "test"}, {"version", 2}};
    m.sign.key = Key(m.sign.kind, m.sign.inputs);
    m.sign.dir = stages / "sign" / m.sign.key.substr(0, 16);
    const std::string identity = m.exported.key + p.name + (evaluated ? "" : "#round0");
    if (model_by_key.count(identity)) return model_by_key.at(identity);
    // Models that share a training stage (the same run under two policy
    // names) share a shard index, so two shards never train one run; a
    // DAgger round 1 runs in its round 0's shard, after it.
    const auto shared = train_index.find(m.train.key);
    const int index = rollout >= 0                  ? plan.rollouts[rollout].stage.index
                      : shared != train_index.end() ? shared->second
                                                    : static_cast<int>(plan.models.size());
    train_index.emplace(m.train.key, index);
    m.train.index = m.exported.index = m.bench.index = m.sign.index = index;
    plan.models.push_back(std::move(m));
    model_by_key[identity] = plan.models.size() - 1;
    return plan.models.size() - 1;
  };

  struct PendingCell {
    const PolicySpec* policy;
    std::optional<size_t> model;
    const SuiteSpec* suite;
    double gate;
    std::optional<double> sweep;
  };
  std::vector<PendingCell> pending;
  for (const PolicySpec& p : c.policies) {
    const bool swept = std::find(c.latency.sweep_policies.begin(), c.latency.sweep_policies.end(), p.name) !=
                       c.latency.sweep_policies.end();
    if (!p.learned()) {
      for (const SuiteSpec& s : c.evaluation.suites) pending.push_back({&p, std::nullopt, &s, 1.0, std::nullopt});
      if (swept) {
        for (double ms : c.latency.slow_sweep_ms) pending.push_back({&p, std::nullopt, c.FindSuite("test"), 1.0, ms});
      }
      continue;
    }
    const DatasetEntry& d = *c.FindDataset(p.dataset);
    // A DAgger policy: round 0 on its dataset, the rollout dataset built
    // with round 0's exported model, round 1 on that; round 1 is evaluated.
    auto add_policy_model = [&](double w, uint64_t seed) {
      if (!p.dagger()) return add_model(p, d, w, seed);
      const size_t round0 = add_model(p, d, w, seed, /*evaluated=*/false);
      RolloutUnit ru;
      ru.round0 = round0;
      ru.base = c.FindDataset(p.dagger_dataset);
      ru.fraction = p.dagger_fraction;
      ru.stage.kind = "rollout-dataset";
      ru.stage.inputs = Json{{"name", ru.base->name},
                             {"config", ru.base->config.ToJson()},
                             {"fraction", ru.fraction},
                             {"round0", plan.models[round0].exported.key}};
      ru.stage.key = Key(ru.stage.kind, ru.stage.inputs);
      ru.stage.dir = stages / "dataset" / ru.stage.key.substr(0, 16);
      ru.stage.index = plan.models[round0].train.index;
      plan.rollouts.push_back(std::move(ru));
      // Named by the policy's dataset, as verdict rules and the report look
      // its cells up; the rollout unit says what it was trained on.
      return add_model(p, d, w, seed, true, static_cast<int>(plan.rollouts.size()) - 1);
    };
    for (double w : p.widths) {
      for (uint64_t seed : p.seeds) {
        const size_t m = add_policy_model(w, seed);
        // Other gate strengths serve the Pareto front, which reads the test suite.
        for (const SuiteSpec& s : c.evaluation.suites) {
          for (double g : p.gate_scales) {
            if (g == 1.0 || s.name == "test") pending.push_back({&p, m, &s, g, std::nullopt});
          }
        }
        if (swept && w == p.widths.front()) {
          for (double ms : c.latency.slow_sweep_ms) pending.push_back({&p, m, c.FindSuite("test"), 1.0, ms});
        }
      }
    }
  }
  if (c.learning_curve.enabled()) {
    const PolicySpec& p = *c.FindPolicy(c.learning_curve.policy);
    for (const std::string& base : c.learning_curve.datasets) {
      for (const DatasetEntry& d : c.datasets) {
        const bool member =
            d.name == base ||
            (d.base == base && std::find(c.learning_curve.scene_counts.begin(), c.learning_curve.scene_counts.end(),
                                         d.scene_count) != c.learning_curve.scene_counts.end());
        if (!member) continue;
        for (uint64_t seed : p.seeds) {
          const size_t before = plan.models.size();
          const size_t m = add_model(p, d, p.widths.front(), seed);
          const bool is_new = plan.models.size() > before;
          const bool already_evaluated = !is_new && d.name == p.dataset;
          if (!already_evaluated) pending.push_back({&p, m, c.FindSuite("test"), 1.0, std::nullopt});
        }
      }
    }
  }
  // Dedupe (a learning-curve model that is also a policy's model).
  std::map<std::string, bool> seen;
  for (const PendingCell& pc : pending) {
    CellUnit cu;
    cu.policy = pc.policy;
    cu.suite = pc.suite;
    cu.gate_scale = pc.gate;
    cu.sweep_slow_ms = pc.sweep;
    if (pc.model) cu.model = &plan.models[*pc.model];
    const std::string id = fmt::format("{}|{}|{}|{}|{}", pc.policy->name, cu.model ? cu.model->exported.key : "",
                                       pc.suite->name, pc.gate, pc.sweep ? *pc.sweep : -1.0);
    if (seen[id]) continue;
    seen[id] = true;
    cu.stage.kind = "cell";
    cu.stage.index = static_cast<int>(plan.cells.size());
    plan.cells.push_back(std::move(cu));
  }
  return plan;
}

// ---- Evaluation episodes -----------------------------------------------------

struct SuiteEpisodes {
  std::string cultivar;
  std::vector<sim::EpisodeSpec> specs;
  std::vector<const sim::HarvestWorld*> world_of;
  std::map<uint64_t, std::unique_ptr<sim::HarvestWorld>> worlds;
};

// The split dataset's test bunches (scene seed, bunch), for the training cultivar.
std::vector<std::pair<uint64_t, int>> TestBunches(const ExperimentConfig& c) {
  const dataset::DatasetConfig& d = c.FindDataset(c.evaluation.split_dataset)->config;
  std::string cultivar;
  for (const std::string& cv : d.cultivars) {
    if (cv != d.held_out_cultivar) {
      cultivar = cv;
      break;
    }
  }
  std::vector<std::pair<uint64_t, int>> bunches;
  for (uint64_t seed : d.scene_seeds) {
    for (int b = 0; b < d.bunches_per_scene; ++b) {
      if (dataset::BunchSplit(d, cultivar, seed, b) == "test") bunches.emplace_back(seed, b);
    }
  }
  return bunches;
}

sim::HarvestOptions EvaluationHarvestOptions(const ExperimentConfig& c) {
  sim::HarvestOptions ho = c.FindDataset(c.evaluation.split_dataset)->config.harvest;
  ho.bunches_per_scene = c.evaluation.bunches_per_scene;
  ho.charge_latency = false;
  ho.slow_latency_ms.reset();
  ho.fast_latency_ms.reset();
  return ho;
}

bool Possible(const sim::HarvestWorld& world, const sim::EpisodeSpec& spec, const sim::HarvestOptions& ho) {
  try {
    sim::HarvestEpisodeSim check(world, spec, ho);
    return true;
  } catch (const InputError&) {
    return false;
  }
}

SuiteEpisodes PlanSuite(const ExperimentConfig& c, const SuiteSpec& suite, const sim::HarvestOptions& ho, int threads) {
  SuiteEpisodes se;
  const std::vector<std::pair<uint64_t, int>> bunches = TestBunches(c);
  if (bunches.empty()) {
    throw UsageError(c.Where("/evaluation/split_dataset") + ": the split dataset '" + c.evaluation.split_dataset +
                     "' has no test bunches: more scenes or a larger test fraction");
  }
  const sim::Cultivar cultivar = sim::LoadCultivar(suite.cultivar);
  se.cultivar = cultivar.name;
  const int n = c.evaluation.episodes;
  std::vector<uint64_t> scene_seeds;
  for (int i = 0; i < n; ++i) {
    const uint64_t s = bunches[i % bunches.size()].first;
    if (!se.worlds.count(s)) {
      se.worlds[s] = nullptr;
      scene_seeds.push_back(s);
    }
  }
  std::vector<std::unique_ptr<sim::HarvestWorld>> built(scene_seeds.size());
  ParallelFor(static_cast<int>(scene_seeds.size()), threads, [&](int j) {
    sim::SceneOptions so;
    so.num_bunches = ho.bunches_per_scene;
    so.seed = scene_seeds[j];
    built[j] = std::make_unique<sim::HarvestWorld>(cultivar, so);
  });
  for (size_t j = 0; j < scene_seeds.size(); ++j) se.worlds[scene_seeds[j]] = std::move(built[j]);

  se.specs.resize(n);
  se.world_of.resize(n);
  for (int i = 0; i < n; ++i) {
    const auto [scene_seed, bunch] = bunches[i % bunches.size()];
    const sim::HarvestWorld& world = *se.worlds.at(scene_seed);
    if (bunch >= static_cast<int>(world.scene().bunches.size())) {
      throw UsageError(fmt::format("evaluation suite '{}': scene {} of {} has {} bunches, bunch {} is a test bunch",
                                   suite.name, scene_seed, cultivar.name, world.scene().bunches.size(), bunch));
    }
    sim::EpisodeSpec& spec = se.specs[i];
    spec.episode_id = i + 1;
    spec.scene_seed = scene_seed;
    spec.target_bunch = bunch;
    spec.seed = MixSeed(MixSeed(c.evaluation.seed, kEpisodeTag), static_cast<uint64_t>(i)) & kJsonSeedMask;
    se.world_of[i] = &world;
    Rng rng(MixSeed(c.evaluation.seed, kStartTag), static_cast<uint64_t>(i));
    const bool band = rng.Bernoulli(c.evaluation.band_fraction);
    const Eigen::Vector3d cut = world.scene().bunches[bunch].peduncle.cut_point_world;
    bool ok = false;
    for (int attempt = 0; attempt < (band ? kBandStartAttempts : kStartAttempts) && !ok; ++attempt) {
      const double d = rng.Uniform(ho.start_distance_min_m, ho.start_distance_max_m);
      const double lateral = rng.Uniform(-ho.start_lateral_max_m, ho.start_lateral_max_m);
      const double height = rng.Uniform(-ho.start_height_max_m, ho.start_height_max_m);
      const double extension = rng.Uniform(ho.start_extension_min_m, ho.start_extension_max_m);
      const double heading = rng.Normal(0.0, 0.05);
      const double in_band = rng.Uniform(1.0 - ho.band_eps, 1.0 + ho.band_eps);
      if (band) {
        // The axis these offsets give, at a distance inside its band.
        const sim::StartState probe = sim::StartAroundAxis(world, bunch, d, lateral, height, extension, ho);
        const auto d_star = sim::LateralOnsetDistance(world, bunch, (probe.camera_centre_world - cut).normalized());
        if (!d_star) continue;
        const double db = in_band * *d_star;
        if (db < ho.start_distance_min_m || db > ho.start_distance_max_m) continue;
        spec.start = sim::StartAroundAxis(world, bunch, db, lateral * db / d, height * db / d, extension, ho);
      } else {
        spec.start = sim::StartAroundAxis(world, bunch, d, lateral, height, extension, ho);
      }
      spec.start.heading_offset_rad = heading;
      ok = Possible(world, spec, ho);
    }
    for (int attempt = 0; attempt < kStartAttempts && !ok; ++attempt) {
      // No axis of this bunch has a lateral leaf within the band: a start over the range.
      spec.start = sim::RandomStartAroundAxis(world, bunch, ho, &rng);
      spec.start.heading_offset_rad = rng.Normal(0.0, 0.05);
      ok = Possible(world, spec, ho);
    }
    if (!ok) {
      throw UsageError(fmt::format("evaluation suite '{}': no possible start for episode {} (scene {}, bunch {})",
                                   suite.name, i + 1, scene_seed, bunch));
    }
  }
  return se;
}

// Wraps a policy: scales the gate the fast branch sees (logits f + g w_gate,
// so scaling g by k is scaling w_gate by k) and records each slow result.
class EvaluatedPolicy final : public sim::HarvestPolicy {
 public:
  EvaluatedPolicy(std::unique_ptr<sim::HarvestPolicy> inner, double gate_scale)
      : inner_(std::move(inner)), gate_scale_(gate_scale) {}
  std::string Name() const override { return inner_->Name(); }
  void BeginEpisode(const sim::EpisodeContext& context) override { inner_->BeginEpisode(context); }
  bool WantsPrivileged() const override { return inner_->WantsPrivileged(); }
  void Privileged(const sim::PrivilegedInfo& info) override { inner_->Privileged(info); }
  sim::SlowResult Slow(const sim::Observation& observation) override {
    sim::SlowResult r = inner_->Slow(observation);
    slow_.push_back({observation.time_s, r.valid, r.sign_probabilities});
    return r;
  }
  sim::Action Fast(const sim::SlowResult& cached, const sim::Proprioception& proprio) override {
    if (gate_scale_ == 1.0) return inner_->Fast(cached, proprio);
    sim::SlowResult scaled = cached;
    scaled.gate = static_cast<float>(cached.gate * gate_scale_);
    return inner_->Fast(scaled, proprio);
  }
  struct SlowCall {
    double time_s;
    bool valid;
    std::array<float, 3> p;
  };
  const std::vector<SlowCall>& slow_calls() const { return slow_; }

 private:
  std::unique_ptr<sim::HarvestPolicy> inner_;
  double gate_scale_;
  std::vector<SlowCall> slow_;
};

// helps, hurts, ambiguous -> +1, -1, 0 (ties: ambiguous, then helps).
int SignOf(const std::array<float, 3>& p) {
  if (p[2] >= p[0] && p[2] >= p[1]) return 0;
  return p[0] >= p[1] ? 1 : -1;
}

EpisodeRecord Record(int index, const sim::EpisodeLog& log, const EvaluatedPolicy& policy, bool sign_output) {
  EpisodeRecord r;
  r.index = index;
  r.episode_id = log.spec.episode_id;
  r.scene_seed = log.spec.scene_seed;
  r.bunch = log.spec.target_bunch;
  r.d_m = log.start.d_m;
  r.d_star_m = log.start.d_star_m;
  r.in_band = log.start.in_band;
  r.s_phys = log.start.s_phys;
  r.result = sim::EpisodeResultName(log.outcome.result);
  r.success = log.outcome.success;
  r.undamaged = log.outcome.undamaged;
  r.blind_cut = log.outcome.result == sim::EpisodeResult::kBlindCut;
  r.skip = log.outcome.result == sim::EpisodeResult::kSkipped;
  r.berry_loss = log.outcome.berry_loss_fraction;
  r.cycle_time_s = log.outcome.cycle_time_s;
  r.options = log.outcome.num_options;
  if (sign_output) {
    const auto& calls = policy.slow_calls();
    for (size_t k = 0; k < log.slow_ticks.size(); ++k) {
      const sim::SlowTickRecord& tick = log.slow_ticks[k];
      const auto call =
          std::find_if(calls.begin(), calls.end(), [&](const auto& s) { return std::abs(s.time_s - tick.t_s) < 1e-9; });
      if (call == calls.end() || !call->valid) continue;
      const int predicted = SignOf(call->p);
      if (k == 0) r.start_sign = predicted;
      ++r.sign_ticks;
      r.sign_correct += predicted == tick.sign.sign;
    }
  }
  return r;
}

// ---- Stage bodies ----------------------------------------------------------

fs::path DatasetFile(const Stage& s) { return s.dir / "dataset.h5"; }
fs::path TrainRunDir(const Stage& s) { return s.dir / "run"; }
fs::path ModelFile(const Stage& s) { return s.dir / "model" / "model.srm"; }

void RunDatasetStage(const Stage& s, const DatasetEntry& d, const fs::path& out, int threads) {
  const auto started = Clock::now();
  const fs::path work = out / "work" / ("dataset-" + s.key.substr(0, 16));
  fs::create_directories(work);
  dataset::DatasetBuildOptions o;
  o.config = d.config;
  o.config_file = d.config_file;
  o.out_file = work / "dataset.h5";
  o.work_dir = work / "parts";
  o.num_threads = threads;
  o.resume = true;
  const dataset::DatasetBuildSummary summary = dataset::BuildDataset(o);
  CommitStage(s, started, [&](const fs::path& staging) {
    fs::rename(o.out_file, staging / "dataset.h5");
    const dataset::DatasetInfo info = dataset::ReadDatasetInfo(staging / "dataset.h5");
    auto count = [&](const char* split) {
      return info.masks.count(split) ? static_cast<int>(info.masks.at(split).size()) : 0;
    };
    return Json{{"train_demos", count("train")},
                {"valid_demos", count("valid")},
                {"test_demos", count("test")},
                {"episodes", summary.episodes},
                {"rollout_episodes", summary.rollout_episodes},
                {"rollout_successes", summary.rollout_successes},
                {"config_hash", Sha256OfBytes(d.config.ToJson().dump())},
                {"build_seconds", summary.total_time_s}};
  });
  fs::remove_all(work);
}

// A DAgger round 1's dataset: the base configuration with round 0's
// exported model as the rollout policy. The policy is named by its path
// under the experiment folder, so the configuration hash (and the dataset's
// bytes) do not depend on where the folder is.
void RunRolloutDatasetStage(const RolloutUnit& ru, const ModelUnit& round0, const fs::path& out, int threads) {
  DatasetEntry d = *ru.base;
  d.config.rollout_fraction = ru.fraction;
  d.config.rollout_policy = fs::relative(ModelFile(round0.exported), out).generic_string();
  d.config.rollout_policy_file = fs::absolute(ModelFile(round0.exported));
  d.config.rollout_policy_sha256.clear();
  dataset::ResolveRolloutPolicy(out, "experiment rollout dataset '" + d.name + "'", &d.config);
  d.config_hash = Sha256OfBytes(d.config.ToJson().dump());
  RunDatasetStage(ru.stage, d, out, threads);
}

void RunTrainStage(const ModelUnit& m, const Stage& dataset_stage, const std::vector<const Stage*>& extra_stages,
                   const fs::path& out, int threads) {
  const auto started = Clock::now();
  const fs::path work = out / "work" / ("train-" + m.train.key.substr(0, 16));
  fs::create_directories(work.parent_path());
  const fs::path config_file = work.string() + ".train.yaml";
  Json doc = m.train_document;
  doc["dataset"] = fs::absolute(DatasetFile(dataset_stage)).string();
  if (!extra_stages.empty()) {
    doc["extra_datasets"] = Json::array();
    for (const Stage* s : extra_stages) doc["extra_datasets"].push_back(fs::absolute(DatasetFile(*s)).string());
  }
  doc["threads"] = threads;
  trainer::TrainOptions o;
  o.config = trainer::TrainConfigFromJson(doc, config_file.string(), work.parent_path(), {});
  o.config.document = o.config.ToJson();
  o.config_file = config_file;
  o.out_dir = work;
  o.resume = fs::is_regular_file(work / "train_config.json");
  const trainer::TrainSummary summary = trainer::Train(o);
  CommitStage(m.train, started, [&](const fs::path& staging) {
    fs::rename(work, staging / "run");
    return Json{{"steps", summary.steps},
                {"train_samples", summary.train_samples},
                {"valid_samples", summary.valid_samples},
                {"first_train_loss", summary.first_train_loss},
                {"last_train_loss", summary.last_train_loss},
                {"last_eval", summary.last_eval},
                {"valid_majority_share", summary.valid_majority_share},
                {"samples_per_s", summary.samples_per_s}};
  });
}

// `dataset_hash`: the configuration hash the model must have been trained on.
void RunExportStage(const ModelUnit& m, const std::string& dataset_hash, const fs::path& out) {
  const auto started = Clock::now();
  const fs::path work = out / "work" / ("export-" + m.exported.key.substr(0, 16));
  policy_export::ExportModelOptions o;
  o.checkpoint = m.policy->checkpoint.empty() ? TrainRunDir(m.train) : m.policy->checkpoint;
  o.out_dir = work;
  o.overwrite = true;
  const policy_export::ExportModelSummary summary = policy_export::ExportModel(o);
  CommitStage(m.exported, started, [&](const fs::path& staging) {
    fs::rename(work, staging / "model");
    const std::shared_ptr<const policy::PolicyModel> model = policy::PolicyModel::Load(staging / "model" / "model.srm");
    if (model->config().dataset_hash != dataset_hash) {
      throw InputError(Issue{o.checkpoint.string(), "checkpoint", "/dataset_hash",
                             "trained on another dataset than '" + m.dataset->name + "' (config_hash " +
                                 dataset_hash.substr(0, 12) + ")"});
    }
    return Json{
        {"bytes", summary.bytes}, {"tensors", summary.tensors}, {"variant", summary.variant}, {"width", summary.width}};
  });
}

void RunBenchStage(const ModelUnit& m, const ExperimentConfig& c) {
  const auto started = Clock::now();
  policy::BenchOptions o;
  o.slow_iterations = c.latency.slow_iterations;
  o.fast_iterations = c.latency.fast_iterations;
  o.host_core_peak_gflops = c.latency.host_core_peak_gflops;
  o.orin_core_peak_gflops = c.latency.orin_core_peak_gflops;
  const policy::BenchReport report = policy::BenchModel(ModelFile(m.exported), o);
  const Json bench = Json::parse(report.ToJson());
  RequireJsonSchema(bench, "policy_bench.schema.json", "bench.json");
  CommitStage(m.bench, started, [&](const fs::path& staging) {
    WriteJsonFile(staging / "bench.json", bench);
    return Json{{"slow_p50_ms", report.idle.slow.p50_ms}, {"fast_p50_ms", report.idle.fast.p50_ms}};
  });
}

void RunSignStage(const ModelUnit& m, const Stage& split_stage) {
  const auto started = Clock::now();
  const std::shared_ptr<const policy::PolicyModel> model = policy::PolicyModel::Load(ModelFile(m.exported));
  policy::SlowBranch slow(model);
  const fs::path file = DatasetFile(split_stage);
  const dataset::DatasetInfo info = dataset::ReadDatasetInfo(file);
  Json demos = Json::array();
  const int h = model->config().image_height, w = model->config().image_width;
  std::vector<float> rgbd(4 * static_cast<size_t>(h) * w);
  if (info.masks.count("test")) {
    for (const std::string& name : info.masks.at("test")) {
      const int64_t id = std::stoll(name.substr(name.find('_') + 1));
      const dataset::DemoRecord d = dataset::ReadDemo(file, id);
      if (d.width != w || d.height != h) {
        throw InputError(Issue{file.string(), name, "/obs",
                               fmt::format("frames are {}x{}, the model takes {}x{}", d.width, d.height, w, h)});
      }
      int in_n = 0, in_c = 0, out_n = 0, out_c = 0, in_zero = 0, out_zero = 0;
      const size_t px = static_cast<size_t>(h) * w;
      for (int t = 0; t < d.num_slow(); ++t) {
        policy::FillRgbd(d.rgb.data() + t * px * 3, d.depth_mm.data() + t * px, h, w, rgbd.data());
        if (slow.Run(rgbd.data(), d.instruction_tokens.data() + t * dataset::kInstructionLength,
                     d.proprio.data() + t * dataset::kProprioSize) != policy::RunStatus::kOk) {
          continue;
        }
        const bool correct = SignOf(slow.sign_probabilities()) == d.s_phys[t];
        if (d.in_band[t]) {
          ++in_n;
          in_c += correct;
          in_zero += d.s_phys[t] == 0;
        } else {
          ++out_n;
          out_c += correct;
          out_zero += d.s_phys[t] == 0;
        }
      }
      demos.push_back(Json{{"demo", name},
                           {"in_n", in_n},
                           {"in_correct", in_c},
                           {"in_zero", in_zero},
                           {"out_n", out_n},
                           {"out_correct", out_c},
                           {"out_zero", out_zero}});
    }
  }
  CommitStage(m.sign, started, [&](const fs::path& staging) {
    const Json sign{{"format", "seereach.experiment_sign"}, {"demos", demos}};
    RequireJsonSchema(sign, "experiment_sign.schema.json", "sign.json");
    WriteJsonFile(staging / "sign.json", sign);
    return Json{{"demos", demos.size()}};
  });
}

// The latency a cell charges, from its model's bench (or the config).
std::pair<double, double> ChargedLatency(const ExperimentConfig& c, const CellUnit& cu) {
  double slow = 0.0, fast = 0.0;
  if (cu.model) {
    if (c.latency.charge == "fixed") {
      slow = c.latency.slow_ms;
      fast = c.latency.fast_ms;
    } else if (c.latency.charge == "measured") {
      const Json r = ReadStamp(cu.model->bench).at("result");
      const double q = c.latency.quantum_ms;
      slow = std::ceil(r.at("slow_p50_ms").get<double>() / q) * q;
      fast = std::ceil(r.at("fast_p50_ms").get<double>() / q) * q;
    }
  }
  if (cu.sweep_slow_ms) slow = *cu.sweep_slow_ms;
  return {slow, fast};
}

Json CellInputs(const ExperimentConfig& c, const CellUnit& cu, const sim::HarvestOptions& ho) {
  const auto [slow, fast] = ChargedLatency(c, cu);
  return Json{{"policy", cu.policy->name},
              {"type", cu.policy->type},
              {"model", cu.model ? Json(cu.model->exported.key) : Json(nullptr)},
              {"suite", Json{{"name", cu.suite->name}, {"cultivar", cu.suite->cultivar}}},
              {"gate_scale", cu.gate_scale},
              {"sweep", cu.sweep_slow_ms.has_value()},
              {"slow_latency_ms", slow},
              {"fast_latency_ms", fast},
              {"episodes", c.evaluation.episodes},
              {"seed", c.evaluation.seed},
              {"band_fraction", c.evaluation.band_fraction},
              {"split_dataset", c.FindDataset(c.evaluation.split_dataset)->config_hash},
              {"trajectories", c.evaluation.trajectories},
              {"harvest", ho.ToJson()}};
}

void RunCellStage(const ExperimentConfig& c, const CellUnit& cu, const SuiteEpisodes& se,
                  const sim::HarvestOptions& base, int threads) {
  const auto [slow, fast] = ChargedLatency(c, cu);
  sim::HarvestOptions ho = base;
  if (cu.model || cu.sweep_slow_ms) {
    ho.slow_latency_ms = slow;
    ho.fast_latency_ms = fast;
  }
  const PolicyType& type = PolicyTable().at(cu.policy->type);
  PolicyContext ctx;
  ctx.harvest = &ho;
  ctx.name = cu.policy->name;
  if (type.needs_model) ctx.model = policy::PolicyModel::Load(ModelFile(cu.model->exported));
  const bool sign_output = cu.policy->has_sign_output();
  const int n = static_cast<int>(se.specs.size());
  CellResult cell;
  cell.key = cu.stage.key;
  cell.policy = cu.policy->name;
  cell.type = cu.policy->type;
  cell.family = cu.policy->family;
  cell.variant = cu.policy->variant;
  cell.suite = cu.suite->name;
  cell.cultivar = se.cultivar;
  cell.dataset = cu.model ? cu.model->dataset->name : "";
  cell.width = cu.model ? cu.model->width : 0.0;
  cell.seed = cu.model ? cu.model->seed : 0;
  cell.gate_scale = cu.gate_scale;
  cell.sweep = cu.sweep_slow_ms.has_value();
  cell.slow_latency_ms = ho.slow_latency_ms.value_or(0.0);
  cell.fast_latency_ms = ho.fast_latency_ms.value_or(0.0);
  cell.episodes.resize(n);
  std::vector<std::string> svgs(n);
  const auto t0 = Clock::now();
  Progress progress("cell " + cell.policy + "/" + cell.suite, static_cast<size_t>(n));
  ParallelFor(n, threads, [&](int i) {
    EvaluatedPolicy policy(type.make(ctx), cu.gate_scale);
    const sim::EpisodeLog log = sim::RunEpisode(*se.world_of[i], se.specs[i], ho, &policy, se.cultivar);
    cell.episodes[i] = Record(i, log, policy, sign_output);
    if (i < c.evaluation.trajectories) {
      svgs[i] = sim::EpisodeSvg(log, *se.world_of[i], ho);
      cell.episodes[i].trajectory = fmt::format("trajectories/episode_{:06d}.svg", i + 1);
    }
    progress.Advance();
  });
  progress.Finish();
  cell.seconds = SecondsSince(t0);
  CommitStage(cu.stage, t0, [&](const fs::path& staging) {
    fs::create_directories(staging / "trajectories");
    for (int i = 0; i < n; ++i) {
      if (!svgs[i].empty()) AtomicWriteFile(staging / cell.episodes[i].trajectory, svgs[i]);
    }
    const Json j = cell.ToJson();
    RequireJsonSchema(j, "experiment_cell.schema.json", "cell.json");
    WriteJsonFile(staging / "cell.json", j);
    int successes = 0;
    for (const EpisodeRecord& e : cell.episodes) successes += e.success;
    return Json{{"episodes", n}, {"successes", successes}};
  });
}

void CountStage(const Stage& s, bool mine, StageCounts* counts, std::vector<std::string>* plan_lines,
                std::vector<const Stage*>* to_run) {
  ++counts->total;
  const bool done = StageDone(s);
  if (done) {
    ++counts->done_before;
  } else if (!mine) {
    ++counts->other_shards;
  } else {
    to_run->push_back(&s);
  }
  plan_lines->push_back(
      fmt::format("{:8s} {} {}", s.kind, s.key.substr(0, 16), done ? "done" : (mine ? "to run" : "other shard")));
}

void RequireDone(const Stage& s, const std::string& what) {
  if (!StageDone(s)) {
    throw InputError(Issue{s.dir.string(), what, "",
                           "not done yet: it belongs to another shard or an earlier phase (run that first)"});
  }
}

}  // namespace

Phase ParsePhase(const std::string& name) {
  if (name == "all") return Phase::kAll;
  if (name == "datasets") return Phase::kDatasets;
  if (name == "models") return Phase::kModels;
  if (name == "cells") return Phase::kCells;
  if (name == "report") return Phase::kReport;
  throw UsageError("--phase: unknown phase '" + name + "' (all, datasets, models, cells, report)");
}

const char* PhaseName(Phase phase) {
  switch (phase) {
    case Phase::kAll: return "all";
    case Phase::kDatasets: return "datasets";
    case Phase::kModels: return "models";
    case Phase::kCells: return "cells";
    case Phase::kReport: return "report";
  }
  return "?";
}

bool ExperimentOptions::IsValid(std::string* error) const {
  if (config_file.empty() || out_dir.empty()) {
    *error = "--config and --out are required";
    return false;
  }
  if (threads < 0) {
    *error = "--threads must not be negative";
    return false;
  }
  if (shard_count < 1 || shard_index < 0 || shard_index >= shard_count) {
    *error = fmt::format("--shard: need 0 <= I < N, got {}/{}", shard_index, shard_count);
    return false;
  }
  if (shard_count > 1 && (phase == Phase::kAll || phase == Phase::kReport)) {
    *error =
        "--shard needs --phase datasets, models or cells (the phases' stages are independent; run the next "
        "phase after every shard of this one has finished)";
    return false;
  }
  return true;
}

std::string ExperimentSummary::ToText() const {
  auto line = [](const char* name, const StageCounts& s) {
    return fmt::format("{} {} ({} cached, {} run, {} other shards)", name, s.total, s.done_before, s.run,
                       s.other_shards);
  };
  std::string text = "experiment: " + line("datasets", datasets) + "; " + line("trainings", trainings) + "; " +
                     line("exports", exports) + "; " + line("benches", benches) + "; " + line("sign", signs) + "; " +
                     line("cells", cells) + fmt::format("; {:.1f} s", total_time_s);
  if (report_written) text += "; report " + report_html.string();
  return text;
}

ExperimentSummary RunExperiment(const ExperimentOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("experiment: " + error);
  const auto t0 = Clock::now();
  const ExperimentConfig c = LoadExperimentConfig(options.config_file);
  for (const DatasetEntry& d : c.datasets) {
    const auto& a = c.FindDataset(c.evaluation.split_dataset)->config.harvest;
    if (d.config.harvest.image_width != a.image_width || d.config.harvest.image_height != a.image_height) {
      throw UsageError(c.Where("/datasets") + ": dataset '" + d.name +
                       "' has another observation size than the split "
                       "dataset: its models could not be evaluated on the same episodes");
    }
  }
  const int threads = options.threads > 0 ? options.threads : c.threads;
  const fs::path& out = options.out_dir;
  fs::create_directories(out);
  const Json effective{{"config", c.document}, {"file", fs::absolute(c.file).lexically_normal().string()}};
  AtomicWriteFile(out / "experiment_config.json", effective.dump(2) + "\n");
  Plan plan = MakePlan(c, out, threads);
  ExperimentSummary summary;
  const bool all = options.phase == Phase::kAll;
  auto mine = [&](int index) { return index % options.shard_count == options.shard_index; };

  // Datasets.
  if (all || options.phase == Phase::kDatasets || options.plan_only) {
    std::vector<const Stage*> to_run;
    for (const auto& [name, s] : plan.datasets) CountStage(s, mine(s.index), &summary.datasets, &summary.plan, &to_run);
    if (!options.plan_only) {
      for (const Stage* s : to_run) {
        for (const auto& [name, st] : plan.datasets) {
          if (&st == s) {
            SEEREACH_LOG_INFO("experiment: building dataset {} ({})", name, s->key.substr(0, 16));
            RunDatasetStage(*s, *c.FindDataset(name), out, threads);
          }
        }
        ++summary.datasets.run;
      }
    }
  }
  // Models: train -> export -> bench -> offline sign accuracy, per model.
  if (all || options.phase == Phase::kModels || options.plan_only) {
    const Stage& split_stage = plan.datasets.at(c.evaluation.split_dataset);
    std::set<std::string> rollouts_counted;  // two DAgger policies may share a rollout dataset
    for (const ModelUnit& m : plan.models) {
      const bool my = mine(m.train.index);
      std::vector<const Stage*> to_run;
      const RolloutUnit* ru = m.rollout >= 0 ? &plan.rollouts[m.rollout] : nullptr;
      // A shared set is built by the first of its policies (same shard, earlier in the plan).
      if (ru && rollouts_counted.insert(ru->stage.key).second) {
        CountStage(ru->stage, my, &summary.datasets, &summary.plan, &to_run);
      }
      CountStage(m.train, my, &summary.trainings, &summary.plan, &to_run);
      CountStage(m.exported, my, &summary.exports, &summary.plan, &to_run);
      if (m.evaluated) {
        CountStage(m.bench, my, &summary.benches, &summary.plan, &to_run);
        CountStage(m.sign, my, &summary.signs, &summary.plan, &to_run);
      }
      if (options.plan_only || to_run.empty()) continue;
      SEEREACH_LOG_INFO("experiment: model {} width {} seed {} on {}{}", m.policy->name, m.width, m.seed,
                        ru ? ru->base->name : m.dataset->name,
                        ru            ? " with rollouts of round 0 (DAgger round 1)"
                        : m.evaluated ? ""
                                      : " (DAgger round 0)");
      const Stage& ds = ru ? ru->stage : plan.datasets.at(m.dataset->name);
      if (ru && !StageDone(ru->stage)) {
        const ModelUnit& round0 = plan.models[ru->round0];
        RequireDone(round0.exported, "the DAgger round-0 model of " + m.policy->name);
        SEEREACH_LOG_INFO("experiment: building rollout dataset {} ({})", ru->base->name, ru->stage.key.substr(0, 16));
        RunRolloutDatasetStage(*ru, round0, out, threads);
        ++summary.datasets.run;
      }
      std::vector<const Stage*> extra;
      if (ru && m.policy->dagger_aggregate) extra.push_back(&plan.datasets.at(m.dataset->name));
      if (!StageDone(m.train)) {
        if (m.policy->checkpoint.empty()) {
          RequireDone(ds, "dataset " + (ru ? ru->base->name : m.dataset->name));
          for (const Stage* e : extra) RequireDone(*e, "dataset " + m.dataset->name);
          RunTrainStage(m, ds, extra, out, threads);
        } else {
          CommitStage(m.train, Clock::now(), [&](const fs::path&) {
            return Json{{"checkpoint", m.policy->checkpoint.string()}};
          });
        }
        ++summary.trainings.run;
      }
      if (!StageDone(m.exported)) {
        std::vector<std::string> hashes = {ru ? ReadStamp(ru->stage).at("result").at("config_hash").get<std::string>()
                                              : m.dataset->config_hash};
        if (!extra.empty()) hashes.push_back(m.dataset->config_hash);
        RunExportStage(m, trainer::AggregateDatasetHash(hashes), out);
        ++summary.exports.run;
      }
      if (!m.evaluated) continue;
      if (!StageDone(m.bench)) {
        RunBenchStage(m, c);
        ++summary.benches.run;
      }
      if (!StageDone(m.sign)) {
        RequireDone(split_stage, "dataset " + c.evaluation.split_dataset);
        RunSignStage(m, split_stage);
        ++summary.signs.run;
      }
    }
  }
  // Cells, grouped by suite so that each suite's scenes are built once.
  const sim::HarvestOptions ho = EvaluationHarvestOptions(c);
  if (all || options.phase == Phase::kCells || options.plan_only || options.phase == Phase::kReport) {
    for (CellUnit& cu : plan.cells) {
      if (cu.model && !StageDone(cu.model->bench)) {
        if (options.plan_only) continue;
        RequireDone(cu.model->bench, "the bench of model " + cu.policy->name);
      }
      cu.stage.inputs = CellInputs(c, cu, ho);
      cu.stage.key = Key("cell", cu.stage.inputs);
      cu.stage.dir = out / "stages" / "cell" / cu.stage.key.substr(0, 16);
    }
  }
  if (all || options.phase == Phase::kCells || options.plan_only) {
    std::map<std::string, std::vector<CellUnit*>> by_suite;
    for (CellUnit& cu : plan.cells) {
      if (cu.stage.key.empty()) {
        summary.plan.push_back(fmt::format("cell     (after the model's bench) {}", cu.policy->name));
        ++summary.cells.total;
        continue;
      }
      std::vector<const Stage*> to_run;
      CountStage(cu.stage, mine(cu.stage.index), &summary.cells, &summary.plan, &to_run);
      if (!to_run.empty()) by_suite[cu.suite->name].push_back(&cu);
    }
    if (!options.plan_only) {
      for (const SuiteSpec& suite : c.evaluation.suites) {
        if (!by_suite.count(suite.name)) continue;
        const SuiteEpisodes se = PlanSuite(c, suite, ho, threads);
        for (CellUnit* cu : by_suite.at(suite.name)) {
          SEEREACH_LOG_INFO("experiment: cell {} (gate x{}, {}){}", cu->policy->name, cu->gate_scale, suite.name,
                            cu->sweep_slow_ms ? fmt::format(", slow latency {} ms", *cu->sweep_slow_ms) : "");
          RunCellStage(c, *cu, se, ho, threads);
          ++summary.cells.run;
        }
      }
    }
  }
  // Report.
  if (!options.plan_only && (all || options.phase == Phase::kReport)) {
    std::vector<DatasetResult> datasets;
    for (const auto& [name, s] : plan.datasets) {
      RequireDone(s, "dataset " + name);
      const Json r = ReadStamp(s).at("result");
      const DatasetEntry& d = *c.FindDataset(name);
      DatasetResult dr;
      dr.name = name;
      dr.key = s.key;
      dr.base = d.base;
      dr.scene_count = d.scene_count;
      dr.train_demos = r.at("train_demos").get<int>();
      dr.valid_demos = r.at("valid_demos").get<int>();
      dr.test_demos = r.at("test_demos").get<int>();
      dr.build_seconds = ReadStamp(s).at("seconds").get<double>();
      datasets.push_back(dr);
    }
    std::vector<ModelResult> models;
    for (const ModelUnit& m : plan.models) {
      if (!m.evaluated) continue;
      for (const Stage* s : {&m.train, &m.exported, &m.bench, &m.sign}) RequireDone(*s, "model " + m.policy->name);
      ModelResult mr;
      mr.policy = m.policy->name;
      mr.family = m.policy->family;
      mr.variant = m.policy->variant;
      mr.dataset = m.dataset->name;
      mr.width = m.width;
      mr.seed = m.seed;
      mr.export_key = m.exported.key;
      mr.bench = ReadJsonFile(m.bench.dir / "bench.json");
      RequireJsonSchema(mr.bench, "policy_bench.schema.json", (m.bench.dir / "bench.json").string());
      const Json train_stamp = ReadStamp(m.train);
      mr.train = train_stamp.at("result");
      mr.train_seconds = train_stamp.at("seconds").get<double>();
      const Json sign = ReadJsonFile(m.sign.dir / "sign.json");
      RequireJsonSchema(sign, "experiment_sign.schema.json", (m.sign.dir / "sign.json").string());
      for (const Json& d : sign.at("demos")) {
        mr.in_n.push_back(d.at("in_n").get<double>());
        mr.in_correct.push_back(d.at("in_correct").get<double>());
        mr.out_n.push_back(d.at("out_n").get<double>());
        mr.out_correct.push_back(d.at("out_correct").get<double>());
        mr.in_zero.push_back(d.at("in_zero").get<double>());
        mr.out_zero.push_back(d.at("out_zero").get<double>());
      }
      models.push_back(std::move(mr));
    }
    std::vector<CellResult> cells;
    for (const CellUnit& cu : plan.cells) {
      RequireDone(cu.stage, "cell " + cu.policy->name);
      const fs::path file = cu.stage.dir / "cell.json";
      const Json j = ReadJsonFile(file);
      RequireJsonSchema(j, "experiment_cell.schema.json", file.string());
      CellResult cell = CellResult::FromJson(j);
      cell.dir = fs::relative(cu.stage.dir, out);
      cells.push_back(std::move(cell));
    }
    RunFacts facts;
    facts.config_file = c.file.string();
    facts.config_hash = Sha256OfBytes(c.document.dump());
    facts.seconds_this_run = SecondsSince(t0);
    const ReportFiles files = WriteReport(out, c, datasets, models, cells, facts);
    summary.report_written = true;
    summary.report_html = files.html;
    summary.results_json = files.json;
    summary.report_md = files.md;
  }
  std::error_code ec;
  if (fs::is_directory(out / "work", ec) && fs::is_empty(out / "work", ec)) fs::remove(out / "work", ec);
  summary.total_time_s = SecondsSince(t0);
  SEEREACH_LOG_INFO("{}", summary.ToText());
  return summary;
}

// ---- Cell files ------------------------------------------------------------

Json CellResult::ToJson() const {
  Json episodes_json = Json::array();
  for (const EpisodeRecord& e : episodes) {
    episodes_json.push_back(Json{{"index", e.index},
                                 {"episode_id", e.episode_id},
                                 {"scene_seed", e.scene_seed},
                                 {"bunch", e.bunch},
                                 {"d_m", e.d_m},
                                 {"d_star_m", e.d_star_m ? Json(*e.d_star_m) : Json(nullptr)},
                                 {"in_band", e.in_band},
                                 {"s_phys", e.s_phys},
                                 {"result", e.result},
                                 {"success", e.success},
                                 {"undamaged", e.undamaged},
                                 {"blind_cut", e.blind_cut},
                                 {"skip", e.skip},
                                 {"berry_loss", e.berry_loss},
                                 {"cycle_time_s", e.cycle_time_s},
                                 {"options", e.options},
                                 {"start_sign", e.start_sign ? Json(*e.start_sign) : Json(nullptr)},
                                 {"sign_ticks", e.sign_ticks},
                                 {"sign_correct", e.sign_correct},
                                 {"trajectory", e.trajectory.empty() ? Json(nullptr) : Json(e.trajectory)}});
  }
  return Json{{"format", "seereach.experiment_cell"},
              {"format_version", 1},
              {"key", key},
              {"policy", policy},
              {"type", type},
              {"family", family},
              {"variant", variant},
              {"suite", suite},
              {"cultivar", cultivar},
              {"dataset", dataset},
              {"width", width},
              {"seed", seed},
              {"gate_scale", gate_scale},
              {"sweep", sweep},
              {"slow_latency_ms", slow_latency_ms},
              {"fast_latency_ms", fast_latency_ms},
              {"seconds", seconds},
              {"episodes", episodes_json}};
}

CellResult CellResult::FromJson(const Json& j) {
  CellResult c;
  c.key = j.at("key").get<std::string>();
  c.policy = j.at("policy").get<std::string>();
  c.type = j.at("type").get<std::string>();
  c.family = j.at("family").get<std::string>();
  c.variant = j.at("variant").get<std::string>();
  c.suite = j.at("suite").get<std::string>();
  c.cultivar = j.at("cultivar").get<std::string>();
  c.dataset = j.at("dataset").get<std::string>();
  c.width = j.at("width").get<double>();
  c.seed = j.at("seed").get<uint64_t>();
  c.gate_scale = j.at("gate_scale").get<double>();
  c.sweep = j.at("sweep").get<bool>();
  c.slow_latency_ms = j.at("slow_latency_ms").get<double>();
  c.fast_latency_ms = j.at("fast_latency_ms").get<double>();
  c.seconds = j.at("seconds").get<double>();
  for (const Json& e : j.at("episodes")) {
    EpisodeRecord r;
    r.index = e.at("index").get<int>();
    r.episode_id = e.at("episode_id").get<int64_t>();
    r.scene_seed = e.at("scene_seed").get<uint64_t>();
    r.bunch = e.at("bunch").get<int>();
    r.d_m = e.at("d_m").get<double>();
    if (!e.at("d_star_m").is_null()) r.d_star_m = e.at("d_star_m").get<double>();
    r.in_band = e.at("in_band").get<bool>();
    r.s_phys = e.at("s_phys").get<int>();
    r.result = e.at("result").get<std::string>();
    r.success = e.at("success").get<bool>();
    r.undamaged = e.at("undamaged").get<bool>();
    r.blind_cut = e.at("blind_cut").get<bool>();
    r.skip = e.at("skip").get<bool>();
    r.berry_loss = e.at("berry_loss").get<double>();
    r.cycle_time_s = e.at("cycle_time_s").get<double>();
    r.options = e.at("options").get<int>();
    if (!e.at("start_sign").is_null()) r.start_sign = e.at("start_sign").get<int>();
    r.sign_ticks = e.at("sign_ticks").get<int>();
    r.sign_correct = e.at("sign_correct").get<int>();
    if (!e.at("trajectory").is_null()) r.trajectory = e.at("trajectory").get<std::string>();
    c.episodes.push_back(std::move(r));
  }
  return c;
}

}  // namespace seereach::experiment
