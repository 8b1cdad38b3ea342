// Training datasets: configuration errors, determinism over thread counts,
// split disjointness, the boundary sampler against the uniform one, replay
// of stored frames, and the bad-input cases of the CLI.

#include <fstream>
#include <set>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "dataset/dataset.h"
#include "tests/bad_inputs/subprocess.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;
using seereach::InputError;
using seereach::UsageError;
using seereach::test_support::RunProcess;
using seereach::test_support::TempDir;
namespace ds = seereach::dataset;

namespace {

// A tiny dataset: 2 scenes x 2 bunches x 2 episodes at 24 x 24.
const char* kTinyConfig = R"(name: tiny
seed: 3
cultivars: [medium_leaf]
scenes: {first_seed: 40, count: 2}
episodes: {bunches_per_scene: 2, per_bunch: 2}
sampling: {strategy: boundary, boundary_fraction: 0.5, band_eps: 0.1}
observation: {width: 24, height: 24}
action_chunk: 5
max_episode_s: 12
expert_budget_s: 10
splits: {train: 0.5, valid: 0.25, test: 0.25}
)";

fs::path WriteText(const fs::path& path, const std::string& text) {
  std::ofstream(path) << text;
  return path;
}

std::string ConfigError(const std::string& text) {
  TempDir dir;
  try {
    ds::LoadDatasetConfig(WriteText(dir.path() / "c.yaml", text));
  } catch (const UsageError& e) {
    return e.what();
  }
  return "";
}

ds::DatasetBuildSummary Build(const std::string& text, const fs::path& out, int threads) {
  const fs::path config = WriteText(out.parent_path() / (out.stem().string() + ".yaml"), text);
  ds::DatasetBuildOptions o;
  o.config = ds::LoadDatasetConfig(config);
  o.out_file = out;
  o.num_threads = threads;
  return ds::BuildDataset(o);
}

// The tiny dataset, built once for the tests that only read it.
const fs::path& TinyFile() {
  static TempDir dir("seereach-dataset");
  static const fs::path file = [] {
    const fs::path f = dir.path() / "tiny.h5";
    Build(kTinyConfig, f, 1);
    return f;
  }();
  return file;
}

TEST(DatasetConfig, UnknownKeyIsNamedWithItsLine) {
  const std::string e = ConfigError("seed: 1\nscenes: {count: 1}\nsampling:\n  strategy: boundary\n  fraction: 0.5\n");
  EXPECT_NE(e.find("c.yaml:5"), std::string::npos) << e;
  EXPECT_NE(e.find("unknown key '/sampling/fraction'"), std::string::npos) << e;
}

TEST(DatasetConfig, WrongTypeIsNamedWithItsLine) {
  const std::string e = ConfigError("scenes: {count: 1}\nseed: seven\n");
  EXPECT_NE(e.find("c.yaml:2"), std::string::npos) << e;
  EXPECT_NE(e.find("/seed"), std::string::npos) << e;
}

TEST(DatasetConfig, SceneInTwoSplitsIsRefused) {
  const std::string e = ConfigError(
      "scenes: {first_seed: 5, count: 3}\nsplits:\n  assign:\n    train: [5, 6]\n    test: [6]\n");
  // Either listing of seed 6 may be the one named (keys are read in order of name).
  EXPECT_TRUE(e.find("c.yaml:4: key '/splits/assign/train/1'") != std::string::npos ||
              e.find("c.yaml:5: key '/splits/assign/test/0'") != std::string::npos)
      << e;
  EXPECT_NE(e.find("scene seed 6"), std::string::npos) << e;
  EXPECT_NE(e.find("two splits"), std::string::npos) << e;
}

TEST(DatasetConfig, UnknownCultivarAndBadFractionsAreRefused) {
  EXPECT_NE(ConfigError("scenes: {count: 1}\ncultivars: [no_such_vine]\n").find("/cultivars/0"), std::string::npos);
  EXPECT_NE(ConfigError("scenes: {count: 1}\nsplits: {train: 0.5, valid: 0.1, test: 0.1}\n").find("must be 1"),
            std::string::npos);
  EXPECT_NE(ConfigError("scenes: {count: 1}\nsplits: {held_out_cultivar: medium_leaf}\n").find("only cultivar"),
            std::string::npos);
}

TEST(DatasetConfig, SplitOfABunchIsAFunctionOfTheBunch) {
  ds::DatasetConfig c;
  c.assign["test"] = {9};
  EXPECT_EQ(ds::BunchSplit(c, "medium_leaf", 9, 0), "test");
  c.cultivars = {"medium_leaf", "large_leaf_dense"};
  c.held_out_cultivar = "large_leaf_dense";
  EXPECT_EQ(ds::BunchSplit(c, "large_leaf_dense", 3, 1), "heldout_cultivar");
  EXPECT_EQ(ds::BunchSplit(c, "medium_leaf", 3, 1), ds::BunchSplit(c, "medium_leaf", 3, 1));
}

TEST(DatasetBuild, SameBytesForAnyThreadCount) {
  TempDir dir;
  Build(kTinyConfig, dir.path() / "t2.h5", 2);
  EXPECT_EQ(seereach::ReadFileBytes(TinyFile()), seereach::ReadFileBytes(dir.path() / "t2.h5"));
}

TEST(DatasetBuild, LayoutCountsAndSplitsByBunch) {
  const ds::DatasetInfo info = ds::ReadDatasetInfo(TinyFile());
  EXPECT_EQ(info.demos, 8);
  std::map<std::string, std::string> split_of_bunch;
  int listed = 0;
  for (const auto& [split, names] : info.masks) {
    for (const std::string& name : names) {
      ++listed;
      const ds::DemoRecord d = ds::ReadDemo(TinyFile(), std::stoll(name.substr(5)));
      EXPECT_EQ(d.split, split);
      const std::string key = d.cultivar + "/" + std::to_string(d.scene_seed) + "/" + std::to_string(d.target_bunch);
      if (split_of_bunch.count(key)) {
        EXPECT_EQ(split_of_bunch[key], split) << key;
      }
      split_of_bunch[key] = split;
    }
  }
  EXPECT_EQ(listed, 8);
  const ds::DemoRecord d = ds::ReadDemo(TinyFile(), 1);
  ASSERT_GT(d.num_slow(), 0);
  EXPECT_EQ(d.rgb.size(), static_cast<size_t>(d.num_slow()) * 24 * 24 * 3);
  EXPECT_EQ(d.actions.size(), static_cast<size_t>(d.num_slow()) * 5 * ds::kCommandSize);
  for (int j = 0; j < d.num_slow(); ++j) {
    // Truth targets are one-hot on s_phys and E[s] = helps - hurts.
    EXPECT_FLOAT_EQ(d.sign_target[3 * j] + d.sign_target[3 * j + 1] + d.sign_target[3 * j + 2], 1.0f);
    EXPECT_FLOAT_EQ(d.gate_target[j], d.sign_target[3 * j] - d.sign_target[3 * j + 1]);
    EXPECT_EQ(d.gate_target[j], static_cast<float>(d.s_phys[j]));
    // The first command of the chunk is the fast tick's own.
    const int f = d.slow_fast_index[j];
    EXPECT_FLOAT_EQ(d.actions[j * 5 * ds::kCommandSize], static_cast<float>(d.fast_command[f * ds::kCommandSize]));
    EXPECT_EQ(d.fast_slow_index[f], j);
  }
}

TEST(DatasetBuild, StoredFramesEqualADirectRenderOfTheReplayedState) {
  const ds::DemoRecord d = ds::ReadDemo(TinyFile(), 2);
  for (int j : {0, d.num_slow() - 1}) {
    const seereach::sim::Observation obs = ds::ReplayObservation(TinyFile(), 2, j);
    const size_t n = 24 * 24;
    EXPECT_TRUE(std::equal(obs.rgb.begin(), obs.rgb.end(), d.rgb.begin() + j * n * 3)) << "slow tick " << j;
    EXPECT_TRUE(std::equal(obs.depth_mm.begin(), obs.depth_mm.end(), d.depth_mm.begin() + j * n)) << "slow tick " << j;
  }
}

TEST(DatasetBuild, BoundaryStartsAreInBandAndUniformOnesMostlyNot) {
  TempDir dir;
  std::string uniform = kTinyConfig;
  uniform.replace(uniform.find("strategy: boundary, boundary_fraction: 0.5"), 42, "strategy: uniform");
  const ds::DatasetBuildSummary u = Build(uniform, dir.path() / "u.h5", 2);
  const ds::DatasetBuildSummary b = Build(kTinyConfig, dir.path() / "b.h5", 2);
  EXPECT_EQ(u.episodes, b.episodes);
  EXPECT_EQ(b.boundary_starts + b.boundary_fallbacks, 4);  // round(0.5 * 8)
  // Every boundary start was checked in band at its start.
  EXPECT_GE(b.start_in_band_share * b.episodes, b.boundary_starts);
  EXPECT_GT(b.start_in_band_share, u.start_in_band_share);
  // The same episodes: scenes, bunches, seeds; only the starts differ.
  for (int64_t id = 1; id <= 8; ++id) {
    const ds::DemoRecord x = ds::ReadDemo(dir.path() / "u.h5", id), y = ds::ReadDemo(dir.path() / "b.h5", id);
    EXPECT_EQ(x.scene_seed, y.scene_seed);
    EXPECT_EQ(x.target_bunch, y.target_bunch);
    EXPECT_EQ(x.episode_seed, y.episode_seed);
  }
}

TEST(DatasetBuild, UnwritableOutputWritesNothing) {
  TempDir dir;
  ds::DatasetBuildOptions o;
  o.config = ds::LoadDatasetConfig(WriteText(dir.path() / "c.yaml", kTinyConfig));
  o.out_file = dir.path() / "missing" / "x.h5";
  EXPECT_THROW(ds::BuildDataset(o), InputError);
  fs::create_directories(dir.path() / "ro");
  fs::permissions(dir.path() / "ro", fs::perms::owner_read | fs::perms::owner_exec);
  o.out_file = dir.path() / "ro" / "x.h5";
  if (::geteuid() != 0) {
    EXPECT_THROW(ds::BuildDataset(o), InputError);
    EXPECT_TRUE(fs::is_empty(dir.path() / "ro"));
  }
  fs::permissions(dir.path() / "ro", fs::perms::owner_all);
}

TEST(DatasetCli, InfoShowAndBadFiles) {
  TempDir dir;
  const auto info = RunProcess({SEEREACH_BIN, "dataset", "info", TinyFile().string()});
  EXPECT_EQ(info.exit_code, 0) << info.stderr_text;
  EXPECT_NE(info.stdout_text.find("8 demos"), std::string::npos) << info.stdout_text;
  const auto show = RunProcess({SEEREACH_BIN, "dataset", "show", TinyFile().string(), "--demo", "3", "--out",
                                (dir.path() / "show").string()});
  EXPECT_EQ(show.exit_code, 0) << show.stderr_text;
  EXPECT_TRUE(fs::exists(dir.path() / "show" / "index.html"));
  EXPECT_TRUE(fs::exists(dir.path() / "show" / "frames" / "rgb_0000.png"));
  const auto missing = RunProcess({SEEREACH_BIN, "dataset", "show", TinyFile().string(), "--demo", "99", "--out",
                                   (dir.path() / "show99").string()});
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.stderr_text.find("no demo 99"), std::string::npos) << missing.stderr_text;
  EXPECT_FALSE(fs::exists(dir.path() / "show99"));

  const std::string bytes = seereach::ReadFileBytes(TinyFile());
  const fs::path truncated = dir.path() / "truncated.h5";
  seereach::AtomicWriteFile(truncated, std::string_view(bytes).substr(0, bytes.size() / 2));
  const auto t = RunProcess({SEEREACH_BIN, "dataset", "info", truncated.string()});
  EXPECT_EQ(t.exit_code, 1);
  EXPECT_NE(t.stderr_text.find("truncated"), std::string::npos) << t.stderr_text;
  const fs::path text = WriteText(dir.path() / "notes.h5", "not hdf5\n");
  const auto n = RunProcess({SEEREACH_BIN, "dataset", "info", text.string()});
  EXPECT_EQ(n.exit_code, 1);
  EXPECT_NE(n.stderr_text.find("not an HDF5 file"), std::string::npos) << n.stderr_text;
}

TEST(DatasetCli, BuildErrorsExitWithTheirCodes) {
  TempDir dir;
  const fs::path bad = WriteText(dir.path() / "bad.yaml", "scenes: {count: 1}\nsplits: {tran: 0.8}\n");
  const auto r = RunProcess({SEEREACH_BIN, "dataset", "build", "--config", bad.string(), "--out",
                             (dir.path() / "x.h5").string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.stderr_text.find("bad.yaml:2"), std::string::npos) << r.stderr_text;
  const fs::path good = WriteText(dir.path() / "good.yaml", kTinyConfig);
  const auto u = RunProcess({SEEREACH_BIN, "dataset", "build", "--config", good.string(), "--out",
                             (dir.path() / "nodir" / "x.h5").string()});
  EXPECT_EQ(u.exit_code, 1);
  EXPECT_NE(u.stderr_text.find("does not exist"), std::string::npos) << u.stderr_text;
  EXPECT_FALSE(fs::exists(dir.path() / "x.h5"));
}

}  // namespace
