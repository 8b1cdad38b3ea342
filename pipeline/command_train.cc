// `seereach train`: trains the sign-aware policy from TRAIN.yaml, resumes,
// runs as one rank of a data-parallel job, or measures throughput
// (trainer/train.h, docs/trainer.md).

#include <cstdio>

#include <fmt/format.h>

#include "pipeline/commands.h"
#include "trainer/train.h"

namespace seereach::cli {
namespace {

struct TrainCommandOptions {
  std::string config;
  std::string out;
  std::string dataset;
  bool resume = false;
  bool bench = false;
  trainer::DistributedOptions distributed;
  trainer::BenchOptions bench_options;
};

}  // namespace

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
  sub->add_option("--master-addr", opts->distributed.master_addr, "address of rank 0's TCPStore")->capture_default_str();
  sub->add_option("--master-port", opts->distributed.master_port, "port of rank 0's TCPStore")->capture_default_str();
  sub->add_flag("--bench", opts->bench, "measure training samples/s per width on random inputs (no --config)");
  sub->add_option("--bench-widths", opts->bench_options.widths, "widths to measure")->capture_default_str();
  sub->add_option("--bench-size", opts->bench_options.image_size, "image height = width, px")->capture_default_str();
  sub->add_option("--bench-batch", opts->bench_options.batch_size, "batch size")->capture_default_str();
  sub->add_option("--bench-steps", opts->bench_options.steps, "steps per repeat")->capture_default_str();
  AddGlobalOptions(sub, globals, /*with_seed=*/false);
  *run = [opts, globals]() {
    if (opts->bench) {
      trainer::InitTorchThreads(globals->threads > 0 ? globals->threads : 2);
      std::printf("width  samples/s  step_ms  slow_params  fast_params  slow_MMAC  fast_MMAC\n");
      for (const trainer::BenchRow& r : trainer::RunTrainBench(opts->bench_options)) {
        std::printf("%5.2f  %9.1f  %7.1f  %11lld  %11lld  %9.2f  %9.3f\n", r.width, r.samples_per_s, r.step_ms,
                    static_cast<long long>(r.slow_params), static_cast<long long>(r.fast_params), r.slow_macs / 1e6,
                    r.fast_macs / 1e6);
      }
      return ExitCode::kSuccess;
    }
    if (opts->config.empty() || opts->out.empty()) throw UsageError("train: --config and --out are required");
    trainer::TrainOptions o;
    o.config = trainer::LoadTrainConfig(opts->config);
    if (!opts->dataset.empty()) o.config.dataset = opts->dataset;
    if (globals->threads > 0) o.config.threads = globals->threads;
    o.config.document = o.config.ToJson();
    o.config_file = opts->config;
    o.out_dir = opts->out;
    o.resume = opts->resume;
    o.distributed = trainer::DistributedFromEnvironment(opts->distributed);
    // Thread pools are sized before any tensor work.
    trainer::InitTorchThreads(o.config.threads);
    const trainer::TrainSummary s = trainer::Train(o);
    if (o.distributed.rank == 0) std::printf("%s\n", s.ToText().c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
