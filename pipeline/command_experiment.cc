// `seereach experiment`: trains, exports and evaluates every policy of an
// EXPERIMENTS.yaml, cached, resumable and shardable, and writes the report
// (experiment/runner.h, docs/EXPERIMENTS.md). It runs in seereach-torch
// (pipeline/torch_commands.h).

#include "pipeline/commands.h"
#include "pipeline/torch_commands.h"

namespace seereach::cli {

void SetupExperimentCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto opts = std::make_shared<ExperimentCommandOptions>();
  CLI::App* sub = app.add_subcommand(
      "experiment", "train, export and evaluate every policy of EXPERIMENTS.yaml; statistics, verdicts, report");
  sub->add_option("--config", opts->config, "experiment configuration (experiments/smoke.yaml)")->required();
  sub->add_option("--out", opts->out, "experiment directory (stages/, results.json, report.html, report.md)")
      ->required();
  sub->add_option("--phase", opts->phase, "all, or one of datasets, models, cells, report (for shards)")
      ->capture_default_str();
  sub->add_option("--shard", opts->shard,
                  "I/N: run only the stages i of the phase with i % N == I; 'slurm': from SLURM_ARRAY_TASK_ID");
  sub->add_flag("--plan", opts->plan, "list the stages and whether they are done; run nothing");
  AddGlobalOptions(sub, globals, /*with_seed=*/false);
  *run = [opts, globals]() {
    return globals->torch ? globals->torch->experiment(*opts, *globals) : ForwardToTorchExecutable("experiment");
  };
}

}  // namespace seereach::cli
