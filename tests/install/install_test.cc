// `cmake --install` into a temporary prefix, the prefix moved elsewhere, and
// the installed `seereach` run from there: it must find its data (cultivars,
// meshes, the sample session) in PREFIX/share/seereach, and never the source
// tree's.

#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"

namespace seereach {
namespace {

namespace fs = std::filesystem;
using test_support::ProcessResult;
using test_support::RunProcess;
using test_support::TempDir;

std::string Describe(const ProcessResult& r) {
  return "exit " + std::to_string(r.exit_code) + "\nstdout:\n" + r.stdout_text + "\nstderr:\n" + r.stderr_text;
}

class InstalledSeereach : public ::testing::Test {
 protected:
  void SetUp() override {
    // The override would hide which data the binary finds by itself.
    ::unsetenv("SEEREACH_DATA_DIR");
    const fs::path staged = tmp_.path() / "staged";
    const ProcessResult install =
        RunProcess({SEEREACH_CMAKE_COMMAND, "--install", SEEREACH_BUILD_DIR, "--prefix", staged.string(), "--strip"});
    ASSERT_EQ(install.exit_code, 0) << Describe(install);
    // Moved after installing: nothing may depend on the path it was installed to.
    prefix_ = tmp_.path() / "moved";
    fs::rename(staged, prefix_);
    seereach_ = (prefix_ / "bin" / "seereach").string();
    work_ = tmp_.path() / "work";
    fs::create_directories(work_);
  }

  ProcessResult Sim(const fs::path& out) {
    return RunProcess({seereach_, "sim", "--cultivar", "medium_leaf", "--bunches", "1", "--views-per-bunch", "2",
                       "--width", "160", "--height", "120", "--seed", "3", "--out", out.string()},
                      work_);
  }

  TempDir tmp_{"seereach-install"};
  fs::path prefix_;
  fs::path work_;
  std::string seereach_;
};

TEST_F(InstalledSeereach, HoldsTheBinaryItsDataAndTheSchemas) {
  EXPECT_TRUE(fs::is_regular_file(prefix_ / "bin" / "seereach"));
  EXPECT_TRUE(fs::is_regular_file(prefix_ / "bin" / "seereach-torch"));
  EXPECT_TRUE(fs::is_regular_file(prefix_ / "share/seereach/data/cultivars/medium_leaf.json"));
  EXPECT_TRUE(fs::is_directory(prefix_ / "share/seereach/data/meshes"));
  EXPECT_TRUE(fs::is_regular_file(prefix_ / "share/seereach/data/sample_session/session.json"));
  EXPECT_TRUE(fs::is_regular_file(prefix_ / "share/seereach/schemas/session.schema.json"));
}

TEST_F(InstalledSeereach, SimulatesAndValidatesFromTheMovedPrefix) {
  const fs::path session = work_ / "session";
  const ProcessResult sim = Sim(session);
  ASSERT_EQ(sim.exit_code, 0) << Describe(sim);
  EXPECT_TRUE(fs::is_regular_file(session / "session.json"));

  const ProcessResult validate = RunProcess({seereach_, "validate", session.string()}, work_);
  EXPECT_EQ(validate.exit_code, 0) << Describe(validate);
  const ProcessResult sample =
      RunProcess({seereach_, "validate", (prefix_ / "share/seereach/data/sample_session").string()}, work_);
  EXPECT_EQ(sample.exit_code, 0) << Describe(sample);
}

// Without its installed data the binary fails and names the installed path:
// it does not fall back to the source tree, whose data/ is still there.
TEST_F(InstalledSeereach, NeverFallsBackToTheSourceTree) {
  ASSERT_TRUE(fs::is_regular_file(fs::path(SEEREACH_SOURCE_DIR) / "data/cultivars/medium_leaf.json"));
  fs::remove_all(prefix_ / "share/seereach/data/cultivars");
  const ProcessResult sim = Sim(work_ / "session");
  EXPECT_NE(sim.exit_code, 0) << Describe(sim);
  const std::string installed_cultivars = (prefix_ / "share/seereach/data/cultivars").string();
  EXPECT_NE(sim.stderr_text.find(installed_cultivars), std::string::npos) << Describe(sim);
  EXPECT_EQ(sim.stderr_text.find(std::string(SEEREACH_SOURCE_DIR) + "/data"), std::string::npos) << Describe(sim);
  EXPECT_FALSE(fs::exists(work_ / "session" / "session.json"));
}

// `seereach` does not load libtorch (its start-up cost); the commands that
// need it run in `seereach-torch` beside it, with the same arguments, and a
// missing `seereach-torch` is an error naming where it was looked for.
TEST_F(InstalledSeereach, RunsTheLibtorchCommandsInSeereachTorchBesideIt) {
  ::setenv("LD_DEBUG", "libs", 1);
  const ProcessResult version = RunProcess({seereach_, "--version"}, work_);
  ::unsetenv("LD_DEBUG");
  ASSERT_EQ(version.exit_code, 0) << Describe(version);
  EXPECT_NE(version.stderr_text.find("libstdc++"), std::string::npos) << "LD_DEBUG printed nothing";
  EXPECT_EQ(version.stderr_text.find("libtorch"), std::string::npos) << "seereach loads libtorch";

  const std::vector<std::string> bench = {
      seereach_, "train",         "--bench", "--bench-widths", "0.25", "--bench-size", "32", "--bench-batch",
      "2",       "--bench-steps", "1",       "--threads",      "1"};
  const ProcessResult forwarded = RunProcess(bench, work_);
  ASSERT_EQ(forwarded.exit_code, 0) << Describe(forwarded);
  EXPECT_EQ(forwarded.stdout_text.rfind("width  samples/s", 0), 0u) << Describe(forwarded);
  EXPECT_NE(forwarded.stdout_text.find("\n 0.25 "), std::string::npos) << Describe(forwarded);

  const fs::path torch = prefix_ / "bin" / "seereach-torch";
  fs::remove(torch);
  const ProcessResult missing = RunProcess(bench, work_);
  EXPECT_EQ(missing.exit_code, 1) << Describe(missing);
  EXPECT_NE(missing.stderr_text.find(torch.string()), std::string::npos) << Describe(missing);
  EXPECT_NE(missing.stderr_text.find("'seereach train' runs in seereach-torch"), std::string::npos)
      << Describe(missing);
  EXPECT_EQ(missing.stdout_text, "");
  const ProcessResult missing_export =
      RunProcess({seereach_, "export", "model", (work_ / "run").string(), "--out", (work_ / "model").string()}, work_);
  EXPECT_EQ(missing_export.exit_code, 1) << Describe(missing_export);
  EXPECT_NE(missing_export.stderr_text.find("'seereach export model' runs in seereach-torch"), std::string::npos)
      << Describe(missing_export);
  EXPECT_FALSE(fs::exists(work_ / "model"));
  // Help and usage errors of those commands, and every other command, need no seereach-torch.
  const ProcessResult help = RunProcess({seereach_, "help", "train"}, work_);
  EXPECT_EQ(help.exit_code, 0) << Describe(help);
  EXPECT_NE(help.stdout_text.find("--resume"), std::string::npos) << Describe(help);
  const ProcessResult usage = RunProcess({seereach_, "experiment", "--out", "x"}, work_);
  EXPECT_EQ(usage.exit_code, 2) << Describe(usage);
  EXPECT_NE(usage.stderr_text.find("--config"), std::string::npos) << Describe(usage);
  EXPECT_EQ(Sim(work_ / "session").exit_code, 0);
}

}  // namespace
}  // namespace seereach
