#include "pipeline/run_flags.h"

#include <cstdio>
#include <filesystem>

#include "core/config_file.h"
#include "core/error.h"
#include "core/log.h"
#include "labeling/leaf_shape.h"
#include "pipeline/run.h"

namespace seereach::cli {

void AddRunFlags(CLI::App* app, RunFlags* f, bool with_sessions) {
  f->app = app;
  app->add_option("--config", f->config, "PIPELINE.yaml (docs/pipeline.md); flags override its keys");
  if (with_sessions) {
    app->add_option("sessions", f->sessions, "session directories (key 'sessions')");
    app->add_option("--sessions-dir", f->sessions_dir, "every subdirectory is a session (key 'sessions_dir')");
    app->add_option("--session-list", f->session_list, "file with one session directory per line (key 'session_list')");
    app->add_option("--shard", f->shard,
                    "process the I-th of N round-robin subsets of the sorted sessions, 1 <= I <= N (key 'shard')");
  }
  app->add_option("--workspace", f->workspace, "workspace directory (key 'workspace')");
  app->add_option("--threads", f->threads, "worker threads, 0 = all cores (key 'threads')")
      ->check(CLI::NonNegativeNumber);
  app->add_option("--seed", f->seed, "random seed (key 'seed')");
  app->add_option("--stages", f->stages, "stages to run: triangulate, belief, label, sample, audit (key 'stages')")
      ->delimiter(',');
  app->add_option("--set", f->sets, "a stage option, STAGE.KEY=VALUE, e.g. belief.samples=512 (key 'options')");
  app->add_option("--occluder-model", f->occluder_model,
                  "occluder model of the belief stage: depth_outline, lobed_polygon or disk "
                  "(key 'options.belief.occluder_model')")
      ->check(CLI::IsMember(OccluderModelNames()));
  app->add_flag("--no-progress", f->no_progress, "no progress line, even on a terminal (key 'progress')");
  app->add_option("--log-level", f->log_level, "trace, debug, info, warn, error or off")
      ->capture_default_str()
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));
}

std::vector<ConfigOverride> RunFlags::Overrides() const {
  std::vector<ConfigOverride> o;
  auto given = [&](const char* name) {
    const CLI::Option* option = app->get_option_no_throw(name);
    return option != nullptr && option->count() > 0;
  };
  if (!sessions.empty()) o.push_back({"/sessions", Json(sessions), "session arguments"});
  if (given("--sessions-dir")) o.push_back({"/sessions_dir", sessions_dir, "--sessions-dir"});
  if (given("--session-list")) o.push_back({"/session_list", session_list, "--session-list"});
  if (given("--shard")) o.push_back({"/shard", shard, "--shard"});
  if (given("--workspace")) o.push_back({"/workspace", workspace, "--workspace"});
  if (given("--threads")) o.push_back({"/threads", threads, "--threads"});
  if (given("--seed")) o.push_back({"/seed", seed, "--seed"});
  if (given("--stages")) o.push_back({"/stages", Json(stages), "--stages"});
  if (no_progress) o.push_back({"/progress", false, "--no-progress"});
  if (given("--occluder-model")) {
    o.push_back({"/options/belief/occluder_model", occluder_model, "--occluder-model"});
  }
  for (const std::string& s : sets) {
    const size_t dot = s.find('.');
    const size_t eq = s.find('=');
    if (dot == std::string::npos || eq == std::string::npos || dot == 0 || eq < dot + 2) {
      throw UsageError("--set must be STAGE.KEY=VALUE, not '" + s + "'");
    }
    const std::string stage = s.substr(0, dot);
    const std::string key = s.substr(dot + 1, eq - dot - 1);
    o.push_back({"/options/" + JsonPointerToken(stage) + "/" + JsonPointerToken(key), ParseYamlScalar(s.substr(eq + 1)),
                 "--set " + s});
  }
  return o;
}

RunConfig RunFlags::Load() const {
  if (!SetLogLevel(log_level)) throw UsageError("unknown log level '" + log_level + "'");
  return LoadRunConfig(config, Overrides());
}

void PrintRunSummary(const RunSummary& summary) {
  std::printf("%s", summary.ToText().c_str());
  std::printf("manifest: %s\n", summary.manifest_file.string().c_str());
  if (summary.dataset.outcome == "ran" || summary.dataset.outcome == "skipped") {
    std::printf("dataset: %s\n", (summary.workspace / kDatasetDirName).string().c_str());
    const std::filesystem::path report = summary.workspace / kDatasetDirName / "audit" / "index.html";
    if (std::filesystem::exists(report)) std::printf("report: %s\n", report.string().c_str());
  }
}

}  // namespace seereach::cli
