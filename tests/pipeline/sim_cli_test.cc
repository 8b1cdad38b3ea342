// `seereach sim` end to end through the real executable: the session it
// writes validates; a fisheye session reconstructs as accurately and
// honestly as the pinhole targets ask; bad cultivars and options give exit
// 1 / 2 and write nothing.

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "core/json.h"
#include "core/session.h"
#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;
using seereach::test_support::RunProcess;

namespace {

class SimCli : public ::testing::Test {
 protected:
  seereach::test_support::TempDir tmp_{"seereach-simcli"};
  const fs::path dir_ = tmp_.path();
};

TEST_F(SimCli, WritesASessionThatValidates) {
  const std::string out = (dir_ / "s").string();
  const auto sim = RunProcess({SEEREACH_BIN, "sim", "--bunches", "2", "--views-per-bunch", "2", "--width", "160",
                               "--height", "120", "--seed", "4", "--out", out});
  ASSERT_EQ(sim.exit_code, 0) << sim.stderr_text;
  EXPECT_NE(sim.stderr_text.find("4 views"), std::string::npos) << sim.stderr_text;
  const auto validate = RunProcess({SEEREACH_BIN, "validate", out});
  EXPECT_EQ(validate.exit_code, 0) << validate.stderr_text;
  EXPECT_TRUE(fs::exists(dir_ / "s" / "ground_truth.json"));
  // An existing output is not replaced without --overwrite.
  const auto again = RunProcess({SEEREACH_BIN, "sim", "--bunches", "1", "--views-per-bunch", "1", "--out", out});
  EXPECT_EQ(again.exit_code, 2);
  EXPECT_NE(again.stderr_text.find("already exists"), std::string::npos);
}

TEST_F(SimCli, UnknownCultivarIsAnErrorNamingTheAvailableOnes) {
  const auto r = RunProcess({SEEREACH_BIN, "sim", "--cultivar", "pinot_nowhere", "--out", (dir_ / "s").string()});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.stderr_text.find("pinot_nowhere"), std::string::npos) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("medium_leaf"), std::string::npos) << r.stderr_text;
  EXPECT_TRUE(fs::is_empty(dir_));
}

TEST_F(SimCli, InvalidCultivarFileNamesFileAndField) {
  const fs::path bad = dir_ / "bad.json";
  {
    std::string text = "{\"format\": \"seereach.cultivar\", \"format_version\": 1, \"name\": 3}";
    FILE* f = std::fopen(bad.c_str(), "w");
    std::fputs(text.c_str(), f);
    std::fclose(f);
  }
  const auto r = RunProcess({SEEREACH_BIN, "sim", "--cultivar", bad.string(), "--out", (dir_ / "s").string()});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.stderr_text.find("bad.json"), std::string::npos) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("/name"), std::string::npos) << r.stderr_text;
  EXPECT_FALSE(fs::exists(dir_ / "s"));
}

// A 120-degree fisheye wrist camera, rendered, triangulated and evaluated
// against the simulator's truth: the accuracy targets of
// docs/reconstruction-sweep.md (cut point median <= 3 mm, p95 <= 8 mm,
// RMSE/CRLB <= 1.2) and an honest covariance (mean NEES within 3 sigma of
// 3 for the number of cut points; 2.4-3.6 is the pooled target).
TEST_F(SimCli, FisheyeSessionMeetsThePinholeAccuracyTargets) {
  const std::string session = (dir_ / "s").string();
  const auto sim = RunProcess({SEEREACH_BIN,     "sim",  "--camera",          "fisheye",    "--hfov-deg",     "120",
                               "--bunches",      "16",   "--views-per-bunch", "8",          "--standoff-min", "0.4",
                               "--standoff-max", "1.0",  "--no-depth",        "--no-masks", "--seed",         "41",
                               "--out",          session});
  ASSERT_EQ(sim.exit_code, 0) << sim.stderr_text;
  const seereach::Session s = seereach::LoadSession(session);
  ASSERT_EQ(s.cameras.at(0).model, seereach::CameraModelType::kOpenCVFisheye);
  const auto info = RunProcess({SEEREACH_BIN, "info", "--json", session});
  ASSERT_EQ(info.exit_code, 0) << info.stderr_text;
  EXPECT_EQ(seereach::Json::parse(info.stdout_text)["camera_models"], seereach::Json::array({"OPENCV_FISHEYE"}));
  const std::string recon = (dir_ / "r").string();
  const auto tri = RunProcess(
      {SEEREACH_BIN, "triangulate", session, "--out", recon, "--occluded-sigma-scale", "1", "--no-depth-fusion"});
  ASSERT_TRUE(tri.exit_code == 0 || tri.exit_code == 3) << tri.stderr_text;
  const std::string eval_json = (dir_ / "eval.json").string();
  const auto eval = RunProcess({SEEREACH_BIN, "evaluate", session, "--recon", recon, "--json", eval_json});
  ASSERT_EQ(eval.exit_code, 0) << eval.stderr_text;
  const seereach::Json e = seereach::ReadJsonFile(eval_json);
  std::printf("fisheye: %d of %d bunches, cut point median %.2f mm, p95 %.2f mm, RMSE/CRLB %.3f, mean NEES %.2f\n",
              e["num_bunches_found"].get<int>(), e["num_bunches_truth"].get<int>(),
              1e3 * e["cut_point_error_median_m"].get<double>(), 1e3 * e["cut_point_error_p95_m"].get<double>(),
              e["cut_point_rmse_over_crlb"].get<double>(), e["cut_point_mean_nees"].get<double>());
  const int found = e["num_bunches_found"].get<int>();
  EXPECT_GE(found, 15);
  EXPECT_LE(e["cut_point_error_median_m"].get<double>(), 3e-3);
  EXPECT_LE(e["cut_point_error_p95_m"].get<double>(), 8e-3);
  EXPECT_LE(e["cut_point_rmse_over_crlb"].get<double>(), 1.2);
  const double nees = e["cut_point_mean_nees"].get<double>();
  const double band = 3.0 * std::sqrt(6.0 / found);
  EXPECT_GT(nees, 3.0 - band);
  EXPECT_LT(nees, 3.0 + band);
}

TEST_F(SimCli, ImpossibleParametersAreUsageErrors) {
  for (const auto& args : std::vector<std::vector<std::string>>{{"--views-per-bunch", "0"},
                                                                {"--bunches", "0"},
                                                                {"--outlier-rate", "2"},
                                                                {"--standoff-min", "-1"},
                                                                {"--keypoint-sigma-px", "-0.5"},
                                                                {"--camera", "kannala"},
                                                                {"--camera", "fisheye", "--hfov-deg", "165"},
                                                                {"--camera", "fov", "--no-distortion"}}) {
    std::vector<std::string> argv = {SEEREACH_BIN, "sim", "--out", (dir_ / "s").string()};
    argv.insert(argv.end(), args.begin(), args.end());
    const auto r = RunProcess(argv);
    EXPECT_EQ(r.exit_code, 2) << args[0] << ": " << r.stderr_text;
    EXPECT_FALSE(fs::exists(dir_ / "s")) << args[0];
  }
}

}  // namespace
