// `seereach merge`: the shard workspaces of one run into one workspace and
// its merged dataset (pipeline/merge.h).

#include "pipeline/commands.h"
#include "pipeline/merge.h"
#include "pipeline/run_flags.h"

namespace fs = std::filesystem;

namespace seereach::cli {
namespace {

struct MergeCommandOptions {
  std::vector<std::string> shards;
  int num_shards = 0;
};

}  // namespace

void SetupMergeCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto flags = std::make_shared<RunFlags>();
  auto opts = std::make_shared<MergeCommandOptions>();
  CLI::App* sub = app.add_subcommand(
      "merge", "merge the workspaces of `seereach run --shard I/N` into one workspace and its dataset");
  sub->add_option("shard_workspaces", opts->shards, "the N shard workspaces");
  sub->add_option("--shards", opts->num_shards, "take WORKSPACE/shards/1..N (the layout of `seereach slurm`)")
      ->check(CLI::PositiveNumber);
  AddRunFlags(sub, flags.get(), /*with_sessions=*/false);
  *run = [flags, opts]() {
    const RunConfig config = flags->Load();
    if (config.workspace.empty()) throw UsageError("merge: give --workspace (or 'workspace:' in --config)");
    if (opts->num_shards > 0 && !opts->shards.empty()) {
      throw UsageError("merge: give shard workspaces or --shards N, not both");
    }
    MergeOptions options;
    options.workspace = config.workspace;
    options.num_threads = ResolveThreads(config.threads);
    if (opts->num_shards > 0) {
      options.shard_workspaces = SlurmShardWorkspaces(fs::absolute(config.workspace), opts->num_shards);
    } else {
      for (const std::string& s : opts->shards) options.shard_workspaces.emplace_back(s);
    }
    const RunSummary summary = MergeShards(options);
    PrintRunSummary(summary);
    return summary.exit_code();
  };
}

}  // namespace seereach::cli
