#pragma once
// EXPERIMENTS.yaml (docs/EXPERIMENTS.md, schemas/experiment_config.schema.json):
// the datasets, the policies and their training grid, the evaluation suites,
// the latency charging and the pre-registered verdict rules of one
// experiment. Everything is checked before any work starts; errors name the
// key and its line.

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/json.h"
#include "dataset/dataset.h"

namespace seereach::experiment {

// One training dataset: a DATASET.yaml with optional overrides (a JSON merge
// patch under `set`). Learning-curve datasets are derived from a named one
// with scenes.count replaced; their name is "<base>@<count>".
struct DatasetEntry {
  std::string name;
  std::filesystem::path config_file;
  Json document;  // the DATASET document after the overrides
  dataset::DatasetConfig config;
  std::string config_hash;  // what a dataset file and a checkpoint trained on it record
  std::string base;         // derived: the dataset it comes from; else empty
  int scene_count = 0;
};

// One policy of the config. `type` is a key of the policy table
// (experiment/policy_table.h); learned policies ("model") are trained per
// width x seed (or taken from a checkpoint) and evaluated per gate scale.
struct PolicySpec {
  std::string name;
  std::string type = "model";
  std::string family;   // Pareto front grouping (default: the name)
  std::string variant;  // learned: trainer variant name
  std::string dataset;  // learned: a DatasetEntry name
  std::vector<double> widths;
  std::vector<uint64_t> seeds;
  std::vector<double> gate_scales{1.0};
  int64_t steps = 0;                 // 0: the training config's
  std::filesystem::path checkpoint;  // a run trained elsewhere instead of training
  // One DAgger round (docs/EXPERIMENTS.md): the model trained on `dataset`
  // drives `dagger_fraction` of the episodes of `dagger_dataset` (its
  // configuration without a rollout policy), the replanning expert labels
  // them, and the policy's model is the one trained on that. Empty: none.
  std::string dagger_dataset;
  double dagger_fraction = 0.5;
  bool dagger_aggregate = false;  // round 1 also trains on round 0's dataset
  bool learned() const;
  bool dagger() const { return !dagger_dataset.empty(); }
  bool has_sign_output() const;  // the model predicts the sign (full, no-gate, regression)
  bool has_gate() const;         // gate scales mean something (full, regression)
};

struct SuiteSpec {
  std::string name;      // "test", "heldout"
  std::string cultivar;  // the simulator cultivar
  bool held_out_cultivar = false;
};

struct EvaluationSpec {
  int episodes = 100;  // per cell
  uint64_t seed = 1;
  double band_fraction = 0.3;  // share of starts drawn inside (1 +- eps) d*
  std::string split_dataset;   // whose test split the episodes use
  std::vector<SuiteSpec> suites;
  int trajectories = 2;       // trajectory pictures of the first this many episodes per cell
  int bunches_per_scene = 0;  // from the split dataset
};

struct LatencySpec {
  std::string charge = "measured";      // measured | fixed | none
  double slow_ms = 0.0, fast_ms = 0.0;  // fixed
  double quantum_ms = 10.0;             // measured p50 rounded up to a multiple of this, so reruns charge the same
  int slow_iterations = 50;
  int fast_iterations = 500;
  double host_core_peak_gflops = 0.0;
  double orin_core_peak_gflops = 32.0;
  std::vector<double> slow_sweep_ms;  // E9: charged slow-branch latency sweep
  std::vector<std::string> sweep_policies;
};

struct StatisticsSpec {
  int bootstrap = 2000;
  uint64_t seed = 1;
  double confidence = 0.95;
};

struct LearningCurveSpec {
  std::string policy;  // a learned policy; trained on every dataset size below
  std::vector<std::string> datasets;
  std::vector<int> scene_counts;
  bool enabled() const { return !policy.empty(); }
};

// Which cell a verdict rule reads: pooled over the training seeds.
struct CellRef {
  std::string policy;
  std::optional<double> width;       // default: the policy's first width
  std::optional<double> gate_scale;  // default: 1
  std::string suite = "test";
  std::optional<double> slow_latency_ms;  // a sweep cell; default: the charged latency
  std::string dataset;                    // a learning-curve dataset; default: the policy's
  Json ToJson() const;
};

// metric (subset) of cell, against a threshold (at_least / at_most) or
// against baseline's on the same episodes (greater / less / not_worse by a
// margin; paired bootstrap; unpaired between suites).
struct VerdictRule {
  std::string metric;
  std::string subset = "all";
  CellRef cell;
  std::optional<CellRef> baseline;
  std::string test;
  double value = 0.0;
  std::string pointer;  // where in the config, for messages
};

struct Hypothesis {
  std::string id;  // H1 ... H6 (or any id)
  std::string statement;
  std::string experiment;          // E1 ... E10
  std::vector<VerdictRule> rules;  // all must hold
};

struct ExperimentConfig {
  std::string name;
  uint64_t seed = 1;
  int threads = 2;
  std::filesystem::path file;
  Json document;
  std::map<std::string, int> lines;
  std::vector<DatasetEntry> datasets;  // declared first, then derived
  std::filesystem::path train_config_file;
  Json train_document;
  std::map<std::string, int> train_lines;
  int64_t train_steps = 0;  // 0: the training config's
  std::vector<PolicySpec> policies;
  EvaluationSpec evaluation;
  LatencySpec latency;
  StatisticsSpec statistics;
  LearningCurveSpec learning_curve;
  std::vector<Hypothesis> hypotheses;

  const DatasetEntry* FindDataset(const std::string& name) const;
  const PolicySpec* FindPolicy(const std::string& name) const;
  const SuiteSpec* FindSuite(const std::string& name) const;
  // "FILE:LINE" of a JSON pointer (its nearest ancestor with a line).
  std::string Where(const std::string& pointer) const;
};

// The metrics a rule may name, and the subsets.
const std::vector<std::string>& EpisodeMetricNames();  // bootstrapped over episodes
const std::vector<std::string>& LatencyMetricNames();  // from the runtime bench
const std::vector<std::string>& SubsetNames();
bool IsKnownMetric(const std::string& metric);

// Reads and checks EXPERIMENTS.yaml: the schema, every dataset and the
// training config (through their own loaders), policy types and variants,
// the learning curve, verdict rules against the cells the config defines,
// and checkpoints against the dataset they must have been trained on.
// Throws UsageError naming the key and its line.
ExperimentConfig LoadExperimentConfig(const std::filesystem::path& file);

}  // namespace seereach::experiment
