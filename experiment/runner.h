#pragma once
// `seereach experiment`: the train -> export -> evaluate chain of an
// EXPERIMENTS.yaml (docs/EXPERIMENTS.md). Every stage (dataset build,
// training, export, latency bench, offline sign accuracy, evaluation cell)
// lives in DIR/stages/<kind>/<key>/, where key is the SHA-256 of the
// stage's inputs (its upstream keys, its settings, the program version); a
// stage whose folder holds a stamp with its key is done, so a rerun does no
// work, and a killed run resumes (datasets and training runs continue from
// their parts and checkpoints). Phases split the work for Slurm arrays:
// the stages of one phase are independent, and `--shard I/N` runs the ones
// with index % N == I.

#include <filesystem>
#include <string>
#include <vector>

#include "core/json.h"
#include "experiment/config.h"

namespace seereach::experiment {

enum class Phase { kAll, kDatasets, kModels, kCells, kReport };
Phase ParsePhase(const std::string& name);  // throws UsageError
const char* PhaseName(Phase phase);

struct ExperimentOptions {
  std::filesystem::path config_file;
  std::filesystem::path out_dir;
  int threads = 0;  // 0: the config's
  Phase phase = Phase::kAll;
  int shard_index = 0;
  int shard_count = 1;
  bool plan_only = false;  // list the stages and whether they are done; run nothing
  bool IsValid(std::string* error) const;
};

struct StageCounts {
  int total = 0, done_before = 0, run = 0, other_shards = 0;
};

struct ExperimentSummary {
  StageCounts datasets, trainings, exports, benches, signs, cells;
  bool report_written = false;
  std::filesystem::path report_html, results_json, report_md;
  double total_time_s = 0.0;
  std::vector<std::string> plan;  // one line per stage (plan_only)
  std::string ToText() const;
};

// Validates the config (LoadExperimentConfig), then runs the phase. Throws
// UsageError for a bad config or options and InputError for a stage whose
// upstream output is missing (another shard's, not run yet).
ExperimentSummary RunExperiment(const ExperimentOptions& options);

}  // namespace seereach::experiment
