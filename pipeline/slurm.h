#pragma once
// `seereach slurm --config PIPELINE.yaml --array N --out SCRIPTS_DIR`:
// sbatch scripts that run the pipeline as a job array over N shards and
// merge them in a job that starts only when every array task succeeded.
//
// SCRIPTS_DIR/pipeline.yaml  the effective configuration (file + flags,
//                            absolute paths; JSON is YAML) the jobs read
// SCRIPTS_DIR/shard.sbatch   array 1-N: `seereach run --shard $TASK/N
//                            --workspace WORKSPACE/shards/$TASK`
// SCRIPTS_DIR/merge.sbatch   `seereach merge --shards N` into WORKSPACE
// SCRIPTS_DIR/submit.sh      submits both, the merge with
//                            --dependency=afterok:<array job id>
// docs/cluster.md explains resources, logs and resuming a failed task.

#include <filesystem>
#include <string>

#include "pipeline/run_config.h"

namespace seereach {

struct SlurmOptions {
  int num_shards = 1;
  std::filesystem::path output_dir;
  std::filesystem::path seereach_bin;  // used when the config names none
  bool IsValid(std::string* error) const;
};

struct SlurmScripts {
  std::filesystem::path config_file, shard_script, merge_script, submit_script;
};

SlurmScripts WriteSlurmScripts(const RunConfig& config, const SlurmOptions& options);

// Single-quotes `text` for a POSIX shell.
std::string ShellQuote(const std::string& text);

}  // namespace seereach
