#include "pipeline/merge.h"

#include <algorithm>
#include <chrono>
#include <map>
#include <set>

#include "core/log.h"
#include "pipeline/run_hash.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

// Copies `from` to `target` through a hidden staging folder.
void CopyStageFolder(const fs::path& from, const fs::path& target, const std::string& expected_sha256) {
  const fs::path staging = target.parent_path() / ("." + target.filename().string() + ".run");
  fs::remove_all(staging);
  fs::create_directories(target.parent_path());
  fs::copy(from, staging, fs::copy_options::recursive);
  std::vector<TreeFile> files = ListTree(staging);
  files.erase(
      std::remove_if(files.begin(), files.end(), [](const TreeFile& f) { return f.path == kStageStampFileName; }),
      files.end());
  if (TreeDigest(files) != expected_sha256) {
    fs::remove_all(staging);
    throw InputError(
        Issue{from.string(), "", "", "the stage's files do not hash to what its shard's manifest recorded"});
  }
  CommitDirectory(staging, target);
}

bool SameStamp(const fs::path& a, const fs::path& b) {
  const fs::path sa = a / kStageStampFileName;
  const fs::path sb = b / kStageStampFileName;
  if (!fs::exists(sa) || !fs::exists(sb)) return false;
  return Sha256OfFile(sa) == Sha256OfFile(sb);
}

}  // namespace

bool MergeOptions::IsValid(std::string* error) const {
  if (shard_workspaces.empty()) {
    *error = "merge: no shard workspaces";
    return false;
  }
  if (workspace.empty()) {
    *error = "merge: no output workspace (--workspace)";
    return false;
  }
  return true;
}

std::vector<fs::path> SlurmShardWorkspaces(const fs::path& workspace, int num_shards) {
  std::vector<fs::path> shards;
  for (int i = 1; i <= num_shards; ++i) shards.push_back(workspace / "shards" / std::to_string(i));
  return shards;
}

RunSummary MergeShards(const MergeOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  std::string error;
  if (!options.IsValid(&error)) throw UsageError(error);
  for (const fs::path& shard : options.shard_workspaces) {
    if (!fs::is_directory(shard)) throw UsageError("shard workspace '" + shard.string() + "' does not exist");
  }

  // Read and cross-check every shard's manifest before touching anything.
  std::vector<RunSummary> shards;
  std::set<int> indices;
  std::map<std::string, size_t> session_shard;
  for (const fs::path& dir : options.shard_workspaces) {
    const fs::path file = dir / kRunManifestFileName;
    if (!fs::exists(file)) throw InputError(Issue{file.string(), "", "", "no run manifest: the shard has not run yet"});
    bool complete = false;
    RunSummary s = ReadRunManifest(file, &complete);
    if (!complete)
      throw InputError(Issue{file.string(), "", "/complete", "the shard's run did not finish; run it again"});
    if (s.command != "run") throw InputError(Issue{file.string(), "", "/command", "not the manifest of a shard run"});
    if (!shards.empty() && s.settings_sha256 != shards.front().settings_sha256) {
      throw InputError(Issue{file.string(), "", "/settings_sha256",
                             "settings differ from those of " + options.shard_workspaces.front().string()});
    }
    if (s.shard.count != static_cast<int>(options.shard_workspaces.size())) {
      throw InputError(Issue{file.string(), "", "/shard/count",
                             "shard of " + std::to_string(s.shard.count) + ", but " +
                                 std::to_string(options.shard_workspaces.size()) + " shard workspaces were given"});
    }
    if (!indices.insert(s.shard.index).second) {
      throw InputError(Issue{file.string(), "", "/shard/index", "shard " + s.shard.ToString() + " given twice"});
    }
    for (const SessionRecord& r : s.sessions) {
      if (session_shard.count(r.name)) {
        throw InputError(Issue{file.string(), "session " + r.name, "/sessions", "session is in two shards"});
      }
      session_shard[r.name] = shards.size();
    }
    s.workspace = dir;
    shards.push_back(std::move(s));
  }

  RunSummary summary;
  summary.command = "merge";
  summary.num_threads = options.num_threads;
  summary.settings = shards.front().settings;
  summary.settings_sha256 = shards.front().settings_sha256;
  summary.workspace = fs::absolute(options.workspace).lexically_normal();
  summary.manifest_file = summary.workspace / kRunManifestFileName;
  WorkspaceLock lock(summary.workspace);
  RemoveHiddenLeftovers(summary.workspace);
  RemoveHiddenLeftovers(summary.workspace / kSessionsDirName);

  for (const auto& [name, index] : session_shard) {  // sorted by name
    const RunSummary& shard = shards[index];
    // A named copy: clang before 16 cannot capture a structured binding.
    const std::string& session_name = name;
    const SessionRecord& record = *std::find_if(shard.sessions.begin(), shard.sessions.end(),
                                                [&](const SessionRecord& r) { return r.name == session_name; });
    const fs::path target_session = summary.workspace / kSessionsDirName / name;
    const fs::path source_session = shard.workspace / kSessionsDirName / name;
    if (fs::equivalent(shard.workspace, summary.workspace)) {
      summary.sessions.push_back(record);
      continue;
    }
    fs::create_directories(target_session);
    RemoveHiddenLeftovers(target_session);
    for (const StageRecord& st : record.stages) {
      const fs::path target = target_session / st.stage;
      if (st.output_sha256.empty()) {
        fs::remove_all(target);  // failed or not run: as the shard left it
        continue;
      }
      if (!SameStamp(source_session / st.stage, target))
        CopyStageFolder(source_session / st.stage, target, st.output_sha256);
    }
    summary.sessions.push_back(record);
  }

  RunConfig config;
  config.seed = summary.settings.at("seed").get<uint64_t>();
  config.stages = summary.settings.at("stages").get<std::vector<std::string>>();
  config.stage_options = summary.settings.at("options");
  UpdateDataset(config, &summary);
  summary.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  WriteJsonFile(summary.manifest_file, RunManifestToJson(summary, true));
  return summary;
}

}  // namespace seereach
