// `seereach harvest --policy active-viewpoint` through the executable: a run
// writes schema-valid logs and the planner's report; an unknown inner policy
// or an invalid --nbv-* option is a usage error (exit 2) naming it, with
// nothing written.

#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/json.h"
#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;
using seereach::Json;
using seereach::test_support::RunProcess;

namespace {

seereach::test_support::ProcessResult Harvest(const std::vector<std::string>& args) {
  std::vector<std::string> argv = {SEEREACH_BIN, "harvest"};
  argv.insert(argv.end(), args.begin(), args.end());
  return RunProcess(argv);
}

TEST(ActiveViewpointCli, WritesTheLogsAndThePlannersReport) {
  seereach::test_support::TempDir tmp;
  const fs::path out = tmp.path() / "run";
  const auto r = Harvest({"--policy", "active-viewpoint", "--inner-policy", "always-approach", "--episodes", "4",
                          "--seed", "2", "--threads", "2", "--image-size", "48", "--bunches-per-scene", "2",
                          "--nbv-max-moves", "2", "--out", out.string()});
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_NE(r.stdout_text.find("active-viewpoint: "), std::string::npos) << r.stdout_text;
  const Json summary = seereach::ReadJsonFile(out / "summary.json");
  EXPECT_EQ(summary["policy"], "active-viewpoint");
  const Json report = seereach::ReadJsonFile(out / "active_viewpoint.json");
  EXPECT_TRUE(
      seereach::ValidateJsonSchema(report, "active_viewpoint_report.schema.json", "active_viewpoint.json").empty());
  EXPECT_EQ(report["episodes_total"], 4);
  EXPECT_EQ(report["options"]["max_moves_per_episode"], 2);
  for (const Json& e : report["episodes"]) EXPECT_LE(e["nbv_moves"].get<int>(), 2);
}

TEST(ActiveViewpointCli, BadOptionsAreUsageErrorsAndWriteNothing) {
  seereach::test_support::TempDir tmp;
  const fs::path out = tmp.path() / "run";
  const auto unknown =
      Harvest({"--policy", "active-viewpoint", "--inner-policy", "no-such-policy", "--out", out.string()});
  EXPECT_EQ(unknown.exit_code, 2);
  EXPECT_NE(unknown.stderr_text.find("--inner-policy"), std::string::npos) << unknown.stderr_text;
  const auto rays = Harvest({"--policy", "active-viewpoint", "--nbv-rays-per-axis", "0", "--out", out.string()});
  EXPECT_EQ(rays.exit_code, 2);
  EXPECT_NE(rays.stderr_text.find("rays_per_axis"), std::string::npos) << rays.stderr_text;
  EXPECT_FALSE(fs::exists(out));
  const auto help = Harvest({"--help"});
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.stdout_text.find("--inner-policy"), std::string::npos);
  EXPECT_NE(help.stdout_text.find("--nbv-cost-per-m"), std::string::npos);
}

}  // namespace
