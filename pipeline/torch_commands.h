#pragma once
// The commands that run libtorch — `train`, `export model` and `experiment`
// — execute in a second executable, `seereach-torch`, installed beside
// `seereach`. libtorch's static initialisers cost about 0.35 s at every
// process start (docs/BENCHMARKS.md, "Start-up and BLAS threads"), so `seereach` itself does
// not link it: it parses these commands' options like any other (help and
// usage errors stay local) and then replaces itself by `seereach-torch`
// with the same arguments. `seereach-torch` is the whole CLI with these
// commands run in process.

#include <string>
#include <vector>

#include "pipeline/cli.h"
#include "trainer/train.h"

namespace seereach::cli {

struct TrainCommandOptions {
  std::string config;
  std::string out;
  std::string dataset;
  bool resume = false;
  bool bench = false;
  trainer::DistributedOptions distributed;
  trainer::BenchOptions bench_options;
};

struct ExportModelCommandOptions {
  std::string checkpoint, out;
  std::string format = "native";
  bool int8 = false;
  bool overwrite = false;
  std::string calibration_dataset, calibration_split;
  int calibration_samples = 256;
};

struct ExperimentCommandOptions {
  std::string config;
  std::string out;
  std::string phase = "all";
  std::string shard;
  bool plan = false;
};

// The in-process implementations (seereach_pipeline_torch).
struct TorchCommands {
  ExitCode (*train)(const TrainCommandOptions& options, const GlobalOptions& globals);
  ExitCode (*export_model)(const ExportModelCommandOptions& options, const GlobalOptions& globals);
  ExitCode (*experiment)(const ExperimentCommandOptions& options, const GlobalOptions& globals);
};
const TorchCommands& InProcessTorchCommands();

// The file name of the second executable, looked up beside the running one.
inline constexpr char kTorchExecutableName[] = "seereach-torch";

// Replaces this process by `seereach-torch` with the arguments `Main` was
// given. Returns only on failure: it throws InputError naming the path it
// looked for and `command` ("export model").
ExitCode ForwardToTorchExecutable(const char* command);

}  // namespace seereach::cli
