#pragma once
// The command-line form of PIPELINE.yaml, shared by `seereach run`,
// `merge` and `slurm`: each flag becomes an override of one key.

#include <cstdint>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "pipeline/run_config.h"

namespace seereach {
struct RunSummary;
}  // namespace seereach

namespace seereach::cli {

struct RunFlags {
  std::string config;
  std::vector<std::string> sessions;
  std::string sessions_dir;
  std::string session_list;
  std::string workspace;
  std::string shard;
  int threads = 0;
  uint64_t seed = 0;
  std::string log_level = "info";
  std::vector<std::string> stages;
  std::vector<std::string> sets;  // "stage.key=value"
  std::string occluder_model;     // --occluder-model: options.belief.occluder_model
  bool no_progress = false;
  CLI::App* app = nullptr;

  // The overrides the given flags make (only flags that were given).
  std::vector<ConfigOverride> Overrides() const;
  // LoadRunConfig(config, Overrides()).
  RunConfig Load() const;
};

// Adds the flags to `app`. `with_sessions`: session selection and --shard
// (run and slurm; merge reads the shards' manifests instead).
void AddRunFlags(CLI::App* app, RunFlags* flags, bool with_sessions);

// What `seereach run` and `seereach merge` print at the end: the summary,
// the manifest and, when the merged dataset was built or is current, its
// folder and its audit report.
void PrintRunSummary(const RunSummary& summary);

}  // namespace seereach::cli
