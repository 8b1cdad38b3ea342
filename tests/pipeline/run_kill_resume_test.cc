// `kill -9` of a real `seereach run` at random moments, again and again,
// then the same command once more: every output is byte-identical to an
// uninterrupted run's, and no temporary is left behind.

#include <signal.h>

#include <chrono>
#include <thread>

#include <gtest/gtest.h>

#include "core/rng.h"
#include "tests/pipeline/run_test_support.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

using test_support::OutputHashes;
using test_support::RunProcess;
using test_support::TempDir;

std::vector<std::string> RunArgs(const fs::path& sessions, const fs::path& workspace) {
  return {SEEREACH_BIN, "run", "--sessions-dir", sessions.string(), "--workspace", workspace.string(), "--threads", "2",
          "--seed",     "5",   "--no-progress"};
}

std::vector<std::string> HiddenEntries(const fs::path& workspace) {
  std::vector<std::string> hidden;
  for (auto it = fs::recursive_directory_iterator(workspace); it != fs::recursive_directory_iterator(); ++it) {
    const std::string name = it->path().filename().string();
    if (name[0] == '.' && name != ".lock") hidden.push_back(it->path().string());
  }
  return hidden;
}

// Stage folders (with their stamp) in place under WORKSPACE/sessions, and the dataset's.
size_t CommittedStages(const fs::path& workspace) {
  size_t n = 0;
  if (!fs::exists(workspace / "sessions")) return 0;
  for (const auto& session : fs::directory_iterator(workspace / "sessions")) {
    if (!session.is_directory()) continue;
    for (const auto& stage : fs::directory_iterator(session.path())) {
      n += stage.path().filename().string()[0] != '.' && fs::exists(stage.path() / "stage.json");
    }
  }
  return n + fs::exists(workspace / "dataset" / "stage.json");
}

TEST(RunKillResume, KilledAtRandomTimesThenRerunEqualsAnUninterruptedRun) {
  TempDir tmp("seereach-kill");
  test_support::SimulateSessions(tmp.path() / "sessions", 6, 1, 4);

  const auto start = std::chrono::steady_clock::now();
  const auto reference = RunProcess(RunArgs(tmp.path() / "sessions", tmp.path() / "reference"));
  const double duration_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_EQ(reference.exit_code, 0) << reference.stdout_text << reference.stderr_text;
  const auto expected = OutputHashes(tmp.path() / "reference");
  ASSERT_GT(expected.size(), 6u);

  // Each attempt is killed once it has committed 0-3 more stages, after a
  // random further share of a stage's mean duration, so the kills land
  // before, inside and between the stages of different sessions. Progress,
  // not wall time, decides: a run slowed by load (a sanitizer build, other
  // jobs) is still killed inside. The workspace keeps what earlier attempts
  // finished, so the kills fall further and further into the run.
  const fs::path workspace = tmp.path() / "killed";
  const size_t total_stages = CommittedStages(tmp.path() / "reference");
  const double stage_s = duration_s / static_cast<double>(total_stages);
  Rng rng(20261212);
  int killed = 0;
  int killed_midway = 0;  // with some but not all stages committed
  std::string kill_log;
  for (int attempt = 0; attempt < 6; ++attempt) {
    const size_t target = CommittedStages(workspace) + rng.UniformInt(4);
    const double extra_s = rng.Uniform(0.0, 1.0) * stage_s;
    const pid_t pid = test_support::Spawn(RunArgs(tmp.path() / "sessions", workspace), tmp.path() / "killed.log");
    int status = -1;
    while (CommittedStages(workspace) < target) {
      int raw = 0;
      if (::waitpid(pid, &raw, WNOHANG) == pid) {
        status = WIFEXITED(raw) ? WEXITSTATUS(raw) : 128 + WTERMSIG(raw);
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    if (status < 0) {
      std::this_thread::sleep_for(std::chrono::duration<double>(extra_s));
      ::kill(pid, SIGKILL);
      status = test_support::Wait(pid);
    }
    const size_t committed = CommittedStages(workspace);
    kill_log += "after " + std::to_string(target) + " stages + " + std::to_string(extra_s) +
                " s: " + (status == 128 + SIGKILL ? "killed" : "finished") + ", " + std::to_string(committed) + "/" +
                std::to_string(total_stages) + " stages committed\n";
    if (status == 128 + SIGKILL) {
      ++killed;
      if (committed > 0 && committed < total_stages) ++killed_midway;
    } else {
      ASSERT_EQ(status, 0) << "an attempt that finished before its kill must have succeeded";
    }
  }
  EXPECT_GE(killed, 3) << kill_log;
  EXPECT_GE(killed_midway, 1) << kill_log;

  const auto resumed = RunProcess(RunArgs(tmp.path() / "sessions", workspace));
  ASSERT_EQ(resumed.exit_code, 0) << resumed.stdout_text << resumed.stderr_text;
  EXPECT_EQ(OutputHashes(workspace), expected) << kill_log;
  EXPECT_TRUE(HiddenEntries(workspace).empty()) << HiddenEntries(workspace).front();
  RecordProperty("kills", kill_log);
}

}  // namespace
}  // namespace seereach
