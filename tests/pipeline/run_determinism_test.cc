// `seereach run` through the real executable: --threads 1 and 2 write the
// same bytes; a rerun skips every stage and changes nothing; a changed
// option reruns what depends on it; a bad session is rejected while the
// others go on; configuration errors are usage errors that write nothing.

#include <fstream>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/json.h"
#include "tests/pipeline/run_test_support.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

using test_support::OutputHashes;
using test_support::RunProcess;
using test_support::TempDir;

class RunCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir("seereach-run");
    test_support::SimulateSessions(dir_->path() / "sessions", 3, 2, 3);
  }
  static void TearDownTestSuite() { delete dir_; }
  static fs::path Sessions() { return dir_->path() / "sessions"; }
  static test_support::ProcessResult Run(const fs::path& workspace, std::vector<std::string> extra = {}) {
    std::vector<std::string> argv = {
        SEEREACH_BIN, "run", "--sessions-dir", Sessions().string(), "--workspace", workspace.string(),
        "--seed",     "3",   "--no-progress"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    return RunProcess(argv);
  }
  static Json Manifest(const fs::path& workspace) { return ReadJsonFile(workspace / "run_manifest.json"); }
  static std::map<std::string, std::string> Outcomes(const Json& manifest) {
    std::map<std::string, std::string> outcomes;
    for (const Json& s : manifest.at("sessions")) {
      for (const Json& st : s.at("stages")) {
        outcomes[s.at("name").get<std::string>() + "/" + st.at("stage").get<std::string>()] =
            st.at("outcome").get<std::string>();
      }
    }
    return outcomes;
  }
  inline static TempDir* dir_ = nullptr;
};

TEST_F(RunCli, OneAndTwoThreadsWriteTheSameBytesAndARerunSkipsEverything) {
  TempDir tmp("seereach-run-threads");
  const auto one = Run(tmp.path() / "t1", {"--threads", "1"});
  ASSERT_EQ(one.exit_code, 0) << one.stdout_text << one.stderr_text;
  const auto two = Run(tmp.path() / "t2", {"--threads", "2"});
  ASSERT_EQ(two.exit_code, 0) << two.stdout_text << two.stderr_text;
  const auto hashes = OutputHashes(tmp.path() / "t1");
  EXPECT_EQ(hashes, OutputHashes(tmp.path() / "t2"));
  EXPECT_TRUE(hashes.count("sessions/s0/triangulate/reconstruction.json"));
  EXPECT_TRUE(hashes.count("sessions/s2/triangulate/stage.json"));
  EXPECT_TRUE(hashes.count("dataset/dataset.json"));
  for (const char* f :
       {"sessions/s1/belief/belief.json", "sessions/s1/label/labels.jsonl", "sessions/s1/sample/plan.json",
        "dataset/plans/s2.json", "dataset/audit/audit.json", "dataset/audit/index.html"}) {
    EXPECT_TRUE(hashes.count(f)) << f;
  }
  // The merged labels are the sessions' labels, concatenated in name order.
  std::string concatenated;
  for (const char* s : {"s0", "s1", "s2"}) {
    concatenated += ReadFileBytes(tmp.path() / "t1" / "sessions" / s / "label" / "labels.jsonl");
  }
  EXPECT_FALSE(concatenated.empty());
  EXPECT_EQ(ReadFileBytes(tmp.path() / "t1" / "dataset" / "labels.jsonl"), concatenated);
  EXPECT_EQ(ReadFileBytes(tmp.path() / "t1" / "dataset" / "plans" / "s2.json"),
            ReadFileBytes(tmp.path() / "t1" / "sessions" / "s2" / "sample" / "plan.json"));

  const Json manifest = Manifest(tmp.path() / "t2");
  EXPECT_TRUE(manifest.at("complete").get<bool>());
  EXPECT_TRUE(ValidateJsonSchema(manifest, "run_manifest.schema.json", "manifest").empty());
  for (const auto& [stage, outcome] : Outcomes(manifest)) EXPECT_EQ(outcome, "ran") << stage;

  const auto again = Run(tmp.path() / "t2", {"--threads", "2"});
  ASSERT_EQ(again.exit_code, 0) << again.stderr_text;
  EXPECT_NE(again.stdout_text.find("0 ran"), std::string::npos) << again.stdout_text;
  for (const auto& [stage, outcome] : Outcomes(Manifest(tmp.path() / "t2"))) EXPECT_EQ(outcome, "skipped") << stage;
  EXPECT_EQ(Manifest(tmp.path() / "t2").at("dataset").at("outcome"), "skipped");
  EXPECT_EQ(OutputHashes(tmp.path() / "t2"), hashes);
}

TEST_F(RunCli, ChangedOptionOrDamagedOutputRerunsOnlyWhatIsAffected) {
  TempDir tmp("seereach-run-change");
  // Without depth fusion (its octomap dominates the time; the thread test
  // covers it), so with the lobed polygon (the depth outline needs it).
  const std::vector<std::string> fast = {"--set", "triangulate.fuse_depth=false", "--occluder-model", "lobed_polygon"};
  ASSERT_EQ(Run(tmp.path() / "w",
                {"--threads", "2", "--set", "triangulate.fuse_depth=false", "--occluder-model", "lobed_polygon"})
                .exit_code,
            0);
  // A damaged output no longer matches its stamp: that stage reruns and
  // restores the same bytes; the other sessions are skipped.
  const fs::path recon = tmp.path() / "w" / "sessions" / "s1" / "triangulate" / "reconstruction.json";
  const std::string original = ReadFileBytes(recon);
  { std::ofstream(recon, std::ios::trunc) << "{}"; }
  ASSERT_EQ(Run(tmp.path() / "w", fast).exit_code, 0);
  EXPECT_EQ(ReadFileBytes(recon), original);
  auto outcomes = Outcomes(Manifest(tmp.path() / "w"));
  EXPECT_EQ(outcomes.at("s1/triangulate"), "ran");
  // Same bytes again, so what reads them keeps its key.
  EXPECT_EQ(outcomes.at("s1/belief"), "skipped");
  EXPECT_EQ(outcomes.at("s0/triangulate"), "skipped");
  EXPECT_EQ(outcomes.at("s2/triangulate"), "skipped");

  // A different option is a different cache key.
  const auto changed = Run(tmp.path() / "w", {"--set", "triangulate.fuse_depth=false", "--occluder-model",
                                              "lobed_polygon", "--set", "triangulate.sigma_px=1.5"});
  ASSERT_EQ(changed.exit_code, 0) << changed.stderr_text;
  outcomes = Outcomes(Manifest(tmp.path() / "w"));
  for (const char* s : {"s0", "s1", "s2"}) EXPECT_EQ(outcomes.at(std::string(s) + "/triangulate"), "ran");
  // A label option changes the label stage's key only: triangulate and belief stay cached.
  const auto relabel =
      Run(tmp.path() / "w", {"--set", "triangulate.fuse_depth=false", "--occluder-model", "lobed_polygon", "--set",
                             "triangulate.sigma_px=1.5", "--set", "label.band_eps=0.2"});
  ASSERT_EQ(relabel.exit_code, 0) << relabel.stderr_text;
  outcomes = Outcomes(Manifest(tmp.path() / "w"));
  EXPECT_EQ(outcomes.at("s0/triangulate"), "skipped");
  EXPECT_EQ(outcomes.at("s0/belief"), "skipped");
  EXPECT_EQ(outcomes.at("s0/label"), "ran");
  EXPECT_EQ(outcomes.at("s0/sample"), "ran");
  const Json stamp = ReadJsonFile(tmp.path() / "w" / "sessions" / "s0" / "triangulate" / "stage.json");
  EXPECT_EQ(stamp.at("options").at("sigma_px").get<double>(), 1.5);
}

TEST_F(RunCli, ABadSessionIsRejectedAndTheOthersGoOn) {
  TempDir tmp("seereach-run-bad");
  const fs::path sessions = tmp.path() / "sessions";
  fs::create_directories(sessions);
  for (const char* s : {"s0", "s1"}) fs::copy(Sessions() / s, sessions / s, fs::copy_options::recursive);
  fs::create_directories(sessions / "broken");
  { std::ofstream(sessions / "broken" / "session.json") << "{\"format\": \"seereach.session\""; }
  const auto r = RunProcess({SEEREACH_BIN, "run", "--sessions-dir", sessions.string(), "--workspace",
                             (tmp.path() / "w").string(), "--seed", "3", "--no-progress", "--set",
                             "triangulate.fuse_depth=false", "--occluder-model", "lobed_polygon"});
  EXPECT_EQ(r.exit_code, 3) << r.stdout_text << r.stderr_text;
  EXPECT_NE(r.stdout_text.find("rejected sessions:"), std::string::npos) << r.stdout_text;
  EXPECT_NE(r.stdout_text.find("broken (triangulate)"), std::string::npos) << r.stdout_text;
  const Json manifest = Manifest(tmp.path() / "w");
  EXPECT_EQ(manifest.at("summary").at("rejected"), 1);
  const auto outcomes = Outcomes(manifest);
  EXPECT_EQ(outcomes.at("broken/triangulate"), "failed");
  EXPECT_EQ(outcomes.at("s0/triangulate"), "ran");
  EXPECT_EQ(outcomes.at("s1/triangulate"), "ran");
  const Json dataset = ReadJsonFile(tmp.path() / "w" / "dataset" / "dataset.json");
  EXPECT_TRUE(ValidateJsonSchema(dataset, "dataset.schema.json", "dataset").empty());
  ASSERT_EQ(dataset.at("rejected").size(), 1u);
  EXPECT_EQ(dataset.at("rejected")[0].at("name"), "broken");
  // The reason names the session, not where it is mounted.
  EXPECT_EQ(dataset.at("rejected")[0].at("reason").get<std::string>().find(sessions.string()), std::string::npos);
  EXPECT_EQ(dataset.at("sessions").size(), 2u);
  EXPECT_FALSE(fs::exists(tmp.path() / "w" / "sessions" / "broken" / "triangulate"));
  // The same session's outputs equal those of the run without the bad one.
  TempDir good("seereach-run-good");
  ASSERT_EQ(
      Run(good.path() / "w", {"--set", "triangulate.fuse_depth=false", "--occluder-model", "lobed_polygon"}).exit_code,
      0);
  const auto all = OutputHashes(good.path() / "w");
  const auto some = OutputHashes(tmp.path() / "w");
  for (const char* f : {"sessions/s0/triangulate/reconstruction.json", "sessions/s1/triangulate/stage.json"}) {
    EXPECT_EQ(all.at(f), some.at(f)) << f;
  }
}

TEST_F(RunCli, ConfigurationErrorsAreUsageErrorsThatWriteNothing) {
  TempDir tmp("seereach-run-usage");
  const fs::path ws = tmp.path() / "w";
  auto write = [&](const std::string& name, const std::string& text) {
    const fs::path p = tmp.path() / name;
    std::ofstream(p) << text;
    return p.string();
  };
  const std::string unknown =
      write("unknown.yaml", "sessions_dir: " + Sessions().string() + "\nworkspace: " + ws.string() +
                                "\noptions:\n  belief:\n    samplez: 5\n");
  auto r = RunProcess({SEEREACH_BIN, "run", "--config", unknown});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.stderr_text.find("unknown.yaml:5: unknown key '/options/belief/samplez'"), std::string::npos)
      << r.stderr_text;

  const std::string wrong =
      write("wrong.yaml", "sessions_dir: " + Sessions().string() + "\nworkspace: " + ws.string() + "\nthreads: two\n");
  r = RunProcess({SEEREACH_BIN, "run", "--config", wrong});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.stderr_text.find("wrong.yaml:3: key '/threads'"), std::string::npos) << r.stderr_text;

  r = RunProcess(
      {SEEREACH_BIN, "run", "--sessions-dir", Sessions().string(), "--workspace", ws.string(), "--shard", "3/2"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.stderr_text.find("--shard '3/2'"), std::string::npos) << r.stderr_text;

  r = RunProcess(
      {SEEREACH_BIN, "run", "--sessions-dir", (tmp.path() / "nowhere").string(), "--workspace", ws.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.stderr_text.find("nowhere' does not exist"), std::string::npos) << r.stderr_text;

  r = RunProcess({SEEREACH_BIN, "run", (Sessions() / "s0").string(), (tmp.path() / "missing").string(), "--workspace",
                  ws.string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.stderr_text.find("missing' does not exist"), std::string::npos) << r.stderr_text;

  r = RunProcess({SEEREACH_BIN, "run", "--sessions-dir", Sessions().string(), "--workspace", ws.string(), "--set",
                  "triangulate.loss=quadratic"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.stderr_text.find("--set triangulate.loss=quadratic: key '/options/triangulate/loss'"), std::string::npos)
      << r.stderr_text;
  EXPECT_FALSE(fs::exists(ws));
}

}  // namespace
}  // namespace seereach
