// `seereach run --config PIPELINE.yaml` (or the same as flags): every stage
// of every session into a workspace, cached and resumable (pipeline/run.h).

#include "pipeline/commands.h"
#include "pipeline/run.h"
#include "pipeline/run_flags.h"

namespace seereach::cli {

void SetupRunCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto flags = std::make_shared<RunFlags>();
  CLI::App* sub = app.add_subcommand(
      "run", "run the pipeline over many sessions: cached, resumable after kill -9, shardable (docs/pipeline.md)");
  AddRunFlags(sub, flags.get(), /*with_sessions=*/true);
  *run = [flags]() {
    const RunConfig config = flags->Load();
    const RunSummary summary = RunPipeline(config);
    PrintRunSummary(summary);
    return summary.exit_code();
  };
}

}  // namespace seereach::cli
