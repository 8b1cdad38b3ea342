// The libtorch commands run in process, in `seereach-torch`
// (pipeline/torch_commands.h).

#include "pipeline/torch_commands.h"

#include <cstdio>
#include <tuple>

#include "dataset/dataset.h"
#include "experiment/runner.h"
#include "policy_export/export_model.h"
#include "trainer/train.h"

namespace seereach::cli {
namespace {

ExitCode RunTrain(const TrainCommandOptions& opts, const GlobalOptions& globals) {
  if (opts.bench) {
    trainer::InitTorchThreads(globals.threads > 0 ? globals.threads : 2);
    std::printf("width  samples/s  step_ms  slow_params  fast_params  slow_MMAC  fast_MMAC\n");
    for (const trainer::BenchRow& r : trainer::RunTrainBench(opts.bench_options)) {
      std::printf("%5.2f  %9.1f  %7.1f  %11lld  %11lld  %9.2f  %9.3f\n", r.width, r.samples_per_s, r.step_ms,
                  static_cast<long long>(r.slow_params), static_cast<long long>(r.fast_params), r.slow_macs / 1e6,
                  r.fast_macs / 1e6);
    }
    return ExitCode::kSuccess;
  }
  if (opts.config.empty() || opts.out.empty()) throw UsageError("train: --config and --out are required");
  trainer::TrainOptions o;
  o.config = trainer::LoadTrainConfig(opts.config);
  if (!opts.dataset.empty()) o.config.dataset = opts.dataset;
  if (globals.threads > 0) o.config.threads = globals.threads;
  o.config.document = o.config.ToJson();
  o.config_file = opts.config;
  o.out_dir = opts.out;
  o.resume = opts.resume;
  o.distributed = trainer::DistributedFromEnvironment(opts.distributed);
  // Thread pools are sized before any tensor work.
  trainer::InitTorchThreads(o.config.threads);
  const trainer::TrainSummary s = trainer::Train(o);
  if (o.distributed.rank == 0) std::printf("%s\n", s.ToText().c_str());
  return ExitCode::kSuccess;
}

ExitCode RunExportModel(const ExportModelCommandOptions& opts, const GlobalOptions&) {
  policy_export::ExportModelOptions options;
  options.checkpoint = opts.checkpoint;
  options.format = opts.format == "onnx" ? policy_export::ExportFormat::kOnnx : policy_export::ExportFormat::kNative;
  options.int8 = opts.int8;
  options.out_dir = opts.out;
  options.overwrite = opts.overwrite;
  options.calibration_dataset = opts.calibration_dataset;
  options.calibration_split = opts.calibration_split;
  options.calibration_samples = opts.calibration_samples;
  const policy_export::ExportModelSummary summary = policy_export::ExportModel(options);
  std::printf("%s\n", summary.ToText().c_str());
  return ExitCode::kSuccess;
}

ExitCode RunExperiment(const ExperimentCommandOptions& opts, const GlobalOptions& globals) {
  experiment::ExperimentOptions o;
  o.config_file = opts.config;
  o.out_dir = opts.out;
  o.threads = globals.threads;
  o.phase = experiment::ParsePhase(opts.phase);
  o.plan_only = opts.plan;
  if (!opts.shard.empty()) std::tie(o.shard_index, o.shard_count) = dataset::ParseShardSpec(opts.shard);
  // libtorch's pools are sized before any tensor work (training runs in-process).
  trainer::InitTorchThreads(globals.threads > 0 ? globals.threads : 2);
  const experiment::ExperimentSummary s = experiment::RunExperiment(o);
  if (o.plan_only) {
    for (const std::string& line : s.plan) std::printf("%s\n", line.c_str());
  }
  std::printf("%s\n", s.ToText().c_str());
  return ExitCode::kSuccess;
}

}  // namespace

const TorchCommands& InProcessTorchCommands() {
  static constexpr TorchCommands kCommands{RunTrain, RunExportModel, RunExperiment};
  return kCommands;
}

}  // namespace seereach::cli
