#include "pipeline/run_config.h"

#include <algorithm>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>

#include "core/atomic_file.h"
#include "core/config_file.h"
#include "core/error.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

constexpr const char* kSchema = "pipeline_config.schema.json";

std::string Line(const std::string& file, int line) { return line > 0 ? file + ":" + std::to_string(line) : file; }

// Sets `value` at `pointer`, creating the objects on the way.
void SetAt(Json* document, const std::string& pointer, const Json& value, const std::string& origin) {
  Json* node = document;
  size_t pos = 1;
  while (pos <= pointer.size()) {
    const size_t next = std::min(pointer.find('/', pos), pointer.size());
    const std::string token = pointer.substr(pos, next - pos);
    if (node->is_null()) *node = Json::object();
    if (!node->is_object()) throw UsageError(origin + ": '" + pointer + "' is not inside an object");
    node = &(*node)[token];
    pos = next + 1;
  }
  *node = value;
}

std::string ResolvePath(const std::string& path, const fs::path& base) {
  fs::path p(path);
  if (p.is_relative()) p = base / p;
  return p.lexically_normal().string();
}

void ResolvePaths(Json* document, const std::string& pointer, const fs::path& base) {
  if (pointer == "/sessions") {
    if (document->contains("sessions") && (*document)["sessions"].is_array()) {
      for (Json& s : (*document)["sessions"]) {
        if (s.is_string()) s = ResolvePath(s.get<std::string>(), base);
      }
    }
    return;
  }
  const Json::json_pointer ptr(pointer);
  if (document->contains(ptr) && (*document)[ptr].is_string()) {
    (*document)[ptr] = ResolvePath((*document)[ptr].get<std::string>(), base);
  }
}

const std::vector<std::string>& PathKeys() {
  static const std::vector<std::string> keys = {"/sessions", "/sessions_dir", "/session_list", "/workspace"};
  return keys;
}

template <typename T>
T Get(const Json& object, const char* key, T fallback) {
  return object.contains(key) ? object.at(key).get<T>() : fallback;
}

}  // namespace

ShardSpec ParseShardSpec(const std::string& text, const std::string& what) {
  static const std::regex pattern("^([0-9]{1,6})/([0-9]{1,6})$");
  std::smatch m;
  if (!std::regex_match(text, m, pattern)) {
    throw UsageError(what + " must be I/N (the I-th of N shards, 1 <= I <= N), not '" + text + "'");
  }
  ShardSpec shard{std::stoi(m[1]), std::stoi(m[2])};
  if (shard.count < 1 || shard.index < 1 || shard.index > shard.count) {
    throw UsageError(what + " '" + text + "': need 1 <= I <= N (shards are numbered from 1)");
  }
  return shard;
}

RunConfig LoadRunConfig(const fs::path& config_file, const std::vector<ConfigOverride>& overrides) {
  Json document = Json::object();
  std::map<std::string, int> lines;
  std::map<std::string, std::string> origins;  // pointer -> flag, for overrides
  const std::string file = config_file.string();
  fs::path absolute_config;
  if (!config_file.empty()) {
    if (!fs::is_regular_file(config_file)) throw UsageError("--config: no such file '" + file + "'");
    absolute_config = fs::absolute(config_file).lexically_normal();
    document = YamlToJson(ReadFileBytes(config_file), file, &lines);
    if (!document.is_object()) throw UsageError(file + ": the configuration must be a mapping of keys");
    for (const std::string& key : PathKeys()) ResolvePaths(&document, key, absolute_config.parent_path());
  }
  Json flags = Json::object();
  for (const ConfigOverride& o : overrides) {
    SetAt(&flags, o.pointer, o.value, o.origin);
    origins[o.pointer] = o.origin;
  }
  for (const std::string& key : PathKeys()) ResolvePaths(&flags, key, fs::current_path());
  document.merge_patch(flags);

  // Names the key, and where it was given: the file's line or the flag.
  auto where = [&](const std::string& pointer) {
    for (std::string p = pointer;; p = p.substr(0, p.rfind('/'))) {
      if (origins.count(p)) return origins.at(p);
      if (lines.count(p) && !p.empty()) return Line(file, lines.at(p));
      if (p.empty()) return config_file.empty() ? std::string("command line") : file;
    }
  };
  CheckConfigAgainstSchema(document, kSchema, file, where);

  RunConfig config;
  config.document = document;
  config.config_file = absolute_config;
  for (const Json& s : Get<Json>(document, "sessions", Json::array()))
    config.sessions.emplace_back(s.get<std::string>());
  config.sessions_dir = Get<std::string>(document, "sessions_dir", "");
  config.session_list = Get<std::string>(document, "session_list", "");
  config.workspace = Get<std::string>(document, "workspace", "");
  if (document.contains("shard")) {
    config.shard = ParseShardSpec(document.at("shard").get<std::string>(),
                                  origins.count("/shard") ? origins.at("/shard") : where("/shard") + ": shard");
  }
  config.threads = Get<int>(document, "threads", 0);
  config.seed = Get<uint64_t>(document, "seed", 0);
  config.show_progress = Get<bool>(document, "progress", true);
  config.stages = Get<std::vector<std::string>>(document, "stages", {});
  config.stage_options = Get<Json>(document, "options", Json::object());
  const Json slurm = Get<Json>(document, "slurm", Json::object());
  SlurmConfig& s = config.slurm;
  s.job_name = Get<std::string>(slurm, "job_name", s.job_name);
  s.partition = Get<std::string>(slurm, "partition", s.partition);
  s.account = Get<std::string>(slurm, "account", s.account);
  s.cpus_per_task = Get<int>(slurm, "cpus_per_task", s.cpus_per_task);
  s.mem_mb = Get<int>(slurm, "mem_mb", s.mem_mb);
  s.time_limit = Get<std::string>(slurm, "time", s.time_limit);
  s.merge_cpus = Get<int>(slurm, "merge_cpus", s.merge_cpus);
  s.merge_mem_mb = Get<int>(slurm, "merge_mem_mb", s.merge_mem_mb);
  s.merge_time_limit = Get<std::string>(slurm, "merge_time", s.merge_time_limit);
  s.seereach_bin = Get<std::string>(slurm, "seereach_bin", s.seereach_bin);
  s.sbatch_extra = Get<std::vector<std::string>>(slurm, "sbatch_extra", {});
  s.setup = Get<std::vector<std::string>>(slurm, "setup", {});
  return config;
}

bool RunConfig::IsValid(std::string* error) const {
  if (workspace.empty()) {
    *error = "no workspace: give --workspace or 'workspace:' in the configuration";
    return false;
  }
  if (sessions.empty() && sessions_dir.empty() && session_list.empty()) {
    *error =
        "no sessions: give session directories, --sessions-dir, --session-list or the same keys in the configuration";
    return false;
  }
  if (threads < 0) {
    *error = "threads must be >= 0";
    return false;
  }
  if (shard.count < 1 || shard.index < 1 || shard.index > shard.count) {
    *error = "shard must be I/N with 1 <= I <= N";
    return false;
  }
  return true;
}

std::vector<fs::path> ResolveSessions(const RunConfig& config) {
  std::vector<fs::path> sessions;
  for (const fs::path& s : config.sessions) {
    if (!fs::is_directory(s)) throw UsageError("session directory '" + s.string() + "' does not exist");
    sessions.push_back(s);
  }
  if (!config.sessions_dir.empty()) {
    if (!fs::is_directory(config.sessions_dir)) {
      throw UsageError("sessions directory '" + config.sessions_dir.string() + "' does not exist");
    }
    const fs::path workspace = fs::weakly_canonical(config.workspace);
    for (const auto& entry : fs::directory_iterator(config.sessions_dir)) {
      const std::string name = entry.path().filename().string();
      if (!entry.is_directory() || name.empty() || name[0] == '.') continue;
      if (!config.workspace.empty() && fs::weakly_canonical(entry.path()) == workspace) continue;
      sessions.push_back(entry.path().lexically_normal());
    }
  }
  if (!config.session_list.empty()) {
    std::ifstream in(config.session_list);
    if (!in) throw UsageError("session list '" + config.session_list.string() + "' does not exist");
    const fs::path base = config.session_list.parent_path();
    std::string line;
    int number = 0;
    while (std::getline(in, line)) {
      ++number;
      const auto first = line.find_first_not_of(" \t\r");
      if (first == std::string::npos || line[first] == '#') continue;
      const auto last = line.find_last_not_of(" \t\r");
      fs::path p(line.substr(first, last - first + 1));
      if (p.is_relative()) p = base / p;
      p = p.lexically_normal();
      if (!fs::is_directory(p)) {
        throw UsageError(config.session_list.string() + ":" + std::to_string(number) + ": session directory '" +
                         p.string() + "' does not exist");
      }
      sessions.push_back(p);
    }
  }
  for (fs::path& s : sessions) {
    if (s.filename().empty()) s = s.parent_path();
  }
  std::sort(sessions.begin(), sessions.end(),
            [](const fs::path& a, const fs::path& b) { return a.filename() < b.filename(); });
  for (size_t i = 1; i < sessions.size(); ++i) {
    if (sessions[i].filename() == sessions[i - 1].filename()) {
      throw UsageError("two sessions share the name '" + sessions[i].filename().string() + "' (" +
                       sessions[i - 1].string() + ", " + sessions[i].string() +
                       "); the workspace keeps one folder per name");
    }
  }
  if (sessions.empty()) throw UsageError("no sessions found");
  return sessions;
}

std::vector<fs::path> ShardSessions(const std::vector<fs::path>& sessions, const ShardSpec& shard) {
  std::vector<fs::path> subset;
  for (size_t i = 0; i < sessions.size(); ++i) {
    if (static_cast<int>(i % static_cast<size_t>(shard.count)) == shard.index - 1) subset.push_back(sessions[i]);
  }
  return subset;
}

}  // namespace seereach
