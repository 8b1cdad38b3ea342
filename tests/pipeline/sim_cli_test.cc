// `seereach sim` end to end through the real executable: the session it
// writes validates; bad cultivars and options give exit 1 / 2 and write nothing.

#include <cstdlib>
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "tests/bad_inputs/subprocess.h"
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
  const auto sim = RunProcess({SEEREACH_BIN, "sim", "--bunches", "2", "--views-per-bunch", "2", "--width",
                               "160", "--height", "120", "--seed", "4", "--out", out});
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

TEST_F(SimCli, ImpossibleParametersAreUsageErrors) {
  for (const auto& args : std::vector<std::vector<std::string>>{
           {"--views-per-bunch", "0"}, {"--bunches", "0"}, {"--outlier-rate", "2"},
           {"--standoff-min", "-1"}, {"--keypoint-sigma-px", "-0.5"}}) {
    std::vector<std::string> argv = {SEEREACH_BIN, "sim", "--out", (dir_ / "s").string()};
    argv.insert(argv.end(), args.begin(), args.end());
    const auto r = RunProcess(argv);
    EXPECT_EQ(r.exit_code, 2) << args[0] << ": " << r.stderr_text;
    EXPECT_FALSE(fs::exists(dir_ / "s")) << args[0];
  }
}

}  // namespace
