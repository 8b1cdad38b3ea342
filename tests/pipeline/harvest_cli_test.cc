// `seereach harvest` end to end through the executable: a run writes
// schema-valid logs and a summary; a start plan drives the starts; bad
// input (unknown policy, cultivar or option value, a plan from another
// scene, an impossible start) exits 1 or 2 naming the field and writes
// nothing.

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/json.h"
#include "core/pose_json.h"
#include "labeling/sample_plan.h"
#include "sim/cultivar.h"
#include "sim/scene.h"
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

// The shipped example plan (a simulator session's provenance: medium_leaf,
// 4 bunches, seed 3), its samples moved to `camera` offsets from bunches 0
// and 1 of the regenerated scene, at 0.6 m along their approach axes.
Json PlanWithStarts(const Eigen::Vector3d& shift = Eigen::Vector3d::Zero(), double distance = 0.6) {
  Json plan = seereach::ReadJsonFile(fs::path(SEEREACH_SOURCE_DIR) / "schemas/examples/sample_plan.example.json");
  const Json& scene_json = plan["session_provenance"]["scene"];
  seereach::sim::SceneOptions so;
  so.num_bunches = scene_json["num_bunches"];
  so.seed = scene_json["seed"];
  so.approach_yaw_sd_rad = scene_json["approach_yaw_sd_rad"];
  so.approach_pitch_sd_rad = scene_json["approach_pitch_sd_rad"];
  const auto scene = seereach::sim::GenerateVineyardRow(seereach::sim::LoadCultivar("medium_leaf"), so);
  for (int k = 0; k < 2; ++k) {
    const auto& b = scene.bunches[k];
    const Eigen::Vector3d cut = b.peduncle.cut_point_world + shift;
    Json& s = plan["samples"][k];
    s["bunch_instance_id"] = b.instance_id;
    s["target_centre_m"] = {cut.x(), cut.y(), cut.z()};
    s["d_m"] = distance;
    s["world_from_cam"] = seereach::PoseToJson(seereach::LookAtPose(cut - distance * b.approach_dir_world, cut));
    s["d_star_m"] = nullptr;
    s["in_band"] = false;
  }
  return plan;
}

std::string Write(const fs::path& path, const Json& j) {
  seereach::WriteJsonFile(path, j);
  return path.string();
}

std::vector<Json> ReadLines(const fs::path& path) {
  std::vector<Json> lines;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) lines.push_back(Json::parse(line));
  return lines;
}

TEST(HarvestCli, WritesValidLogsAndASummary) {
  seereach::test_support::TempDir tmp;
  const fs::path out = tmp.path() / "run";
  const auto r = Harvest({"--policy", "oracle-sign", "--episodes", "6", "--seed", "3", "--threads", "2", "--image-size",
                          "32", "--out", out.string()});
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const auto lines = ReadLines(out / "episodes.jsonl");
  ASSERT_EQ(lines.size(), 6u);
  int successes = 0;
  for (size_t i = 0; i < lines.size(); ++i) {
    EXPECT_TRUE(seereach::ValidateJsonSchema(lines[i], "harvest_episode.schema.json", "episodes.jsonl").empty());
    EXPECT_EQ(lines[i]["episode_id"], static_cast<int>(i) + 1);
    EXPECT_EQ(lines[i]["policy"], "oracle-sign");
    successes += lines[i]["outcome"]["success"].get<bool>();
  }
  const Json summary = seereach::ReadJsonFile(out / "summary.json");
  EXPECT_TRUE(seereach::ValidateJsonSchema(summary, "harvest_summary.schema.json", "summary.json").empty());
  EXPECT_DOUBLE_EQ(summary["success_rate"].get<double>(), successes / 6.0);
  EXPECT_TRUE(fs::exists(out / "trajectories" / "episode_000001.svg"));
}

TEST(HarvestCli, AStartPlanDrivesTheStarts) {
  seereach::test_support::TempDir tmp;
  const Json plan = PlanWithStarts();
  const std::string plan_file = Write(tmp.path() / "plan.json", plan);
  const fs::path out = tmp.path() / "run";
  const auto r = Harvest({"--policy", "always-approach", "--episodes", "4", "--start-plan", plan_file, "--image-size",
                          "32", "--out", out.string()});
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const auto lines = ReadLines(out / "episodes.jsonl");
  ASSERT_EQ(lines.size(), 4u);
  for (size_t i = 0; i < lines.size(); ++i) {
    const Json& sample = plan["samples"][i % 2];
    EXPECT_EQ(lines[i]["start"]["plan_sample_id"], sample["sample_id"]);
    EXPECT_EQ(lines[i]["target_bunch_instance_id"], sample["bunch_instance_id"]);
    for (int a = 0; a < 3; ++a) {
      EXPECT_NEAR(lines[i]["start"]["camera_centre_m"][a].get<double>(),
                  sample["world_from_cam"]["translation_m"][a].get<double>(), 1e-12);
    }
    EXPECT_NEAR(lines[i]["start"]["d_m"].get<double>(), 0.6, 1e-9);
  }
}

struct BadCase {
  std::vector<std::string> args;
  int exit_code;
  std::string says;  // the field or value the message must name
};

TEST(HarvestCli, BadInputNamesTheFieldAndWritesNothing) {
  seereach::test_support::TempDir tmp;
  const std::string other_scene = Write(tmp.path() / "other.json", PlanWithStarts(Eigen::Vector3d(0.05, 0, 0)));
  // Beyond the row: 5 m in front of the first bunch, along -x of the row.
  Json beyond = PlanWithStarts();
  {
    Json& s = beyond["samples"][0];
    const Eigen::Vector3d cut(s["target_centre_m"][0], s["target_centre_m"][1], s["target_centre_m"][2]);
    const Eigen::Vector3d camera = cut + Eigen::Vector3d(-3.0, 0.3, 0.0);
    s["d_m"] = (cut - camera).norm();
    s["world_from_cam"] = seereach::PoseToJson(seereach::LookAtPose(camera, cut));
  }
  const std::string beyond_file = Write(tmp.path() / "beyond.json", beyond);
  const std::string close_file = Write(tmp.path() / "close.json", PlanWithStarts(Eigen::Vector3d::Zero(), 0.05));
  const std::string good_plan = Write(tmp.path() / "good.json", PlanWithStarts());
  const std::vector<BadCase> cases = {
      {{"--policy", "greedy"}, 2, "--policy"},
      {{"--cultivar", "no_such_cultivar"}, 1, "no_such_cultivar"},
      {{"--episodes", "0"}, 2, "--episodes"},
      {{"--tick-hz", "-5"}, 2, "tick_hz"},
      {{"--slow-hz", "20"}, 2, "slow_hz"},
      {{"--image-size", "4"}, 2, "image size"},
      {{"--slow-latency-ms", "-1"}, 2, "slow_latency_ms"},
      {{"--start-plan", other_scene}, 1, "/samples/0/target_centre_m"},
      {{"--start-plan", good_plan, "--cultivar", "large_leaf_dense"}, 1, "/session_provenance/cultivar"},
      {{"--start-plan", beyond_file}, 1, "beyond the row"},
      {{"--start-plan", close_file}, 1, "closest reach"},
      {{"--start-plan", (tmp.path() / "missing.json").string()}, 1, "missing.json"},
  };
  for (const BadCase& c : cases) {
    const fs::path out = tmp.path() / "out";
    std::vector<std::string> args = {"--episodes", "2", "--out", out.string()};
    args.insert(args.begin(), c.args.begin(), c.args.end());
    if (c.args[0] == "--episodes") args.erase(args.begin() + 2, args.begin() + 4);
    const auto r = Harvest(args);
    SCOPED_TRACE(c.args[0] + " " + c.args[1]);
    EXPECT_EQ(r.exit_code, c.exit_code) << r.stderr_text;
    EXPECT_NE(r.stderr_text.find(c.says), std::string::npos) << r.stderr_text;
    EXPECT_FALSE(fs::exists(out));
  }
}

}  // namespace
