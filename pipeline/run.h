#pragma once
// `seereach run`: every stage of every session into a workspace, cached,
// resumable after a crash, shardable; then the merged dataset.
//
// WORKSPACE/
//   sessions/NAME/STAGE/     one folder per session and stage: the stage's
//                            outputs and stage.json (schemas/stage_stamp):
//                            the cache key and the outputs' hashes
//   dataset/                 labels.jsonl, labels.csv, plans/NAME.json,
//                            audit/, dataset.json (unsharded runs, merge)
//   run_manifest.json        what this run did (schemas/run_manifest)
//   cache/                   session file hashes by (size, mtime)
//
// A stage's cache key is the sha256 of its name, stage version, seereach
// version, effective options, seed and the content hashes of its inputs
// (the session's files, the upstream stages' outputs). It is skipped when
// its folder holds a stamp with the same key and outputs whose hashes
// match the stamp. Otherwise it runs into a hidden sibling folder, which
// is renamed into place only when complete, so `kill -9` at any moment
// leaves either the old folder or the new one; the next run cleans up the
// hidden leftovers and redoes only what is missing. Everything under
// sessions/ and dataset/ is a function of the inputs, options and seed:
// byte-identical for any thread count, any interruption, any sharding.
// Only run_manifest.json (durations, what ran or was skipped) and cache/
// differ between runs.

#include <filesystem>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/json.h"
#include "pipeline/run_config.h"

namespace seereach {

inline constexpr const char* kRunManifestFileName = "run_manifest.json";
inline constexpr const char* kStageStampFileName = "stage.json";
inline constexpr const char* kDatasetDirName = "dataset";
inline constexpr const char* kSessionsDirName = "sessions";

struct StageRecord {
  std::string stage;
  // "ran", "skipped" (cache hit), "failed" (session rejected here) or
  // "not_run" (an earlier stage failed).
  std::string outcome;
  std::string key;
  Json inputs = Json::object();   // input name -> sha256
  Json options = Json::object();  // effective options
  std::string output_sha256;
  double duration_s = 0;
  std::string error;
  Json counts = Json::object();
};

struct SessionRecord {
  std::string name;
  std::filesystem::path session_dir;
  bool rejected = false;
  std::string reject_stage;
  std::string reason;
  std::vector<StageRecord> stages;
  double duration_s = 0;
};

struct DatasetRecord {
  std::string outcome = "not_run";  // ran, skipped, failed, not_run (sharded run)
  std::string key;
  std::string output_sha256;
  double duration_s = 0;
  std::string error;
  Json counts = Json::object();
};

struct RunSummary {
  std::string command = "run";  // or "merge"
  ShardSpec shard;
  int num_threads = 1;
  std::vector<SessionRecord> sessions;
  DatasetRecord dataset;
  // sha256 of what determines the outputs (stages, effective options,
  // seed): shards of one run agree on it, merge checks it.
  std::string settings_sha256;
  Json settings = Json::object();
  double wall_s = 0;
  std::filesystem::path workspace;
  std::filesystem::path manifest_file;

  int num_rejected() const;
  int CountStages(const std::string& outcome) const;
  // 0 all good, 3 some session rejected, 1 the dataset step failed.
  ExitCode exit_code() const;
  std::string ToText() const;
};

// Runs the pipeline as configured. Throws UsageError (nothing written) for
// an invalid configuration, missing session directories or a workspace in
// use by another run; a bad session is rejected and the others go on.
RunSummary RunPipeline(const RunConfig& config);

// The settings document behind settings_sha256 (also used by merge and slurm).
Json RunSettings(const RunConfig& config);
// The enabled session stages in order; UsageError for unknown or
// unavailable stages, or a stage without the stages it reads.
std::vector<std::string> EnabledStages(const RunConfig& config);
bool AuditEnabled(const RunConfig& config);

// Manifest I/O (schemas/run_manifest.schema.json).
Json RunManifestToJson(const RunSummary& summary, bool complete);
RunSummary ReadRunManifest(const std::filesystem::path& file, bool* complete);

// An exclusive lock on a workspace (flock on WORKSPACE/.lock), released
// when the object goes or the process dies. Throws UsageError when another
// process holds it.
class WorkspaceLock {
 public:
  explicit WorkspaceLock(const std::filesystem::path& workspace);
  ~WorkspaceLock();
  WorkspaceLock(const WorkspaceLock&) = delete;
  WorkspaceLock& operator=(const WorkspaceLock&) = delete;

 private:
  int fd_ = -1;
};

// Removes hidden leftovers of interrupted writes (".NAME.run",
// ".NAME.tmp-*", ".NAME.staging-*") directly inside `dir`, except `.lock`.
void RemoveHiddenLeftovers(const std::filesystem::path& dir);

// Moves the complete folder `staging` to `target` in one rename, replacing
// an older `target` (RENAME_EXCHANGE, then the old one is deleted).
void CommitDirectory(const std::filesystem::path& staging, const std::filesystem::path& target);

// Builds (or finds cached) WORKSPACE/dataset from the accepted sessions of
// `summary`; fills summary->dataset.
void UpdateDataset(const RunConfig& config, RunSummary* summary);

}  // namespace seereach
