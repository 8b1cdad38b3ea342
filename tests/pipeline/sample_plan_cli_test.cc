// The sampling plan round-trips through `seereach sim --plan`, end to end
// through the real executable: sim (exact sensors) → triangulate → belief →
// label → sample → sim --plan. Every rendered view is the planned pose in
// the same scene: its true camera distance is the planned distance to
// float precision (bounded by the labels' target error, triangle
// inequality), its bunch is the planned one, and its in-band flag agrees
// with the scene's true d* wherever no d* in the belief's [q05, q95] says
// otherwise. Bad plans give exit 1 naming file and field, and write nothing.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <string>

#include <gtest/gtest.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/atomic_file.h"
#include "core/json.h"
#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;
using seereach::Json;
using seereach::test_support::RunProcess;

namespace {

constexpr double kEps = 0.1;

Eigen::Vector3d Vec(const Json& j) {
  return Eigen::Vector3d(j[0].get<double>(), j[1].get<double>(), j[2].get<double>());
}

Eigen::Quaterniond Quat(const Json& j) {
  return Eigen::Quaterniond(j[0].get<double>(), j[1].get<double>(), j[2].get<double>(), j[3].get<double>());
}

bool InBand(double d, double d_star) { return std::abs(d - d_star) <= kEps * d_star; }

// Runs `seereach ARGS`; exit 3 (items rejected, e.g. untriangulated tracks) is
// accepted where `rejects_ok`.
std::string Seereach(const std::vector<std::string>& args, bool rejects_ok = false) {
  std::vector<std::string> argv = {SEEREACH_BIN};
  argv.insert(argv.end(), args.begin(), args.end());
  const auto r = RunProcess(argv);
  EXPECT_TRUE(r.exit_code == 0 || (rejects_ok && r.exit_code == 3)) << args[0] << ": " << r.stderr_text;
  return r.stdout_text + r.stderr_text;
}

struct LabelInfo {
  std::optional<double> q05, q95;
};

// One simulated session taken through the label stage, shared by the tests.
class SamplePlanCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    temp_ = new seereach::test_support::TempDir("seereach-plancli");
    dir_ = new fs::path(temp_->path());
    const std::string s = (*dir_ / "s").string();
    // Exact sensors: the labels' target centres are the true ones to
    // rounding, so planned and true distances agree to float precision.
    Seereach({"sim", "--bunches", "4", "--views-per-bunch", "5", "--width", "320", "--height", "240", "--seed", "3",
              "--exact", "--threads", "2", "--out", s});
    // A stated 1 px: `auto` would estimate the exact sensors' noise as ~0,
    // and the d* ranges the round trip below relies on would collapse.
    Seereach({"triangulate", s, "--out", (*dir_ / "r").string(), "--sigma-px", "1", "--no-depth-fusion",
              "--no-progress", "--threads", "2"},
             /*rejects_ok=*/true);
    // The disk model: the band is checked against the ground truth's disk d*.
    Seereach({"belief", s, "--recon", (*dir_ / "r").string(), "--out", (*dir_ / "b").string(), "--samples", "512",
              "--occluder-model", "disk", "--no-progress", "--threads", "2"});
    Seereach({"label", s, "--belief", (*dir_ / "b").string(), "--out", (*dir_ / "l").string(), "--no-progress"});
  }
  static void TearDownTestSuite() {
    delete dir_;
    delete temp_;
  }
  static fs::path Labels() { return *dir_ / "l"; }

  static std::map<std::pair<int64_t, int64_t>, LabelInfo> ReadLabelInfo() {
    std::map<std::pair<int64_t, int64_t>, LabelInfo> out;
    std::ifstream in(Labels() / "labels.jsonl");
    std::string line;
    while (std::getline(in, line)) {
      const Json j = Json::parse(line);
      LabelInfo info;
      if (!j["d_star_min_q05_m"].is_null()) info.q05 = j["d_star_min_q05_m"].get<double>();
      if (!j["d_star_min_q95_m"].is_null()) info.q95 = j["d_star_min_q95_m"].get<double>();
      out[{j["view_id"].get<int64_t>(), j["bunch_instance_id"].get<int64_t>()}] = info;
    }
    return out;
  }

  static seereach::test_support::TempDir* temp_;
  static fs::path* dir_;
};

seereach::test_support::TempDir* SamplePlanCli::temp_ = nullptr;
fs::path* SamplePlanCli::dir_ = nullptr;

TEST_F(SamplePlanCli, BoundaryPlanRoundTripsThroughSimPlan) {
  const fs::path plan_file = *dir_ / "boundary.json";
  const std::string printed = Seereach({"sample", "--labels", Labels().string(), "--out", plan_file.string(),
                                        "--budget", "40", "--band-fraction", "0.5", "--seed", "1"});
  EXPECT_NE(printed.find("40 samples"), std::string::npos) << printed;
  const Json plan = seereach::ReadJsonFile(plan_file);
  ASSERT_GT(plan["summary"]["num_band_bunches"].get<int>(), 0) << "no lateral leaf in the scene: pick another seed";
  const fs::path out = *dir_ / "planned";
  Seereach({"sim", "--plan", plan_file.string(), "--out", out.string(), "--threads", "2"});
  EXPECT_EQ(RunProcess({SEEREACH_BIN, "validate", out.string()}).exit_code, 0);

  const Json gt = seereach::ReadJsonFile(out / "ground_truth.json");
  const Json original = seereach::ReadJsonFile(*dir_ / "s" / "ground_truth.json");
  EXPECT_EQ(gt["bunches"], original["bunches"]);  // the same scene
  EXPECT_EQ(gt["leaves"], original["leaves"]);
  const Json session = seereach::ReadJsonFile(out / "session.json");
  EXPECT_EQ(session["session_id"], plan["plan_id"]);
  EXPECT_EQ(session["provenance"]["plan"]["num_samples"], 40);

  const auto labels = ReadLabelInfo();
  const Json& samples = plan["samples"];
  ASSERT_EQ(gt["views"].size(), samples.size());
  int drawn_from_band = 0, agree = 0, explained = 0, unexplained = 0;
  double worst_target_error = 0;
  for (size_t i = 0; i < samples.size(); ++i) {
    const Json& s = samples[i];
    const Json& v = gt["views"][i];
    SCOPED_TRACE("sample " + std::to_string(i + 1));
    EXPECT_EQ(v["view_id"], s["sample_id"]);
    // Rendered exactly at the planned pose.
    EXPECT_LT((Vec(v["true_world_from_cam"]["translation_m"]) - Vec(s["world_from_cam"]["translation_m"])).norm(),
              1e-15);
    EXPECT_LT(
        Quat(v["true_world_from_cam"]["rotation_wxyz"]).angularDistance(Quat(s["world_from_cam"]["rotation_wxyz"])),
        1e-12);
    // Of the planned bunch.
    const Json& bunch = gt["bunches"][v["target_bunch_id"].get<size_t>()];
    EXPECT_EQ(bunch["instance_id"], s["bunch_instance_id"]);
    const Json* vb = nullptr;
    for (const Json& b : v["bunches"]) {
      if (b["bunch_id"] == v["target_bunch_id"]) vb = &b;
    }
    ASSERT_NE(vb, nullptr) << "the planned bunch is not in its view";
    // The true distance is the planned one, up to where the labels put the target.
    const double target_error = (Vec(bunch["cut_point_m"]) - Vec(s["target_centre_m"])).norm();
    worst_target_error = std::max(worst_target_error, target_error);
    const double d = s["d_m"].get<double>();
    EXPECT_LE(std::abs((*vb)["d_m"].get<double>() - d), target_error + 1e-13);
    // In band: against the smallest true d* of the lateral leaves of the rendered view.
    std::optional<double> true_d_star;
    for (const Json& leaf : (*vb)["leaves"]) {
      if (leaf["regime"] != "lateral" || leaf["d_star_m"].is_null()) continue;
      const double ds = leaf["d_star_m"].get<double>();
      true_d_star = true_d_star ? std::min(*true_d_star, ds) : ds;
    }
    const bool truth = true_d_star && InBand((*vb)["d_m"].get<double>(), *true_d_star);
    drawn_from_band += s["drawn_from"] == "band";
    if (s["in_band"].get<bool>() == truth) {
      ++agree;
      continue;
    }
    // A disagreement is the belief's when some d* in its [q05, q95] gives the truth.
    const LabelInfo& info = labels.at({s["source_view_id"].get<int64_t>(), s["bunch_instance_id"].get<int64_t>()});
    bool possible = false;
    if (info.q05 && info.q95) {
      const double lo = d / (1 + kEps), hi = d / (1 - kEps);
      possible = truth ? (*info.q95 >= lo && *info.q05 <= hi) : (*info.q05 < lo || *info.q95 > hi);
    }
    possible ? ++explained : ++unexplained;
  }
  EXPECT_EQ(drawn_from_band, 20);
  EXPECT_LT(worst_target_error, 1e-9);
  std::printf("in band vs truth: %d agree, %d within the belief's d* range, %d not; worst target error %.1e m\n", agree,
              explained, unexplained, worst_target_error);
  EXPECT_EQ(unexplained, 0);
  EXPECT_GE(agree, 20);
}

TEST_F(SamplePlanCli, UniformPlanInBandShareIsTheBandsShare) {
  const fs::path plan_file = *dir_ / "uniform.json";
  Seereach({"sample", "--labels", Labels().string(), "--out", plan_file.string(), "--strategy", "uniform", "--budget",
            "2000", "--seed", "2"});
  const Json plan = seereach::ReadJsonFile(plan_file);
  const double lo = plan["options"]["min_distance_m"].get<double>();
  const double hi = plan["options"]["max_distance_m"].get<double>();
  double expected = 0, variance = 0;
  int in_band = 0;
  for (const Json& s : plan["samples"]) {
    EXPECT_EQ(s["drawn_from"], "range");
    in_band += s["in_band"].get<bool>();
    if (s["d_star_m"].is_null()) continue;
    const double ds = s["d_star_m"].get<double>();
    const double p = std::max(0.0, std::min(hi, (1 + kEps) * ds) - std::max(lo, (1 - kEps) * ds)) / (hi - lo);
    expected += p;
    variance += p * (1 - p);
  }
  EXPECT_EQ(plan["summary"]["num_in_band"].get<int>(), in_band);
  EXPECT_NEAR(in_band, expected, 4 * std::sqrt(variance) + 1);
}

TEST_F(SamplePlanCli, PlannedSessionIsIdenticalForAnyThreadCountAndNoNoiseIsExact) {
  const fs::path plan_file = *dir_ / "small.json";
  Seereach({"sample", "--labels", Labels().string(), "--out", plan_file.string(), "--budget", "6", "--seed", "5"});
  Seereach({"sim", "--plan", plan_file.string(), "--out", (*dir_ / "t1").string(), "--threads", "1"});
  Seereach({"sim", "--plan", plan_file.string(), "--out", (*dir_ / "t2").string(), "--threads", "2"});
  for (const char* f :
       {"session.json", "ground_truth.json", "annotations.json", "images/000003.png", "depth/000006.png"}) {
    EXPECT_EQ(seereach::ReadFileBytes(*dir_ / "t1" / f), seereach::ReadFileBytes(*dir_ / "t2" / f)) << f;
  }
  Seereach({"sim", "--plan", plan_file.string(), "--no-noise", "--out", (*dir_ / "exact").string()});
  const Json plan = seereach::ReadJsonFile(plan_file);
  const Json session = seereach::ReadJsonFile(*dir_ / "exact" / "session.json");
  EXPECT_EQ(session["provenance"]["plan"]["noise"], "none");
  for (size_t i = 0; i < 6; ++i) {
    const Json& pose = session["views"][i]["world_from_cam"];
    EXPECT_LT((Vec(pose["translation_m"]) - Vec(plan["samples"][i]["world_from_cam"]["translation_m"])).norm(), 1e-15);
  }
}

TEST_F(SamplePlanCli, BadPlansAreExit1NamingFileAndFieldAndWriteNothing) {
  const fs::path plan_file = *dir_ / "good.json";
  Seereach({"sample", "--labels", Labels().string(), "--out", plan_file.string(), "--budget", "4"});
  const Json good = seereach::ReadJsonFile(plan_file);
  struct Case {
    const char* field;
    Json plan;
  };
  std::vector<Case> cases;
  Json j = good;
  j["samples"][1]["bunch_instance_id"] = 999;
  cases.push_back({"/samples/1/bunch_instance_id", j});
  j = good;
  j["options"]["band_fraction"] = 1.5;
  cases.push_back({"/options/band_fraction", j});
  j = good;
  j["options"]["band_eps"] = -0.1;
  cases.push_back({"/options/band_eps", j});
  j = good;
  j["session_provenance"].erase("scene");
  cases.push_back({"/session_provenance/scene", j});
  for (const Case& c : cases) {
    const fs::path bad = *dir_ / "bad.json";
    seereach::WriteJsonFile(bad, c.plan);
    const fs::path out = *dir_ / "never";
    const auto r = RunProcess({SEEREACH_BIN, "sim", "--plan", bad.string(), "--out", out.string()});
    EXPECT_EQ(r.exit_code, 1) << c.field << ": " << r.stderr_text;
    EXPECT_NE(r.stderr_text.find(bad.string()), std::string::npos) << r.stderr_text;
    EXPECT_NE(r.stderr_text.find(c.field), std::string::npos) << r.stderr_text;
    EXPECT_FALSE(fs::exists(out));
  }
  // Scene options are the plan's: giving one is a usage error.
  const auto usage = RunProcess(
      {SEEREACH_BIN, "sim", "--plan", plan_file.string(), "--bunches", "3", "--out", (*dir_ / "never").string()});
  EXPECT_EQ(usage.exit_code, 2) << usage.stderr_text;
  EXPECT_NE(usage.stderr_text.find("--bunches"), std::string::npos) << usage.stderr_text;
  // F outside [0, 1] and negative ε on the command line: usage errors
  // naming the flag (exit 2), no plan.
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"--band-fraction", "1.5"}, std::vector<std::string>{"--band-eps", "-0.1"}}) {
    std::vector<std::string> argv = {SEEREACH_BIN,      "sample", "--labels",
                                     Labels().string(), "--out",  (*dir_ / "never.json").string()};
    argv.insert(argv.end(), args.begin(), args.end());
    const auto r = RunProcess(argv);
    EXPECT_EQ(r.exit_code, 2) << args[0] << ": " << r.stderr_text;
    EXPECT_NE(r.stderr_text.find("usage error: " + args[0] + " must be"), std::string::npos) << r.stderr_text;
    EXPECT_FALSE(fs::exists(*dir_ / "never.json"));
  }
}

}  // namespace
