// experiments/smoke.yaml end to end through the executable: every stage
// runs, the report has its structure (every section E1-E10 and the Pareto
// front, a verdict per hypothesis, cells for every policy and suite,
// results.json valid against its schema), a rerun does no work and gives
// the same results.json bytes, a removed cell is the only stage a rerun
// redoes, and report.html renders in headless Chromium with its plots and
// a trajectory picture and no console errors. Conclusions are not checked:
// the smoke scale says nothing about the policies.

#include <cstdio>
#include <filesystem>
#include <map>
#include <regex>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/json.h"
#include "core/sha256.h"
#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;
using seereach::test_support::ProcessResult;
using seereach::test_support::RunProcess;

namespace seereach {
namespace {

const std::string kConfig = std::string(SEEREACH_SOURCE_DIR) + "/experiments/smoke.yaml";

size_t Count(const std::string& text, const std::string& needle) {
  size_t n = 0;
  for (size_t pos = text.find(needle); pos != std::string::npos; pos = text.find(needle, pos + 1)) ++n;
  return n;
}

// "cells N (C cached, R run, ...)" of the summary line.
int Ran(const std::string& out, const std::string& what) {
  const std::regex re(what + " \\d+ \\(\\d+ cached, (\\d+) run");
  std::smatch m;
  if (!std::regex_search(out, m, re)) return -1;
  return std::stoi(m[1]);
}

std::string FindChromium() {
  for (const char* candidate : {"/usr/bin/chromium", "/usr/bin/chromium-browser"}) {
    if (fs::exists(candidate)) return candidate;
  }
  return "";
}

ProcessResult RunSmoke(const fs::path& out) {
  return RunProcess({SEEREACH_BIN, "experiment", "--config", kConfig, "--out", out.string(), "--threads", "2",
                     "--log-level", "warn"});
}

// The report's structure after the first run (checked inside the one test
// below: CTest runs each test in its own process, and the chain is the
// expensive part).
void CheckReport(const fs::path& out) {
  for (const char* f : {"report.html", "results.json", "report.md", "experiment_config.json"}) {
    EXPECT_TRUE(fs::is_regular_file(out / f)) << f;
  }
  const Json results = ReadJsonFile(out / "results.json");
  EXPECT_TRUE(ValidateJsonSchema(results, "experiment_results.schema.json", "results.json").empty());
  for (const char* e : {"E1", "E2", "E3", "E4", "E5", "E6", "E7", "E8", "E9", "E10", "pareto"}) {
    ASSERT_TRUE(results.at("experiments").contains(e)) << e;
    EXPECT_FALSE(results.at("experiments").at(e).at("tables").empty()) << e;
  }
  ASSERT_EQ(results.at("verdicts").size(), 6u);
  for (const Json& v : results.at("verdicts")) {
    for (const Json& r : v.at("rules")) EXPECT_GT(r.at("interval").at("n").get<int>(), 0) << v.at("id");
  }
  // Every policy on both suites at its default cell; the gate scales and the sweep.
  std::set<std::string> seen;
  for (const Json& c : results.at("cells")) {
    seen.insert(c.at("policy").get<std::string>() + "/" + c.at("suite").get<std::string>());
    EXPECT_EQ(c.at("episodes").get<int>(), 4);
  }
  for (const char* p :
       {"full", "full-dagger", "full-dagger-agg", "no-gate", "no-sign-head", "regression", "uniform-sampling",
        "standard-edge-vla", "compact-vla", "instruction-aware", "always-approach", "oracle-sign", "expert"}) {
    EXPECT_TRUE(seen.count(std::string(p) + "/test")) << p;
    EXPECT_TRUE(seen.count(std::string(p) + "/heldout")) << p;
  }
  int pareto_front = 0;
  for (const Json& p : results.at("pareto")) pareto_front += p.at("non_dominated").get<bool>();
  EXPECT_GE(results.at("pareto").size(), 10u);  // 8 learned policies, full at 3 gate scales
  EXPECT_GE(pareto_front, 1);
  // The expert is the ground-truth planner: on the same episodes it fails no
  // more often than always-approach does (simulator truth, docs/harvest.md).
  double expert = -1, approach = -1;
  for (const Json& c : results.at("cells")) {
    if (c.at("suite") != "test" || !c.at("sweep_slow_latency_ms").is_null()) continue;
    const double s = c.at("metrics").at("success").at("all").at("estimate").get<double>();
    if (c.at("policy") == "expert") expert = s;
    if (c.at("policy") == "always-approach") approach = s;
  }
  EXPECT_GE(expert, approach);
  const std::string md = ReadFileBytes(out / "report.md");
  EXPECT_NE(md.find("#### Verdicts"), std::string::npos);
  EXPECT_NE(md.find("No robot was used"), std::string::npos);
}

// The DAgger rounds of full-dagger and full-dagger-agg: one rollout
// dataset (the same inputs: shared), built with round 0's exported model
// (the full policy's: the same training) driving some of its episodes; two
// trainings on it, one with round 0's dataset as an extra dataset; their
// checkpoints record that dataset's hash, and the aggregated one
// SHA-256("aggregate:" + rollout hash + "+" + round 0's dataset hash).
void CheckDagger(const fs::path& out) {
  std::vector<Json> rollout_stamps, train_stamps;
  std::map<std::string, Json> by_key;
  for (const auto& kind : fs::directory_iterator(out / "stages")) {
    for (const auto& stage : fs::directory_iterator(kind.path())) {
      const Json stamp = ReadJsonFile(stage.path() / "stamp.json");
      by_key[stamp.at("key").get<std::string>()] = stamp;
      if (stamp.at("kind") == "rollout-dataset") rollout_stamps.push_back(stamp);
      if (stamp.at("kind") == "train") train_stamps.push_back(stamp);
    }
  }
  ASSERT_EQ(rollout_stamps.size(), 1u);
  const Json& rollout = rollout_stamps[0];
  EXPECT_GT(rollout.at("result").at("rollout_episodes").get<int>(), 0);
  EXPECT_LT(rollout.at("result").at("rollout_episodes").get<int>(), rollout.at("result").at("episodes").get<int>());
  const std::string round0_export = rollout.at("inputs").at("round0").get<std::string>();
  const fs::path round0_model = out / "stages" / "export" / round0_export.substr(0, 16) / "model" / "model.srm";
  EXPECT_TRUE(fs::is_regular_file(round0_model)) << round0_model;
  const std::string rollout_hash = rollout.at("result").at("config_hash").get<std::string>();
  int plain = 0, aggregated = 0;
  for (const Json& t : train_stamps) {
    if (t.at("inputs").at("dataset") != rollout.at("key")) continue;
    std::string expected = rollout_hash;
    if (t.at("inputs").contains("extra_datasets")) {
      ++aggregated;
      ASSERT_EQ(t.at("inputs").at("extra_datasets").size(), 1u);
      const Json& base = by_key.at(t.at("inputs").at("extra_datasets")[0].get<std::string>());
      EXPECT_EQ(base.at("kind"), "dataset");
      expected =
          Sha256OfBytes("aggregate:" + rollout_hash + "+" + base.at("result").at("config_hash").get<std::string>());
    } else {
      ++plain;
    }
    const fs::path checkpoints =
        out / "stages" / "train" / t.at("key").get<std::string>().substr(0, 16) / "run" / "checkpoints";
    int configs = 0;
    for (const auto& checkpoint : fs::directory_iterator(checkpoints)) {
      const fs::path model_config = checkpoint.path() / "model" / "config.json";
      if (!fs::is_regular_file(model_config)) continue;
      ++configs;
      EXPECT_EQ(ReadJsonFile(model_config).at("dataset_hash"), expected);
    }
    EXPECT_GT(configs, 0) << checkpoints;
  }
  EXPECT_EQ(plain, 1);
  EXPECT_EQ(aggregated, 1);
}

// A rerun does no work; a lost cell (as after a kill between stages) is the
// only stage that runs again, with the same episodes.
void CheckCacheAndResume(const fs::path& out) {
  const std::string before = ReadFileBytes(out / "results.json");
  const ProcessResult again = RunSmoke(out);
  ASSERT_EQ(again.exit_code, 0) << again.stderr_text;
  for (const char* what : {"datasets", "trainings", "exports", "benches", "sign", "cells"}) {
    EXPECT_EQ(Ran(again.stdout_text, what), 0) << what << ": " << again.stdout_text;
  }
  EXPECT_EQ(ReadFileBytes(out / "results.json"), before);
  fs::path cell;
  for (const auto& entry : fs::directory_iterator(out / "stages" / "cell")) cell = entry.path();
  ASSERT_FALSE(cell.empty());
  const std::string cell_json = ReadFileBytes(cell / "cell.json");
  fs::remove_all(cell);
  const ProcessResult resumed = RunSmoke(out);
  ASSERT_EQ(resumed.exit_code, 0) << resumed.stderr_text;
  EXPECT_EQ(Ran(resumed.stdout_text, "cells"), 1) << resumed.stdout_text;
  EXPECT_EQ(Ran(resumed.stdout_text, "trainings"), 0) << resumed.stdout_text;
  Json a = Json::parse(cell_json), b = ReadJsonFile(cell / "cell.json");
  a.erase("seconds");
  b.erase("seconds");
  EXPECT_EQ(a, b);
  EXPECT_EQ(ReadFileBytes(out / "results.json"), before);
}

TEST(SmokeExperiment, BadConfigFailsBeforeAnyWork) {
  test_support::TempDir tmp("experiment-bad");
  const fs::path bad = tmp.path() / "bad.yaml";
  std::string text = ReadFileBytes(kConfig);
  text = std::regex_replace(text, std::regex("metric: sign_accuracy_offline, subset: in_band"),
                            "metric: sign_accuracy_offlin, subset: in_band");
  text = std::regex_replace(text, std::regex("config: smoke-dataset.yaml"),
                            "config: " + std::string(SEEREACH_SOURCE_DIR) + "/experiments/smoke-dataset.yaml");
  text = std::regex_replace(text, std::regex("config: demo-train.yaml"),
                            "config: " + std::string(SEEREACH_SOURCE_DIR) + "/experiments/demo-train.yaml");
  AtomicWriteFile(bad, text);
  const fs::path out = tmp.path() / "bad-out";
  const ProcessResult r = RunProcess({SEEREACH_BIN, "experiment", "--config", bad.string(), "--out", out.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.stderr_text.find("unknown metric 'sign_accuracy_offlin'"), std::string::npos) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("bad.yaml:"), std::string::npos) << r.stderr_text;
  EXPECT_FALSE(fs::exists(out));
}

// report.html in headless Chromium, offline: sections, plots with marks,
// the drill-down and its trajectory pictures, no console errors.
void CheckBrowser(const fs::path& out, const fs::path& profile) {
  const std::string chromium = FindChromium();
  if (chromium.empty()) {
    std::printf("chromium is not installed (scripts/install-deps): browser check skipped\n");
    return;
  }
  const std::string url = "file://" + (out / "report.html").string();
  const ProcessResult dom =
      RunProcess({chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-extensions",
                  "--proxy-server=127.0.0.1:9", "--user-data-dir=" + profile.string(), "--enable-logging=stderr",
                  "--v=0", "--window-size=1280,2000", "--dump-dom", url});
  ASSERT_EQ(dom.exit_code, 0) << dom.stderr_text;
  for (const char* problem : {"Uncaught", "Failed to load resource", "ERR_FILE_NOT_FOUND"}) {
    EXPECT_EQ(dom.stderr_text.find(problem), std::string::npos) << dom.stderr_text;
  }
  const std::string& html = dom.stdout_text;
  for (const char* id :
       {"verdicts", "E1", "E2", "E3", "E4", "E5", "E6", "E7", "E8", "E9", "E10", "pareto", "episodes"}) {
    EXPECT_NE(html.find("id=\"" + std::string(id) + "\""), std::string::npos) << id;
  }
  EXPECT_GE(Count(html, "class=\"plot\""), 6u);
  EXPECT_GE(Count(html, "<rect class=\"mark\""), 10u);
  EXPECT_GE(Count(html, "<circle class=\"mark\""), 10u);
  EXPECT_GE(Count(html, "<details class=\"cell\""), 20u);
  EXPECT_GE(Count(html, "<img class=\"trajectory\""), 1u);
  // The linked trajectory pictures exist beside the report.
  const std::regex href("href=\"(stages/cell/[^\"]+\\.svg)\"");
  int links = 0;
  for (auto it = std::sregex_iterator(html.begin(), html.end(), href); it != std::sregex_iterator(); ++it, ++links) {
    EXPECT_TRUE(fs::is_regular_file(out / (*it)[1].str())) << (*it)[1].str();
  }
  EXPECT_GE(links, 10);
}

TEST(SmokeExperiment, WholeChainReportCacheResumeAndBrowser) {
  test_support::TempDir tmp("experiment-smoke");
  const fs::path out = tmp.path() / "out";
  const ProcessResult first = RunSmoke(out);
  ASSERT_EQ(first.exit_code, 0) << first.stderr_text << first.stdout_text;
  EXPECT_GT(Ran(first.stdout_text, "datasets"), 0) << first.stdout_text;
  EXPECT_GT(Ran(first.stdout_text, "trainings"), 0) << first.stdout_text;
  EXPECT_GT(Ran(first.stdout_text, "cells"), 0) << first.stdout_text;
  {
    SCOPED_TRACE("report");
    CheckReport(out);
  }
  {
    SCOPED_TRACE("dagger");
    CheckDagger(out);
  }
  {
    SCOPED_TRACE("browser");
    CheckBrowser(out, tmp.path() / "profile");
  }
  {
    SCOPED_TRACE("cache and resume");
    CheckCacheAndResume(out);
  }
}

}  // namespace
}  // namespace seereach
