// `seereach train`: trains the sign-aware policy from TRAIN.yaml, resumes,
// runs as one rank of a data-parallel job, or measures throughput
// (trainer/train.h, docs/trainer.md). It runs in seereach-torch
// (pipeline/torch_commands.h).

#include "pipeline/commands.h"
#include "pipeline/torch_commands.h"

namespace seereach::cli {

void SetupTrainCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto opts = std::make_shared<TrainCommandOptions>();
  CLI::App* sub = app.add_subcommand(
      "train", "train the sign-aware policy (libtorch): every variant, checkpoints, resume, data-parallel ranks");
  sub->add_option("--config", opts->config, "training configuration (experiments/smoke-train.yaml)");
  sub->add_option("--out", opts->out, "run directory (checkpoints/, metrics.csv, metrics.jsonl, curve.svg)");
  sub->add_option("--dataset", opts->dataset, "use this dataset file instead of the configuration's");
  sub->add_flag("--resume", opts->resume, "continue the run in --out from its last checkpoint (bit-identical)");
  sub->add_option("--rank", opts->distributed.rank, "this process's rank (default: SLURM_PROCID, else 0)");
  sub->add_option("--world-size", opts->distributed.world_size, "number of ranks (default: SLURM_NTASKS, else 1)");
  sub->add_option("--master-addr", opts->distributed.master_addr, "address of rank 0's TCPStore")
      ->capture_default_str();
  sub->add_option("--master-port", opts->distributed.master_port, "port of rank 0's TCPStore")->capture_default_str();
  sub->add_flag("--bench", opts->bench, "measure training samples/s per width on random inputs (no --config)");
  sub->add_option("--bench-widths", opts->bench_options.widths, "widths to measure")->capture_default_str();
  sub->add_option("--bench-size", opts->bench_options.image_size, "image height = width, px")->capture_default_str();
  sub->add_option("--bench-batch", opts->bench_options.batch_size, "batch size")->capture_default_str();
  sub->add_option("--bench-steps", opts->bench_options.steps, "steps per repeat")->capture_default_str();
  AddGlobalOptions(sub, globals, /*with_seed=*/false);
  *run = [opts, globals]() {
    return globals->torch ? globals->torch->train(*opts, *globals) : ForwardToTorchExecutable("train");
  };
}

}  // namespace seereach::cli
