#pragma once
// The stages `seereach run` orchestrates, as a table: name, the inputs it
// reads (the session and earlier stages), its options with their defaults,
// and the function that runs it into a fresh output directory. The runner
// (pipeline/run.h) knows nothing else about a stage.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "core/json.h"

namespace seereach {

// What a session stage gets to run.
struct StageContext {
  std::filesystem::path session_dir;
  // The committed output directory of each stage named in `inputs`.
  std::map<std::string, std::filesystem::path> input_dirs;
  // Where to write; does not exist yet. The runner moves it into place.
  std::filesystem::path output_dir;
  Json options;  // the stage's defaults overlaid with the configuration
  uint64_t seed = 0;
  int num_threads = 1;
};

struct StageDefinition {
  std::string name;
  // "session" and/or names of earlier stages.
  std::vector<std::string> inputs;
  // Every option the stage takes, with its default (the configuration
  // schema lists the same keys under options/<name>).
  Json default_options;
  // Bumped when the stage's output changes for the same inputs, so caches
  // made by older builds are not reused.
  int version = 1;
  // Runs the stage; returns deterministic counts for the manifest. Throws
  // InputError / UsageError / std::exception: the session is rejected.
  std::function<Json(const StageContext&)> run;
};

// The per-session stages, in pipeline order.
const std::vector<StageDefinition>& SessionStages();
const StageDefinition* FindSessionStage(const std::string& name);

// The dataset step over every accepted session: concatenated labels, the
// sample plans, and (when available) one audit over everything.
struct DatasetSession {
  std::string name;  // workspace folder name
  std::filesystem::path session_dir;
  std::map<std::string, std::filesystem::path> stage_dirs;  // committed stage outputs
};
struct DatasetContext {
  std::vector<DatasetSession> sessions;  // sorted by name
  std::filesystem::path output_dir;      // does not exist yet
  Json audit_options;
  int num_threads = 1;
  Json rejected = Json::array();  // [{name, stage, reason}], recorded in dataset.json
};
// Names of the stages whose outputs the dataset step reads, when enabled.
bool AuditStageAvailable();
Json AuditDefaultOptions();
// Writes labels.jsonl, labels.csv, plans/NAME.json, audit/ and dataset.json.
// Returns deterministic counts.
Json BuildDataset(const DatasetContext& context);

}  // namespace seereach
