#include "pipeline/run.h"

#include <fcntl.h>
#include <stdio.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <thread>

#include "core/atomic_file.h"
#include "core/log.h"
#include "core/parallel.h"
#include "core/progress.h"
#include "pipeline/run_hash.h"
#include "pipeline/run_stages.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) { return std::chrono::duration<double>(Clock::now() - since).count(); }

Json TreeToJson(const std::vector<TreeFile>& files, bool with_mtime) {
  Json array = Json::array();
  for (const TreeFile& f : files) {
    Json j{{"path", f.path}, {"size", f.size}, {"sha256", f.sha256}};
    if (with_mtime) j["mtime_ns"] = f.mtime_ns;
    array.push_back(std::move(j));
  }
  return array;
}

std::vector<TreeFile> TreeFromJson(const Json& array) {
  std::vector<TreeFile> files;
  for (const Json& j : array) {
    files.push_back(TreeFile{j.at("path").get<std::string>(), j.at("size").get<uint64_t>(),
                             j.value("mtime_ns", int64_t{0}), j.at("sha256").get<std::string>()});
  }
  return files;
}

// The outputs of a stage folder: every file but the stamp.
std::vector<TreeFile> StageOutputs(const fs::path& dir) {
  std::vector<TreeFile> files = ListTree(dir);
  files.erase(
      std::remove_if(files.begin(), files.end(), [](const TreeFile& f) { return f.path == kStageStampFileName; }),
      files.end());
  return files;
}

// The session's content hash, through the (size, mtime) cache in
// WORKSPACE/cache/sessions/NAME.json.
std::string SessionDigest(const fs::path& session_dir, const fs::path& cache_file) {
  std::vector<TreeFile> previous;
  if (fs::exists(cache_file)) {
    try {
      const Json j = ReadJsonFile(cache_file);
      if (j.value("format", "") == "seereach.hash_cache") previous = TreeFromJson(j.at("files"));
    } catch (const std::exception&) {
      previous.clear();  // a damaged cache only costs a re-hash
    }
  }
  if (!fs::exists(session_dir / "session.json")) {
    throw InputError(
        Issue{(session_dir / "session.json").string(), "", "", "no session.json in the session directory"});
  }
  const std::vector<TreeFile> files = ListTree(session_dir, previous);
  bool changed = files.size() != previous.size();
  for (size_t i = 0; !changed && i < files.size(); ++i) {
    changed = files[i].path != previous[i].path || files[i].size != previous[i].size ||
              files[i].mtime_ns != previous[i].mtime_ns || files[i].sha256 != previous[i].sha256;
  }
  if (changed) {
    WriteJsonFile(cache_file, Json{{"format", "seereach.hash_cache"}, {"files", TreeToJson(files, true)}});
  }
  return TreeDigest(files);
}

Json EffectiveOptions(const Json& defaults, const Json& stage_options, const std::string& stage) {
  Json effective = defaults;
  if (stage_options.contains(stage)) {
    for (const auto& [key, value] : stage_options.at(stage).items()) effective[key] = value;
  }
  return effective;
}

std::string StageKey(const StageDefinition& stage, const Json& options, uint64_t seed, const Json& inputs) {
  const Json key_document{{"stage", stage.name},
                          {"stage_version", stage.version},
                          {"seereach_version", SEEREACH_VERSION},
                          {"options", options},
                          {"seed", seed},
                          {"inputs", inputs}};
  return Sha256OfBytes(DumpJson(key_document));
}

Json StampJson(const std::string& stage, const std::string& key, const Json& options, uint64_t seed, const Json& inputs,
               const std::vector<TreeFile>& outputs, const Json& counts) {
  return Json{{"format", "seereach.stage_stamp"},
              {"format_version", 1},
              {"stage", stage},
              {"key", key},
              {"seereach_version", SEEREACH_VERSION},
              {"options", options},
              {"seed", seed},
              {"inputs", inputs},
              {"outputs", TreeToJson(outputs, false)},
              {"output_sha256", TreeDigest(outputs)},
              {"counts", counts}};
}

// A cached stage folder: its stamp has `key` and its outputs still hash to
// what the stamp says. Returns the stamp, or null.
Json CachedStamp(const fs::path& dir, const std::string& key) {
  const fs::path stamp_file = dir / kStageStampFileName;
  if (!fs::exists(stamp_file)) return nullptr;
  Json stamp;
  try {
    stamp = ReadJsonFile(stamp_file);
    if (!ValidateJsonSchema(stamp, "stage_stamp.schema.json", stamp_file.string()).empty()) return nullptr;
  } catch (const std::exception&) {
    return nullptr;
  }
  if (stamp.at("key") != key) return nullptr;
  if (TreeDigest(StageOutputs(dir)) != stamp.at("output_sha256").get<std::string>()) return nullptr;
  return stamp;
}

// Runs `fn(staging)` into WORKSPACE-side hidden folder next to `target`,
// stamps it, and commits it. Returns the stamp.
template <typename F>
Json RunIntoFolder(const fs::path& target, const std::string& stage, const std::string& key, const Json& options,
                   uint64_t seed, const Json& inputs, F&& fn) {
  const fs::path staging = target.parent_path() / ("." + target.filename().string() + ".run");
  fs::remove_all(staging);
  fs::create_directories(target.parent_path());
  const Json counts = fn(staging);
  if (!fs::is_directory(staging)) fs::create_directories(staging);
  const std::vector<TreeFile> outputs = StageOutputs(staging);
  const Json stamp = StampJson(stage, key, options, seed, inputs, outputs, counts);
  WriteJsonFile(staging / kStageStampFileName, stamp);
  CommitDirectory(staging, target);
  return stamp;
}

std::string ErrorText(const std::exception& e) {
  if (const auto* input = dynamic_cast<const InputError*>(&e)) {
    std::string text;
    for (const Issue& issue : input->issues()) text += (text.empty() ? "" : "; ") + issue.ToString();
    return text;
  }
  return e.what();
}

SessionRecord ProcessSession(const fs::path& session_dir, const RunConfig& config, const fs::path& workspace,
                             const std::vector<std::string>& stages, int stage_threads, Progress* progress) {
  const auto start = Clock::now();
  SessionRecord record;
  record.name = session_dir.filename().string();
  record.session_dir = session_dir;
  const fs::path session_ws = workspace / kSessionsDirName / record.name;
  fs::create_directories(session_ws);
  RemoveHiddenLeftovers(session_ws);
  std::map<std::string, std::string> hashes;  // input name -> sha256
  std::map<std::string, fs::path> stage_dirs;
  for (const std::string& name : stages) {
    const StageDefinition& stage = *FindSessionStage(name);
    StageRecord r;
    r.stage = name;
    r.options = EffectiveOptions(stage.default_options, config.stage_options, name);
    const fs::path target = session_ws / name;
    if (record.rejected) {
      r.outcome = "not_run";
      fs::remove_all(target);  // stale output of an older run would look current
      record.stages.push_back(std::move(r));
      if (progress) progress->Advance();
      continue;
    }
    const auto stage_start = Clock::now();
    try {
      for (const std::string& input : stage.inputs) {
        if (input == "session" && !hashes.count("session")) {
          hashes["session"] =
              SessionDigest(session_dir, workspace / "cache" / kSessionsDirName / (record.name + ".json"));
        }
        r.inputs[input] = hashes.at(input);
      }
      r.key = StageKey(stage, r.options, config.seed, r.inputs);
      Json stamp = CachedStamp(target, r.key);
      if (!stamp.is_null()) {
        r.outcome = "skipped";
      } else {
        StageContext context;
        context.session_dir = session_dir;
        for (const std::string& input : stage.inputs) {
          if (input != "session") context.input_dirs[input] = stage_dirs.at(input);
        }
        context.options = r.options;
        context.seed = config.seed;
        context.num_threads = stage_threads;
        stamp = RunIntoFolder(target, name, r.key, r.options, config.seed, r.inputs, [&](const fs::path& out) {
          context.output_dir = out;
          return stage.run(context);
        });
        r.outcome = "ran";
      }
      r.output_sha256 = stamp.at("output_sha256").get<std::string>();
      r.counts = stamp.at("counts");
      hashes[name] = r.output_sha256;
      stage_dirs[name] = target;
    } catch (const std::exception& e) {
      r.outcome = "failed";
      r.error = ErrorText(e);
      record.rejected = true;
      record.reject_stage = name;
      record.reason = r.error;
      fs::remove_all(session_ws / ("." + name + ".run"));
      fs::remove_all(target);
    }
    r.duration_s = Seconds(stage_start);
    record.stages.push_back(std::move(r));
    if (progress) progress->Advance();
  }
  record.duration_s = Seconds(start);
  return record;
}

std::string SessionLine(const SessionRecord& r) {
  std::string line = "session " + r.name + ": ";
  if (r.rejected) line += "REJECTED at " + r.reject_stage + ": " + r.reason;
  else line += "ok";
  line += " (";
  for (size_t i = 0; i < r.stages.size(); ++i) {
    const StageRecord& s = r.stages[i];
    line += (i ? ", " : "") + s.stage + " " + s.outcome;
    if (s.outcome == "ran") line += " " + fmt::format("{:.1f} s", s.duration_s);
  }
  return line + ")";
}

}  // namespace

int RunSummary::num_rejected() const {
  return static_cast<int>(
      std::count_if(sessions.begin(), sessions.end(), [](const SessionRecord& s) { return s.rejected; }));
}

int RunSummary::CountStages(const std::string& outcome) const {
  int n = 0;
  for (const SessionRecord& s : sessions) {
    for (const StageRecord& r : s.stages) n += r.outcome == outcome;
  }
  return n;
}

ExitCode RunSummary::exit_code() const {
  if (dataset.outcome == "failed") return ExitCode::kError;
  if (num_rejected() > 0) return ExitCode::kRejected;
  return ExitCode::kSuccess;
}

std::string RunSummary::ToText() const {
  std::string text =
      fmt::format("{}: {} sessions ({} ok, {} rejected){}; stages: {} ran, {} skipped (cached), {} failed\n", command,
                  sessions.size(), sessions.size() - num_rejected(), num_rejected(),
                  shard.sharded() ? ", shard " + shard.ToString() : "", CountStages("ran"), CountStages("skipped"),
                  CountStages("failed"));
  if (dataset.outcome != "not_run") {
    text += "dataset: " + dataset.outcome;
    if (dataset.outcome == "failed") text += ": " + dataset.error;
    text += "\n";
  }
  if (num_rejected() > 0) {
    text += "rejected sessions:\n";
    for (const SessionRecord& s : sessions) {
      if (s.rejected) text += "  " + s.name + " (" + s.reject_stage + "): " + s.reason + "\n";
    }
  }
  // Per stage: time summed over the sessions that ran it (sessions run in
  // parallel, so the sums exceed the wall time).
  std::vector<std::pair<std::string, std::pair<double, int>>> stage_times;
  for (const SessionRecord& s : sessions) {
    for (const StageRecord& r : s.stages) {
      auto it = std::find_if(stage_times.begin(), stage_times.end(), [&](const auto& t) { return t.first == r.stage; });
      if (it == stage_times.end()) it = stage_times.insert(stage_times.end(), {r.stage, {0.0, 0}});
      if (r.outcome == "ran") {
        it->second.first += r.duration_s;
        ++it->second.second;
      }
    }
  }
  if (!stage_times.empty()) {
    text += "stage time (summed over sessions):";
    for (const auto& [stage, t] : stage_times) text += fmt::format(" {} {:.2f} s ({} ran);", stage, t.first, t.second);
    text.back() = '\n';
  }
  if (dataset.outcome != "not_run") text += fmt::format("dataset step {:.2f} s\n", dataset.duration_s);
  text += fmt::format("wall time {:.2f} s, {} threads\n", wall_s, num_threads);
  return text;
}

WorkspaceLock::WorkspaceLock(const fs::path& workspace) {
  fs::create_directories(workspace);
  const fs::path lock = workspace / ".lock";
  fd_ = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw UsageError("cannot open " + lock.string() + ": " + std::strerror(errno));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    ::close(fd_);
    fd_ = -1;
    throw UsageError("workspace " + workspace.string() + " is in use by another seereach process");
  }
}

WorkspaceLock::~WorkspaceLock() {
  if (fd_ >= 0) ::close(fd_);  // closing releases the flock
}

void RemoveHiddenLeftovers(const fs::path& dir) {
  if (!fs::is_directory(dir)) return;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (name.size() > 1 && name[0] == '.' && name != ".lock") fs::remove_all(entry.path());
  }
}

void CommitDirectory(const fs::path& staging, const fs::path& target) {
  const std::string parent = target.parent_path().string();
  if (fs::exists(target)) {
    if (::renameat2(AT_FDCWD, staging.c_str(), AT_FDCWD, target.c_str(), RENAME_EXCHANGE) != 0) {
      throw std::runtime_error("cannot swap " + staging.string() + " into " + target.string() + ": " +
                               std::strerror(errno));
    }
    fs::remove_all(staging);  // now the old folder
  } else if (::rename(staging.c_str(), target.c_str()) != 0) {
    throw std::runtime_error("cannot rename " + staging.string() + " to " + target.string() + ": " +
                             std::strerror(errno));
  }
  const int fd = ::open(parent.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

std::vector<std::string> EnabledStages(const RunConfig& config) {
  std::vector<std::string> enabled;
  for (const StageDefinition& s : SessionStages()) {
    if (config.stages.empty() || std::count(config.stages.begin(), config.stages.end(), s.name))
      enabled.push_back(s.name);
  }
  for (const std::string& name : config.stages) {
    if (name == "audit") {
      if (!AuditStageAvailable()) throw UsageError("stage 'audit' is not available in this build of seereach");
      continue;
    }
    if (!FindSessionStage(name)) throw UsageError("stage '" + name + "' is not available in this build of seereach");
  }
  for (const std::string& name : enabled) {
    for (const std::string& input : FindSessionStage(name)->inputs) {
      if (input != "session" && !std::count(enabled.begin(), enabled.end(), input)) {
        throw UsageError("stage '" + name + "' reads the output of '" + input + "': enable it too");
      }
    }
  }
  return enabled;
}

bool AuditEnabled(const RunConfig& config) {
  if (!AuditStageAvailable()) return false;
  if (config.stages.empty()) return true;
  return std::count(config.stages.begin(), config.stages.end(), "audit") > 0;
}

Json RunSettings(const RunConfig& config) {
  Json options = Json::object();
  for (const std::string& name : EnabledStages(config)) {
    options[name] = EffectiveOptions(FindSessionStage(name)->default_options, config.stage_options, name);
  }
  const bool audit = AuditEnabled(config);
  if (audit) options["audit"] = EffectiveOptions(AuditDefaultOptions(), config.stage_options, "audit");
  Json stages = EnabledStages(config);
  if (audit) stages.push_back("audit");
  return Json{{"seereach_version", SEEREACH_VERSION}, {"stages", stages}, {"options", options}, {"seed", config.seed}};
}

Json RunManifestToJson(const RunSummary& s, bool complete) {
  Json sessions = Json::array();
  for (const SessionRecord& r : s.sessions) {
    Json stages = Json::array();
    for (const StageRecord& st : r.stages) {
      Json j{{"stage", st.stage},   {"outcome", st.outcome},       {"options", st.options},
             {"inputs", st.inputs}, {"duration_s", st.duration_s}, {"counts", st.counts}};
      if (!st.key.empty()) j["key"] = st.key;
      if (!st.output_sha256.empty()) j["output_sha256"] = st.output_sha256;
      if (!st.error.empty()) j["error"] = st.error;
      stages.push_back(std::move(j));
    }
    Json j{{"name", r.name},
           {"session_dir", r.session_dir.string()},
           {"rejected", r.rejected},
           {"duration_s", r.duration_s},
           {"stages", stages}};
    if (r.rejected) {
      j["reject_stage"] = r.reject_stage;
      j["reason"] = r.reason;
    }
    sessions.push_back(std::move(j));
  }
  Json dataset{{"outcome", s.dataset.outcome}, {"duration_s", s.dataset.duration_s}, {"counts", s.dataset.counts}};
  if (!s.dataset.key.empty()) dataset["key"] = s.dataset.key;
  if (!s.dataset.output_sha256.empty()) dataset["output_sha256"] = s.dataset.output_sha256;
  if (!s.dataset.error.empty()) dataset["error"] = s.dataset.error;
  return Json{{"format", "seereach.run_manifest"},
              {"format_version", 1},
              {"seereach_version", SEEREACH_VERSION},
              {"command", s.command},
              {"complete", complete},
              {"shard", Json{{"index", s.shard.index}, {"count", s.shard.count}}},
              {"threads", s.num_threads},
              {"settings", s.settings},
              {"settings_sha256", s.settings_sha256},
              {"wall_s", s.wall_s},
              {"summary", Json{{"sessions", s.sessions.size()},
                               {"rejected", s.num_rejected()},
                               {"stages_ran", s.CountStages("ran")},
                               {"stages_skipped", s.CountStages("skipped")},
                               {"stages_failed", s.CountStages("failed")}}},
              {"sessions", sessions},
              {"dataset", dataset}};
}

RunSummary ReadRunManifest(const fs::path& file, bool* complete) {
  const Json j = ReadJsonFile(file);
  RequireJsonSchema(j, "run_manifest.schema.json", file.string());
  RunSummary s;
  s.command = j.at("command").get<std::string>();
  *complete = j.at("complete").get<bool>();
  s.shard = ShardSpec{j.at("shard").at("index").get<int>(), j.at("shard").at("count").get<int>()};
  s.num_threads = j.at("threads").get<int>();
  s.settings = j.at("settings");
  s.settings_sha256 = j.at("settings_sha256").get<std::string>();
  s.wall_s = j.at("wall_s").get<double>();
  for (const Json& js : j.at("sessions")) {
    SessionRecord r;
    r.name = js.at("name").get<std::string>();
    r.session_dir = js.at("session_dir").get<std::string>();
    r.rejected = js.at("rejected").get<bool>();
    r.reject_stage = js.value("reject_stage", "");
    r.reason = js.value("reason", "");
    r.duration_s = js.at("duration_s").get<double>();
    for (const Json& jst : js.at("stages")) {
      StageRecord st;
      st.stage = jst.at("stage").get<std::string>();
      st.outcome = jst.at("outcome").get<std::string>();
      st.options = jst.at("options");
      st.inputs = jst.at("inputs");
      st.duration_s = jst.at("duration_s").get<double>();
      st.counts = jst.at("counts");
      st.key = jst.value("key", "");
      st.output_sha256 = jst.value("output_sha256", "");
      st.error = jst.value("error", "");
      r.stages.push_back(std::move(st));
    }
    s.sessions.push_back(std::move(r));
  }
  return s;
}

void UpdateDataset(const RunConfig& config, RunSummary* summary) {
  const auto start = Clock::now();
  DatasetRecord& d = summary->dataset;
  const fs::path target = summary->workspace / kDatasetDirName;
  DatasetContext context;
  context.num_threads = summary->num_threads;
  context.audit_options =
      AuditEnabled(config) ? EffectiveOptions(AuditDefaultOptions(), config.stage_options, "audit") : Json(nullptr);
  Json inputs = Json::array();
  for (const SessionRecord& r : summary->sessions) {
    if (r.rejected) {
      // The reason without the session's location, so the dataset does not
      // depend on where the sessions are mounted.
      std::string reason = r.reason;
      const std::string dir = r.session_dir.string();
      for (size_t at; !dir.empty() && (at = reason.find(dir)) != std::string::npos;)
        reason.replace(at, dir.size(), r.name);
      context.rejected.push_back(Json{{"name", r.name}, {"stage", r.reject_stage}, {"reason", reason}});
      continue;
    }
    DatasetSession ds;
    ds.name = r.name;
    ds.session_dir = r.session_dir;
    Json hashes = Json::object();
    for (const StageRecord& st : r.stages) {
      ds.stage_dirs[st.stage] = summary->workspace / kSessionsDirName / r.name / st.stage;
      hashes[st.stage] = st.output_sha256;
      for (const auto& [name, hash] : st.inputs.items()) {
        if (name == "session") hashes["session"] = hash;
      }
    }
    inputs.push_back(Json{{"name", r.name}, {"hashes", hashes}});
    context.sessions.push_back(std::move(ds));
  }
  const Json options{{"audit", context.audit_options}, {"rejected", context.rejected}};
  const Json key_inputs{{"sessions", inputs}};
  d.key = Sha256OfBytes(DumpJson(Json{
      {"stage", "dataset"}, {"seereach_version", SEEREACH_VERSION}, {"options", options}, {"inputs", key_inputs}}));
  try {
    Json stamp = CachedStamp(target, d.key);
    if (!stamp.is_null()) {
      d.outcome = "skipped";
    } else {
      stamp = RunIntoFolder(target, "dataset", d.key, options, config.seed, key_inputs, [&](const fs::path& out) {
        context.output_dir = out;
        return BuildDataset(context);
      });
      d.outcome = "ran";
    }
    d.output_sha256 = stamp.at("output_sha256").get<std::string>();
    d.counts = stamp.at("counts");
  } catch (const std::exception& e) {
    d.outcome = "failed";
    d.error = ErrorText(e);
    fs::remove_all(summary->workspace / ("." + std::string(kDatasetDirName) + ".run"));
  }
  d.duration_s = Seconds(start);
}

RunSummary RunPipeline(const RunConfig& config) {
  const auto start = Clock::now();
  std::string error;
  if (!config.IsValid(&error)) throw UsageError(error);
  const std::vector<std::string> stages = EnabledStages(config);
  const std::vector<fs::path> all_sessions = ResolveSessions(config);
  const std::vector<fs::path> sessions = ShardSessions(all_sessions, config.shard);

  RunSummary summary;
  summary.shard = config.shard;
  summary.settings = RunSettings(config);
  summary.settings_sha256 = Sha256OfBytes(DumpJson(summary.settings));
  summary.workspace = fs::absolute(config.workspace).lexically_normal();
  summary.manifest_file = summary.workspace / kRunManifestFileName;
  const int threads = config.threads > 0 ? config.threads : std::max(1u, std::thread::hardware_concurrency());
  summary.num_threads = threads;

  WorkspaceLock lock(summary.workspace);
  RemoveHiddenLeftovers(summary.workspace);
  RemoveHiddenLeftovers(summary.workspace / kSessionsDirName);
  RemoveHiddenLeftovers(summary.workspace / "cache" / kSessionsDirName);

  // Sessions in parallel, the rest of the threads inside each stage.
  const int n = static_cast<int>(sessions.size());
  const int workers = std::max(1, std::min(threads, n));
  const int stage_threads = std::max(1, threads / workers);
  const bool terminal = config.show_progress && Progress::StderrIsTerminal();
  std::unique_ptr<Progress> progress;
  if (terminal) progress = std::make_unique<Progress>("seereach run", sessions.size() * stages.size());
  summary.sessions.resize(sessions.size());
  std::vector<bool> done(sessions.size(), false);
  std::mutex mutex;
  ParallelFor(n, workers, [&](int i) {
    SessionRecord record =
        ProcessSession(sessions[i], config, summary.workspace, stages, stage_threads, progress.get());
    std::lock_guard<std::mutex> guard(mutex);
    if (!terminal || record.rejected) SEEREACH_LOG_INFO("{}", SessionLine(record));
    summary.sessions[i] = std::move(record);
    done[i] = true;
    // The manifest of the sessions done so far: a killed run still tells
    // what it had finished.
    RunSummary partial = summary;
    partial.sessions.clear();
    for (size_t k = 0; k < done.size(); ++k) {
      if (done[k]) partial.sessions.push_back(summary.sessions[k]);
    }
    partial.wall_s = Seconds(start);
    WriteJsonFile(summary.manifest_file, RunManifestToJson(partial, false));
  });
  if (progress) progress->Finish();
  if (!config.shard.sharded()) UpdateDataset(config, &summary);
  summary.wall_s = Seconds(start);
  WriteJsonFile(summary.manifest_file, RunManifestToJson(summary, true));
  return summary;
}

}  // namespace seereach
