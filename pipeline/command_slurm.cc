// `seereach slurm --config PIPELINE.yaml --array N --out SCRIPTS_DIR`:
// sbatch scripts for a job array over N shards and the merge job
// (pipeline/slurm.h, docs/cluster.md).

#include <unistd.h>

#include <climits>
#include <cstdio>

#include "pipeline/commands.h"
#include "pipeline/run_flags.h"
#include "pipeline/slurm.h"

namespace seereach::cli {
namespace {

std::string ThisExecutable() {
  char buffer[PATH_MAX];
  const ssize_t n = ::readlink("/proc/self/exe", buffer, sizeof(buffer) - 1);
  return n > 0 ? std::string(buffer, static_cast<size_t>(n)) : std::string("seereach");
}

}  // namespace

void SetupSlurmCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto flags = std::make_shared<RunFlags>();
  auto options = std::make_shared<SlurmOptions>();
  auto out = std::make_shared<std::string>();
  CLI::App* sub =
      app.add_subcommand("slurm", "write sbatch scripts: a job array over N shards and a merge job that depends on it");
  sub->add_option("--array", options->num_shards, "number of shards (array tasks)")
      ->required()
      ->check(CLI::PositiveNumber);
  sub->add_option("--out", *out, "directory for the scripts")->required();
  AddRunFlags(sub, flags.get(), /*with_sessions=*/true);
  *run = [flags, options, out]() {
    const RunConfig config = flags->Load();
    SlurmOptions o = *options;
    o.output_dir = *out;
    o.seereach_bin = ThisExecutable();
    const SlurmScripts scripts = WriteSlurmScripts(config, o);
    std::printf("wrote %s\n      %s\n      %s\n      %s\nsubmit with: %s\n", scripts.config_file.c_str(),
                scripts.shard_script.c_str(), scripts.merge_script.c_str(), scripts.submit_script.c_str(),
                scripts.submit_script.c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
