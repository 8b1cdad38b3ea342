// `seereach run --shard I/N` for every I, then `seereach merge`: the merged
// workspace equals one unsharded run byte for byte; an incomplete or mixed
// set of shards is refused.

#include <gtest/gtest.h>

#include "core/json.h"
#include "tests/pipeline/run_test_support.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

using test_support::OutputHashes;
using test_support::RunProcess;
using test_support::TempDir;

test_support::ProcessResult RunShard(const fs::path& sessions, const fs::path& workspace, const std::string& shard,
                                     const std::string& seed = "9") {
  std::vector<std::string> argv = {SEEREACH_BIN, "run", "--sessions-dir", sessions.string(), "--workspace",
                                   workspace.string(), "--seed", seed, "--threads", "2", "--no-progress",
                                   // Depth fusion's octomap dominates the time; the thread and kill tests cover it.
                                   "--set", "triangulate.fuse_depth=false", "--occluder-model", "lobed_polygon"};
  if (!shard.empty()) {
    argv.push_back("--shard");
    argv.push_back(shard);
  }
  return RunProcess(argv);
}

TEST(ShardMerge, ThreeShardsMergedEqualOneUnshardedRun) {
  TempDir tmp("seereach-shards");
  const fs::path sessions = tmp.path() / "sessions";
  test_support::SimulateSessions(sessions, 4, 2, 3);

  const auto whole = RunShard(sessions, tmp.path() / "whole", "");
  ASSERT_EQ(whole.exit_code, 0) << whole.stdout_text << whole.stderr_text;

  std::vector<std::string> shard_dirs;
  std::map<std::string, int> owner;  // session -> shard that processed it
  for (int i = 1; i <= 3; ++i) {
    const fs::path ws = tmp.path() / "shards" / std::to_string(i);
    const auto r = RunShard(sessions, ws, std::to_string(i) + "/3");
    ASSERT_EQ(r.exit_code, 0) << r.stdout_text << r.stderr_text;
    EXPECT_FALSE(fs::exists(ws / "dataset")) << "a shard does not build the dataset";
    const Json manifest = ReadJsonFile(ws / "run_manifest.json");
    for (const Json& s : manifest.at("sessions")) {
      EXPECT_TRUE(owner.emplace(s.at("name").get<std::string>(), i).second) << "session in two shards";
    }
    shard_dirs.push_back(ws.string());
  }
  // Round-robin over the sorted names: s0, s3 -> 1; s1 -> 2; s2 -> 3.
  EXPECT_EQ(owner, (std::map<std::string, int>{{"s0", 1}, {"s1", 2}, {"s2", 3}, {"s3", 1}}));

  // Missing a shard: refused, nothing merged.
  auto r = RunProcess(
      {SEEREACH_BIN, "merge", "--workspace", (tmp.path() / "merged").string(), shard_dirs[0], shard_dirs[1]});
  EXPECT_EQ(r.exit_code, 1) << r.stdout_text;
  EXPECT_NE(r.stderr_text.find("shard of 3, but 2"), std::string::npos) << r.stderr_text;
  EXPECT_FALSE(fs::exists(tmp.path() / "merged"));

  std::vector<std::string> argv = {SEEREACH_BIN, "merge", "--workspace", (tmp.path() / "merged").string()};
  argv.insert(argv.end(), shard_dirs.begin(), shard_dirs.end());
  r = RunProcess(argv);
  ASSERT_EQ(r.exit_code, 0) << r.stdout_text << r.stderr_text;
  const auto expected = OutputHashes(tmp.path() / "whole");
  EXPECT_EQ(OutputHashes(tmp.path() / "merged"), expected);
  EXPECT_TRUE(expected.count("dataset/dataset.json"));
  const Json manifest = ReadJsonFile(tmp.path() / "merged" / "run_manifest.json");
  EXPECT_EQ(manifest.at("command"), "merge");
  EXPECT_EQ(manifest.at("sessions").size(), 4u);
  EXPECT_TRUE(ValidateJsonSchema(manifest, "run_manifest.schema.json", "manifest").empty());

  // Merging again finds everything in place.
  r = RunProcess(argv);
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_EQ(ReadJsonFile(tmp.path() / "merged" / "run_manifest.json").at("dataset").at("outcome"), "skipped");
  EXPECT_EQ(OutputHashes(tmp.path() / "merged"), expected);

  // A shard run with another seed is not part of the same run.
  const auto other = RunShard(sessions, tmp.path() / "other3", "3/3", "10");
  ASSERT_EQ(other.exit_code, 0);
  r = RunProcess({SEEREACH_BIN, "merge", "--workspace", (tmp.path() / "mixed").string(), shard_dirs[0], shard_dirs[1],
                  (tmp.path() / "other3").string()});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.stderr_text.find("settings differ"), std::string::npos) << r.stderr_text;
}

}  // namespace
}  // namespace seereach
