// `seereach experiment`: trains, exports and evaluates every policy of an
// EXPERIMENTS.yaml, cached, resumable and shardable, and writes the report
// (experiment/runner.h, docs/EXPERIMENTS.md).

#include <cstdio>

#include "dataset/dataset.h"
#include "experiment/runner.h"
#include "pipeline/commands.h"
#include "trainer/train.h"

namespace seereach::cli {
namespace {

struct ExperimentCommandOptions {
  std::string config;
  std::string out;
  std::string phase = "all";
  std::string shard;
  bool plan = false;
};

}  // namespace

void SetupExperimentCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto opts = std::make_shared<ExperimentCommandOptions>();
  CLI::App* sub = app.add_subcommand(
      "experiment", "train, export and evaluate every policy of EXPERIMENTS.yaml; statistics, verdicts, report");
  sub->add_option("--config", opts->config, "experiment configuration (experiments/smoke.yaml)")->required();
  sub->add_option("--out", opts->out, "experiment directory (stages/, results.json, report.html, report.md)")->required();
  sub->add_option("--phase", opts->phase, "all, or one of datasets, models, cells, report (for shards)")
      ->capture_default_str();
  sub->add_option("--shard", opts->shard,
                  "I/N: run only the stages i of the phase with i % N == I; 'slurm': from SLURM_ARRAY_TASK_ID");
  sub->add_flag("--plan", opts->plan, "list the stages and whether they are done; run nothing");
  AddGlobalOptions(sub, globals, /*with_seed=*/false);
  *run = [opts, globals]() {
    experiment::ExperimentOptions o;
    o.config_file = opts->config;
    o.out_dir = opts->out;
    o.threads = globals->threads;
    o.phase = experiment::ParsePhase(opts->phase);
    o.plan_only = opts->plan;
    if (!opts->shard.empty()) std::tie(o.shard_index, o.shard_count) = dataset::ParseShardSpec(opts->shard);
    // libtorch's pools are sized before any tensor work (training runs in-process).
    trainer::InitTorchThreads(globals->threads > 0 ? globals->threads : 2);
    const experiment::ExperimentSummary s = experiment::RunExperiment(o);
    if (o.plan_only) {
      for (const std::string& line : s.plan) std::printf("%s\n", line.c_str());
    }
    std::printf("%s\n", s.ToText().c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
