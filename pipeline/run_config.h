#pragma once
// The configuration of `seereach run` / `merge` / `slurm`: PIPELINE.yaml and
// the same settings as command-line flags (flags win). Both are turned into
// one JSON document, checked against schemas/pipeline_config.schema.json
// (unknown keys and wrong types are usage errors naming the key and, for
// the file, its line), then into a RunConfig.

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/json.h"

namespace seereach {

// `--shard I/N`: the I-th of N deterministic subsets, 1 <= I <= N.
struct ShardSpec {
  int index = 1;
  int count = 1;
  bool sharded() const { return count > 1; }
  std::string ToString() const { return std::to_string(index) + "/" + std::to_string(count); }
};
// Throws UsageError naming `what` for anything but "I/N" with 1 <= I <= N.
ShardSpec ParseShardSpec(const std::string& text, const std::string& what = "--shard");

// Resource requests for the generated sbatch scripts.
struct SlurmConfig {
  std::string job_name = "seereach";
  std::string partition;  // empty: the cluster's default partition
  std::string account;    // empty: the user's default account
  int cpus_per_task = 2;
  int mem_mb = 4096;
  std::string time_limit = "02:00:00";
  int merge_cpus = 2;
  int merge_mem_mb = 4096;
  std::string merge_time_limit = "01:00:00";
  // The seereach executable as the compute nodes see it; empty: this one.
  std::string seereach_bin;
  // Extra `#SBATCH` arguments (e.g. "--qos=normal") and shell lines run
  // before seereach (e.g. "module load gcc"), in every job.
  std::vector<std::string> sbatch_extra;
  std::vector<std::string> setup;
};

struct RunConfig {
  // Sessions: explicit directories, every subdirectory of sessions_dir, and
  // the lines of session_list (one directory per line, '#' comments), all
  // together. Absolute once loaded.
  std::vector<std::filesystem::path> sessions;
  std::filesystem::path sessions_dir;
  std::filesystem::path session_list;
  std::filesystem::path workspace;
  ShardSpec shard;
  int threads = 0;  // 0 = all cores
  uint64_t seed = 0;
  // The session stages to run, a prefix-closed subset of the stage table
  // (each stage needs the ones it reads); empty = all.
  std::vector<std::string> stages;
  // Per stage: option name -> value, as validated by the schema. Missing
  // options take the stage's defaults.
  Json stage_options = Json::object();
  SlurmConfig slurm;
  bool show_progress = true;
  // The config file, when there was one (the Slurm scripts pass it on).
  std::filesystem::path config_file;
  // The validated JSON document (file merged with flags), absolute paths.
  Json document = Json::object();

  bool IsValid(std::string* error) const;
};

// One setting given on the command line, as a JSON pointer into the config
// document and its value.
struct ConfigOverride {
  std::string pointer;  // "/workspace", "/options/belief/samples"
  Json value;
  std::string origin;  // "--workspace", "--set belief.samples=512"
};

// Loads the config file (may be empty: flags only), applies the overrides,
// resolves relative paths (file: against the file's directory; flags:
// against the current directory) and validates. Throws UsageError naming
// the key for unknown keys, wrong types and bad values.
RunConfig LoadRunConfig(const std::filesystem::path& config_file, const std::vector<ConfigOverride>& overrides);

// The session directories of the config, sorted by directory name, each
// name once (the name is the session's folder in the workspace). Throws
// UsageError for a missing directory or list, or a repeated name.
std::vector<std::filesystem::path> ResolveSessions(const RunConfig& config);

// The subset of `sessions` (as sorted by ResolveSessions) for a shard:
// round-robin over the sorted names, so shards differ by at most one.
std::vector<std::filesystem::path> ShardSessions(const std::vector<std::filesystem::path>& sessions,
                                                 const ShardSpec& shard);

}  // namespace seereach
