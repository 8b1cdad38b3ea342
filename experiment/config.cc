// EXPERIMENTS.yaml: parsing through the batch runner's YAML helpers (errors
// name the key and its line) and the checks of meaning that must pass
// before any stage runs (experiment/config.h).

#include "experiment/config.h"

#include <algorithm>
#include <cmath>
#include <set>

#include <fmt/format.h>

#include "core/atomic_file.h"
#include "core/config_file.h"
#include "core/error.h"
#include "core/sha256.h"
#include "experiment/policy_table.h"
#include "sim/cultivar.h"
#include "trainer/model_config.h"
#include "trainer/train.h"

namespace fs = std::filesystem;

namespace seereach::experiment {
namespace {

constexpr const char* kSchema = "experiment_config.schema.json";

std::string Token(const std::string& key) { return JsonPointerToken(key); }

// The model config of a training run, a checkpoint folder or its model/ folder.
fs::path CheckpointModelConfig(const fs::path& run) {
  if (fs::is_regular_file(run / "config.json")) return run / "config.json";
  if (fs::is_regular_file(run / "model" / "config.json")) return run / "model" / "config.json";
  fs::path best;
  long long best_step = -1;
  std::error_code ec;
  if (fs::is_directory(run / "checkpoints", ec)) {
    for (const auto& entry : fs::directory_iterator(run / "checkpoints", ec)) {
      const std::string name = entry.path().filename().string();
      if (name.empty() || !std::all_of(name.begin(), name.end(), ::isdigit)) continue;
      if (!fs::is_regular_file(entry.path() / "model" / "config.json")) continue;
      const long long step = std::stoll(name);
      if (step > best_step) {
        best_step = step;
        best = entry.path() / "model" / "config.json";
      }
    }
  }
  return best;
}

}  // namespace

bool PolicySpec::learned() const {
  const auto it = PolicyTable().find(type);
  return it != PolicyTable().end() && it->second.needs_model;
}
bool PolicySpec::has_sign_output() const {
  return learned() && (variant == "full" || variant == "no-gate" || variant == "regression");
}
bool PolicySpec::has_gate() const { return learned() && (variant == "full" || variant == "regression"); }

Json CellRef::ToJson() const {
  Json j{{"policy", policy}, {"suite", suite}};
  if (width) j["width"] = *width;
  if (gate_scale) j["gate_scale"] = *gate_scale;
  if (slow_latency_ms) j["slow_latency_ms"] = *slow_latency_ms;
  if (!dataset.empty()) j["dataset"] = dataset;
  return j;
}

const std::vector<std::string>& EpisodeMetricNames() {
  static const std::vector<std::string> names = {"success",    "undamaged", "cycle_time_s",  "blind_cut",
                                                 "berry_loss", "skip",      "sign_accuracy", "sign_accuracy_offline"};
  return names;
}
const std::vector<std::string>& LatencyMetricNames() {
  static const std::vector<std::string> names = {"slow_latency_ms",     "fast_latency_ms", "total_latency_ms",
                                                 "slow_rate_hz",        "fast_rate_hz",    "orin_slow_latency_ms",
                                                 "orin_fast_latency_ms"};
  return names;
}
const std::vector<std::string>& SubsetNames() {
  static const std::vector<std::string> names = {"all", "in_band", "out_of_band", "s_plus", "s_minus", "s_zero"};
  return names;
}
bool IsKnownMetric(const std::string& metric) {
  const auto& e = EpisodeMetricNames();
  const auto& l = LatencyMetricNames();
  return std::find(e.begin(), e.end(), metric) != e.end() || std::find(l.begin(), l.end(), metric) != l.end();
}

const DatasetEntry* ExperimentConfig::FindDataset(const std::string& n) const {
  for (const DatasetEntry& d : datasets) {
    if (d.name == n) return &d;
  }
  return nullptr;
}
const PolicySpec* ExperimentConfig::FindPolicy(const std::string& n) const {
  for (const PolicySpec& p : policies) {
    if (p.name == n) return &p;
  }
  return nullptr;
}
const SuiteSpec* ExperimentConfig::FindSuite(const std::string& n) const {
  for (const SuiteSpec& s : evaluation.suites) {
    if (s.name == n) return &s;
  }
  return nullptr;
}
std::string ExperimentConfig::Where(const std::string& pointer) const {
  for (std::string p = pointer;; p = p.substr(0, p.rfind('/'))) {
    if (!p.empty() && lines.count(p)) return file.string() + ":" + std::to_string(lines.at(p));
    if (p.empty()) return file.string();
  }
}

namespace {

// A dataset entry from its DATASET document (after overrides).
DatasetEntry MakeDataset(const std::string& name, const fs::path& file, Json document,
                         const std::map<std::string, int>& lines) {
  DatasetEntry d;
  d.name = name;
  d.config_file = file;
  d.document = std::move(document);
  d.config = dataset::DatasetConfigFromJson(d.document, file.string(), lines);
  dataset::ResolveRolloutPolicy(file.parent_path(), file.string(), &d.config);
  d.config_hash = Sha256OfBytes(d.config.ToJson().dump());
  d.scene_count = static_cast<int>(d.config.scene_seeds.size());
  return d;
}

void ParseDatasets(ExperimentConfig* c) {
  const fs::path base = c->file.parent_path();
  for (const auto& [name, entry] : c->document.at("datasets").items()) {
    const std::string at = "/datasets/" + Token(name);
    if (name.find('@') != std::string::npos) {
      throw UsageError(c->Where(at) + ": key '" + at + "': '@' is reserved for learning-curve datasets");
    }
    const fs::path file = (base / entry.at("config").get<std::string>()).lexically_normal();
    if (!fs::is_regular_file(file)) {
      throw UsageError(c->Where(at + "/config") + ": key '" + at + "/config': no such file '" + file.string() + "'");
    }
    std::map<std::string, int> lines;
    Json document = YamlToJson(ReadFileBytes(file), file.string(), &lines);
    if (entry.contains("set")) document.merge_patch(entry.at("set"));
    try {
      c->datasets.push_back(MakeDataset(name, file, std::move(document), lines));
    } catch (const UsageError& e) {
      throw UsageError(c->Where(at) + ": key '" + at + "': " + e.what());
    }
  }
}

void ParseLearningCurve(ExperimentConfig* c) {
  if (!c->document.contains("learning_curve")) return;
  const Json& lc = c->document.at("learning_curve");
  LearningCurveSpec& s = c->learning_curve;
  s.policy = lc.at("policy").get<std::string>();
  s.datasets = lc.at("datasets").get<std::vector<std::string>>();
  s.scene_counts = lc.at("scene_counts").get<std::vector<int>>();
  std::sort(s.scene_counts.begin(), s.scene_counts.end());
  for (size_t i = 0; i < s.datasets.size(); ++i) {
    const std::string at = fmt::format("/learning_curve/datasets/{}", i);
    const DatasetEntry* d = c->FindDataset(s.datasets[i]);
    if (!d) throw UsageError(c->Where(at) + ": key '" + at + "': no dataset '" + s.datasets[i] + "' in /datasets");
    const DatasetEntry base = *d;
    for (int count : s.scene_counts) {
      if (count > base.scene_count) {
        throw UsageError(
            c->Where("/learning_curve/scene_counts") + ": key '/learning_curve/scene_counts': " +
            fmt::format("{} scenes is more than dataset '{}' has ({})", count, base.name, base.scene_count));
      }
      if (count == base.scene_count) continue;  // the dataset itself
      Json document = base.document;
      document["scenes"]["count"] = count;
      DatasetEntry derived = MakeDataset(fmt::format("{}@{}", base.name, count), base.config_file, document, {});
      derived.base = base.name;
      c->datasets.push_back(std::move(derived));
    }
  }
}

void ParseTraining(ExperimentConfig* c) {
  const Json& t = c->document.at("training");
  c->train_config_file = (c->file.parent_path() / t.at("config").get<std::string>()).lexically_normal();
  if (!fs::is_regular_file(c->train_config_file)) {
    throw UsageError(c->Where("/training/config") + ": key '/training/config': no such file '" +
                     c->train_config_file.string() + "'");
  }
  c->train_document = YamlToJson(ReadFileBytes(c->train_config_file), c->train_config_file.string(), &c->train_lines);
  if (t.contains("set")) c->train_document.merge_patch(t.at("set"));
  if (t.contains("steps")) c->train_steps = t.at("steps").get<int64_t>();
  // The training config must parse as it is (its dataset is replaced per policy).
  try {
    trainer::TrainConfigFromJson(c->train_document, c->train_config_file.string(), c->train_config_file.parent_path(),
                                 c->train_lines);
  } catch (const UsageError& e) {
    throw UsageError(c->Where("/training/config") + ": key '/training/config': " + e.what());
  }
}

void ParsePolicies(ExperimentConfig* c) {
  const std::string default_dataset = c->datasets.front().name;
  for (const auto& [name, entry] : c->document.at("policies").items()) {
    const std::string at = "/policies/" + Token(name);
    auto where = [&](const std::string& key) { return c->Where(at + "/" + key) + ": key '" + at + "/" + key + "': "; };
    PolicySpec p;
    p.name = name;
    p.type = entry.value("type", std::string("model"));
    const auto type = PolicyTable().find(p.type);
    if (type == PolicyTable().end()) {
      throw UsageError(where("type") + "unknown policy type '" + p.type + "' (known: " + PolicyTypeNames() + ")");
    }
    p.family = entry.value("family", name);
    const bool learned = type->second.needs_model;
    for (const char* key : {"variant", "dataset", "widths", "seeds", "gate_scales", "steps", "checkpoint", "dagger"}) {
      if (!learned && entry.contains(key)) {
        throw UsageError(where(key) + "a policy of type '" + p.type + "' is not trained; '" + key + "' means nothing");
      }
    }
    if (learned) {
      if (!entry.contains("variant")) throw UsageError(where("variant") + "a learned policy needs a variant");
      p.variant = entry.at("variant").get<std::string>();
      try {
        trainer::ParseVariant(p.variant, at + "/variant");
      } catch (const UsageError& e) {
        throw UsageError(where("variant") + e.what());
      }
      p.dataset = entry.value("dataset", default_dataset);
      if (!c->FindDataset(p.dataset)) {
        throw UsageError(where("dataset") + "no dataset '" + p.dataset + "' in /datasets");
      }
      p.widths = entry.contains("widths") ? entry.at("widths").get<std::vector<double>>() : std::vector<double>{1.0};
      p.seeds = entry.contains("seeds") ? entry.at("seeds").get<std::vector<uint64_t>>() : std::vector<uint64_t>{1};
      if (entry.contains("gate_scales")) {
        p.gate_scales = entry.at("gate_scales").get<std::vector<double>>();
        if (!p.has_gate() && p.gate_scales != std::vector<double>{1.0}) {
          throw UsageError(where("gate_scales") + "variant '" + p.variant + "' has no gate to scale");
        }
      }
      if (std::find(p.gate_scales.begin(), p.gate_scales.end(), 1.0) == p.gate_scales.end()) {
        throw UsageError(where("gate_scales") + "must contain 1 (the trained gate, which the comparisons use)");
      }
      p.steps = entry.value("steps", int64_t{0});
      if (entry.contains("checkpoint")) {
        p.checkpoint = (c->file.parent_path() / entry.at("checkpoint").get<std::string>()).lexically_normal();
        if (p.widths.size() != 1 || p.seeds.size() != 1) {
          throw UsageError(where("checkpoint") + "a given checkpoint is one width and one seed");
        }
        const fs::path model_config = CheckpointModelConfig(p.checkpoint);
        if (model_config.empty()) {
          throw UsageError(where("checkpoint") + "no trained model under '" + p.checkpoint.string() + "'");
        }
        const trainer::ModelConfig mc = trainer::ReadModelConfig(model_config);
        const DatasetEntry& d = *c->FindDataset(p.dataset);
        if (mc.dataset_hash != d.config_hash) {
          throw UsageError(where("checkpoint") +
                           fmt::format("the checkpoint was trained on another dataset (its dataset_hash {} in {}; "
                                       "dataset '{}' of this config has config_hash {})",
                                       mc.dataset_hash.substr(0, 12), model_config.string(), d.name,
                                       d.config_hash.substr(0, 12)));
        }
        if (trainer::VariantName(mc.variant) != p.variant) {
          throw UsageError(where("checkpoint") + "the checkpoint is variant '" + trainer::VariantName(mc.variant) +
                           "', the policy says '" + p.variant + "'");
        }
        if (std::abs(mc.width - p.widths.front()) > 1e-9) {
          throw UsageError(where("checkpoint") +
                           fmt::format("the checkpoint has width {}, the policy says {}", mc.width, p.widths.front()));
        }
      }
      if (entry.contains("dagger")) {
        const Json& dg = entry.at("dagger");
        if (!p.checkpoint.empty()) throw UsageError(where("dagger") + "a given checkpoint is not trained here");
        p.dagger_dataset = dg.at("dataset").get<std::string>();
        p.dagger_fraction = dg.value("fraction", p.dagger_fraction);
        p.dagger_aggregate = dg.value("aggregate", p.dagger_aggregate);
        const DatasetEntry* d = c->FindDataset(p.dagger_dataset);
        if (!d) throw UsageError(where("dagger/dataset") + "no dataset '" + p.dagger_dataset + "' in /datasets");
        if (d->config.rollout_fraction > 0.0) {
          throw UsageError(where("dagger/dataset") + "dataset '" + d->name +
                           "' already has a rollout policy; the round-0 model is the rollout policy here");
        }
        if (d->config.expert_switch_delay_probability > 0.0) {
          throw UsageError(where("dagger/dataset") + "dataset '" + d->name +
                           "' delays the expert's switches, which rollout episodes cannot (the model's actions run)");
        }
      }
    }
    c->policies.push_back(std::move(p));
  }
  // The report lists policies in the order the config gives them.
  auto line = [&](const PolicySpec& p) {
    const auto it = c->lines.find("/policies/" + Token(p.name));
    return it == c->lines.end() ? 0 : it->second;
  };
  std::stable_sort(c->policies.begin(), c->policies.end(),
                   [&](const PolicySpec& a, const PolicySpec& b) { return line(a) < line(b); });
}

void ParseEvaluation(ExperimentConfig* c) {
  const Json& e = c->document.at("evaluation");
  EvaluationSpec& s = c->evaluation;
  s.episodes = e.at("episodes").get<int>();
  s.seed = e.value("seed", c->seed);
  s.band_fraction = e.value("band_fraction", s.band_fraction);
  s.trajectories = e.value("trajectories", s.trajectories);
  s.split_dataset = e.value("split_dataset", c->datasets.front().name);
  const DatasetEntry* split = c->FindDataset(s.split_dataset);
  if (!split) {
    throw UsageError(c->Where("/evaluation/split_dataset") + ": key '/evaluation/split_dataset': no dataset '" +
                     s.split_dataset + "' in /datasets");
  }
  s.bunches_per_scene = split->config.bunches_per_scene;
  std::set<std::string> trained_cultivars;
  for (const DatasetEntry& d : c->datasets) {
    for (const std::string& cv : d.config.cultivars) {
      if (cv != d.config.held_out_cultivar) trained_cultivars.insert(cv);
    }
  }
  for (const auto& [name, suite] : e.at("suites").items()) {
    const std::string at = "/evaluation/suites/" + Token(name);
    SuiteSpec ss;
    ss.name = name;
    ss.held_out_cultivar = suite.value("held_out", false);
    try {
      ss.cultivar = sim::LoadCultivar(suite.at("cultivar").get<std::string>()).name;
    } catch (const std::exception& ex) {
      throw UsageError(c->Where(at + "/cultivar") + ": key '" + at + "/cultivar': " + ex.what());
    }
    if (ss.held_out_cultivar && trained_cultivars.count(ss.cultivar)) {
      throw UsageError(c->Where(at + "/cultivar") + ": key '" + at + "/cultivar': '" + ss.cultivar +
                       "' is held out but a training dataset trains on it");
    }
    if (!ss.held_out_cultivar && !trained_cultivars.count(ss.cultivar)) {
      throw UsageError(c->Where(at + "/held_out") + ": key '" + at + "/held_out': no dataset trains on '" +
                       ss.cultivar + "': mark the suite held_out: true");
    }
    s.suites.push_back(ss);
  }
  if (!c->FindSuite("test")) {
    throw UsageError(c->Where("/evaluation/suites") +
                     ": key '/evaluation/suites': a suite named 'test' (the held-out "
                     "test split of a training cultivar) is required; the comparisons default to it");
  }
  // The test bunches must be test bunches for every training dataset too: a
  // dataset with other split settings would train on them.
  for (const DatasetEntry& d : c->datasets) {
    const dataset::DatasetConfig& a = split->config;
    const dataset::DatasetConfig& b = d.config;
    if (a.seed != b.seed || a.train_fraction != b.train_fraction || a.valid_fraction != b.valid_fraction ||
        a.assign != b.assign || a.bunches_per_scene != b.bunches_per_scene) {
      throw UsageError(c->Where("/datasets/" + Token(d.base.empty() ? d.name : d.base)) + ": dataset '" + d.name +
                       "' splits its bunches differently from the evaluation's split dataset '" + split->name +
                       "' (seed, split fractions, assign, bunches per scene must match), so its training split could "
                       "hold test bunches");
    }
  }
}

void ParseLatency(ExperimentConfig* c) {
  if (!c->document.contains("latency")) return;
  const Json& l = c->document.at("latency");
  LatencySpec& s = c->latency;
  s.charge = l.value("charge", s.charge);
  s.slow_ms = l.value("slow_ms", s.slow_ms);
  s.fast_ms = l.value("fast_ms", s.fast_ms);
  s.quantum_ms = l.value("quantum_ms", s.quantum_ms);
  if (s.charge == "fixed" && !(l.contains("slow_ms") && l.contains("fast_ms"))) {
    throw UsageError(c->Where("/latency/charge") + ": key '/latency/charge': 'fixed' needs slow_ms and fast_ms");
  }
  if (l.contains("bench")) {
    const Json& b = l.at("bench");
    s.slow_iterations = b.value("slow_iterations", s.slow_iterations);
    s.fast_iterations = b.value("fast_iterations", s.fast_iterations);
    s.host_core_peak_gflops = b.value("host_core_peak_gflops", s.host_core_peak_gflops);
    s.orin_core_peak_gflops = b.value("orin_core_peak_gflops", s.orin_core_peak_gflops);
  }
  if (l.contains("slow_sweep_ms")) s.slow_sweep_ms = l.at("slow_sweep_ms").get<std::vector<double>>();
  if (l.contains("sweep_policies")) s.sweep_policies = l.at("sweep_policies").get<std::vector<std::string>>();
  for (size_t i = 0; i < s.sweep_policies.size(); ++i) {
    if (!c->FindPolicy(s.sweep_policies[i])) {
      const std::string at = fmt::format("/latency/sweep_policies/{}", i);
      throw UsageError(c->Where(at) + ": key '" + at + "': no policy '" + s.sweep_policies[i] + "' in /policies");
    }
  }
}

void ParseStatistics(ExperimentConfig* c) {
  if (!c->document.contains("statistics")) return;
  const Json& s = c->document.at("statistics");
  c->statistics.bootstrap = s.value("bootstrap", c->statistics.bootstrap);
  c->statistics.seed = s.value("seed", c->statistics.seed);
  c->statistics.confidence = s.value("confidence", c->statistics.confidence);
}

CellRef ParseCell(const ExperimentConfig& c, const Json& j, const std::string& at) {
  CellRef r;
  r.policy = j.at("policy").get<std::string>();
  auto fail = [&](const std::string& key, const std::string& message) {
    throw UsageError(c.Where(at + "/" + key) + ": key '" + at + "/" + key + "': " + message);
  };
  const PolicySpec* p = c.FindPolicy(r.policy);
  if (!p) fail("policy", "the rule refers to a missing cell: no policy '" + r.policy + "' in /policies");
  if (j.contains("width")) r.width = j.at("width").get<double>();
  if (j.contains("gate_scale")) r.gate_scale = j.at("gate_scale").get<double>();
  if (j.contains("slow_latency_ms")) r.slow_latency_ms = j.at("slow_latency_ms").get<double>();
  r.suite = j.value("suite", r.suite);
  r.dataset = j.value("dataset", std::string());
  if (!c.FindSuite(r.suite)) fail("suite", "the rule refers to a missing cell: no suite '" + r.suite + "'");
  if (r.width && (!p->learned() || std::find(p->widths.begin(), p->widths.end(), *r.width) == p->widths.end())) {
    fail("width", fmt::format("the rule refers to a missing cell: policy '{}' has no width {}", r.policy, *r.width));
  }
  if (r.gate_scale && (!p->learned() || std::find(p->gate_scales.begin(), p->gate_scales.end(), *r.gate_scale) ==
                                            p->gate_scales.end())) {
    fail("gate_scale",
         fmt::format("the rule refers to a missing cell: policy '{}' has no gate scale {}", r.policy, *r.gate_scale));
  }
  if (r.gate_scale && *r.gate_scale != 1.0 && r.suite != "test") {
    fail("suite", "cells at other gate scales are evaluated on the 'test' suite only");
  }
  if (r.slow_latency_ms) {
    const auto& sweep = c.latency.slow_sweep_ms;
    const auto& pols = c.latency.sweep_policies;
    if (std::find(sweep.begin(), sweep.end(), *r.slow_latency_ms) == sweep.end() ||
        std::find(pols.begin(), pols.end(), r.policy) == pols.end()) {
      fail("slow_latency_ms", fmt::format("the rule refers to a missing cell: no sweep cell of '{}' at {} ms", r.policy,
                                          *r.slow_latency_ms));
    }
    if (r.suite != "test") fail("suite", "sweep cells are evaluated on the 'test' suite only");
  }
  if (!r.dataset.empty()) {
    const LearningCurveSpec& lc = c.learning_curve;
    const DatasetEntry* d = c.FindDataset(r.dataset);
    const std::string base = d ? (d->base.empty() ? d->name : d->base) : "";
    const bool on_curve = d && lc.enabled() && lc.policy == r.policy &&
                          std::find(lc.datasets.begin(), lc.datasets.end(), base) != lc.datasets.end() &&
                          (d->base.empty() || std::find(lc.scene_counts.begin(), lc.scene_counts.end(),
                                                        d->scene_count) != lc.scene_counts.end());
    const bool own = p->learned() && p->dataset == r.dataset;
    if (!on_curve && !own) {
      fail("dataset", "the rule refers to a missing cell: policy '" + r.policy + "' is not trained on dataset '" +
                          r.dataset + "' (learning-curve datasets are named <dataset>@<scenes>)");
    }
    if (r.suite != "test") fail("suite", "learning-curve cells are evaluated on the 'test' suite only");
  }
  return r;
}

void ParseVerdicts(ExperimentConfig* c) {
  const auto& latency = LatencyMetricNames();
  for (const auto& [id, h] : c->document.at("verdicts").items()) {
    const std::string at = "/verdicts/" + Token(id);
    Hypothesis hyp;
    hyp.id = id;
    hyp.statement = h.at("statement").get<std::string>();
    hyp.experiment = h.at("experiment").get<std::string>();
    const Json& rules = h.at("rules");
    for (size_t i = 0; i < rules.size(); ++i) {
      const std::string rat = fmt::format("{}/rules/{}", at, i);
      const Json& r = rules[i];
      auto fail = [&](const std::string& key, const std::string& message) {
        throw UsageError(c->Where(rat + "/" + key) + ": key '" + rat + "/" + key + "': " + message);
      };
      VerdictRule rule;
      rule.pointer = rat;
      rule.metric = r.at("metric").get<std::string>();
      if (!IsKnownMetric(rule.metric)) {
        std::string known;
        for (const auto& n : EpisodeMetricNames()) known += n + ", ";
        for (const auto& n : latency) known += n + (n == latency.back() ? "" : ", ");
        fail("metric", "unknown metric '" + rule.metric + "' (known: " + known + ")");
      }
      rule.subset = r.value("subset", rule.subset);
      const auto& subsets = SubsetNames();
      if (std::find(subsets.begin(), subsets.end(), rule.subset) == subsets.end()) {
        fail("subset",
             "unknown subset '" + rule.subset + "' (known: all, in_band, out_of_band, s_plus, s_minus, s_zero)");
      }
      rule.test = r.at("test").get<std::string>();
      rule.value = r.at("value").get<double>();
      rule.cell = ParseCell(*c, r.at("cell"), rat + "/cell");
      const bool comparison = rule.test == "greater" || rule.test == "less" || rule.test == "not_worse";
      if (comparison != r.contains("baseline")) {
        fail(comparison ? "test" : "baseline",
             comparison ? "'" + rule.test + "' compares against a baseline cell: add 'baseline'"
                        : "a baseline needs a comparison test (greater, less, not_worse)");
      }
      if (r.contains("baseline")) rule.baseline = ParseCell(*c, r.at("baseline"), rat + "/baseline");
      const bool is_latency = std::find(latency.begin(), latency.end(), rule.metric) != latency.end();
      for (const CellRef* ref : {&rule.cell, rule.baseline ? &*rule.baseline : nullptr}) {
        if (!ref) continue;
        const PolicySpec& p = *c->FindPolicy(ref->policy);
        if ((is_latency || rule.metric == "sign_accuracy_offline") && !p.learned()) {
          fail("metric", "'" + rule.metric + "' is measured on exported models; '" + p.name + "' is not one");
        }
        if ((rule.metric == "sign_accuracy" || rule.metric == "sign_accuracy_offline") && !p.has_sign_output()) {
          fail("metric", "'" + p.name + "' (variant '" + p.variant + "') predicts no sign");
        }
      }
      if (is_latency && rule.subset != "all") fail("subset", "latency metrics have no subsets");
      if (rule.metric == "sign_accuracy_offline" &&
          (rule.subset != "all" && rule.subset != "in_band" && rule.subset != "out_of_band")) {
        fail("subset", "offline sign accuracy is split by band only");
      }
      hyp.rules.push_back(std::move(rule));
    }
    c->hypotheses.push_back(std::move(hyp));
  }
}

}  // namespace

ExperimentConfig LoadExperimentConfig(const fs::path& file) {
  if (!fs::is_regular_file(file)) throw UsageError("--config: no such file '" + file.string() + "'");
  ExperimentConfig c;
  c.file = file;
  c.document = YamlToJson(ReadFileBytes(file), file.string(), &c.lines);
  if (!c.document.is_object()) throw UsageError(file.string() + ": the configuration must be a mapping of keys");
  CheckConfigAgainstSchema(c.document, kSchema, file.string(), [&](const std::string& p) { return c.Where(p); });
  c.name = c.document.at("name").get<std::string>();
  c.seed = c.document.value("seed", c.seed);
  c.threads = c.document.value("threads", c.threads);
  ParseDatasets(&c);
  ParseLearningCurve(&c);
  ParseTraining(&c);
  ParsePolicies(&c);
  if (c.learning_curve.enabled()) {
    const PolicySpec* p = c.FindPolicy(c.learning_curve.policy);
    if (!p || !p->learned() || !p->checkpoint.empty()) {
      throw UsageError(c.Where("/learning_curve/policy") + ": key '/learning_curve/policy': '" +
                       c.learning_curve.policy + "' is not a policy trained by this config");
    }
    if (p->dagger()) {
      throw UsageError(c.Where("/learning_curve/policy") + ": key '/learning_curve/policy': '" +
                       c.learning_curve.policy +
                       "' is trained in a DAgger round, which the learning curve does not "
                       "vary; name an expert-only policy");
    }
  }
  ParseEvaluation(&c);
  ParseLatency(&c);
  ParseStatistics(&c);
  ParseVerdicts(&c);
  return c;
}

}  // namespace seereach::experiment
