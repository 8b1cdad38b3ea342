// Training datasets: configuration errors, determinism over thread counts,
// split disjointness, the boundary sampler against the uniform one, replay
// of stored frames, and the bad-input cases of the CLI.

#include <signal.h>

#include <chrono>
#include <fstream>
#include <set>
#include <thread>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/sha256.h"
#include "dataset/dataset.h"
#include "policy/model_file.h"
#include "tests/pipeline/run_test_support.h"
#include "tests/policy/reference_model.h"
#include "tests/support/subprocess.h"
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
  const std::string e =
      ConfigError("scenes: {first_seed: 5, count: 3}\nsplits:\n  assign:\n    train: [5, 6]\n    test: [6]\n");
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

// Delayed switches: the proprioception's running option (what the
// simulator ran) lags the recorded expert option at some switches when the
// probability is positive, at none when it is 0; a lagging tick kept the
// option that was running, and the expert's choice is recorded again.
TEST(DatasetBuild, DelayedSwitchesRunTheOldOptionAndRecordTheExperts) {
  TempDir dir;
  std::string delayed = kTinyConfig;
  delayed += "expert_switch_delay_probability: 0.5\n";
  Build(delayed, dir.path() / "delayed.h5", 2);
  int lagging_plain = 0, lagging_delayed = 0, switches_delayed = 0;
  for (int64_t id = 1; id <= 8; ++id) {
    for (const bool with_delay : {false, true}) {
      const ds::DemoRecord d = ds::ReadDemo(with_delay ? dir.path() / "delayed.h5" : TinyFile(), id);
      const size_t n = d.fast_option.size();
      for (size_t t = 1; t < n; ++t) {
        const int running = static_cast<int>(d.fast_proprio[t * ds::kProprioSize + 11]);
        if (running == d.fast_option[t - 1]) continue;
        (with_delay ? lagging_delayed : lagging_plain)++;
        if (!with_delay) continue;
        // It kept running the option it ran before, and the expert asks again.
        EXPECT_EQ(running, static_cast<int>(d.fast_proprio[(t - 1) * ds::kProprioSize + 11]))
            << "demo " << id << " tick " << t;
        switches_delayed += d.fast_option[t] == d.fast_option[t - 1];
      }
    }
  }
  EXPECT_EQ(lagging_plain, 0);
  EXPECT_GT(lagging_delayed, 0);
  // The replay runs what the simulator ran: the stored frames come back.
  for (int64_t id = 1; id <= 8; ++id) {
    const ds::DemoRecord d = ds::ReadDemo(dir.path() / "delayed.h5", id);
    const int j = d.num_slow() - 1;
    const seereach::sim::Observation obs = ds::ReplayObservation(dir.path() / "delayed.h5", id, j);
    EXPECT_TRUE(std::equal(obs.rgb.begin(), obs.rgb.end(), d.rgb.begin() + j * 24 * 24 * 3)) << "demo " << id;
  }
  EXPECT_GT(switches_delayed, 0);
  EXPECT_NE(ConfigError("scenes: {count: 1}\nexpert_switch_delay_probability: 1\n"), "");
}

// Rollout episodes: a model drives and the replanning expert labels. The
// simulator ran the model's options (the running option in the next
// tick's proprioception), the replay with the stored executed actions
// gives the stored frames back, every episode starts as in the same
// configuration without rollouts, the first label of each is the expert's
// first action there, and the expert's own episodes are those of that
// configuration, byte for byte in their arrays.
TEST(DatasetBuild, RolloutEpisodesRunTheModelAndTheExpertLabelsThem) {
  TempDir dir;
  namespace pol = seereach::policy;
  pol::ModelConfig m = pol::test::SmallConfig(pol::Variant::kFull, 0.25, 32, 32);
  m.vocab_size = static_cast<int>(seereach::sim::HarvestVocabulary().size());
  m.action_chunk = 5;
  pol::WriteModelFile(dir.path() / "m.srm", m, pol::test::RandomTensors(m, 7));
  std::string plain = kTinyConfig;
  plain.replace(plain.find("width: 24, height: 24"), 21, "width: 32, height: 32");
  Build(plain, dir.path() / "plain.h5", 1);
  const ds::DatasetBuildSummary with =
      Build(plain + "rollout: {policy: m.srm, fraction: 0.5}\n", dir.path() / "rollout.h5", 2);
  const ds::DatasetInfo info = ds::ReadDatasetInfo(dir.path() / "rollout.h5");
  EXPECT_EQ(info.meta.at("config").at("rollout").at("policy_sha256"), seereach::Sha256OfFile(dir.path() / "m.srm"));
  EXPECT_TRUE(info.meta.at("features").contains("fast/executed_option"));
  int rollouts = 0, disagreements = 0;
  for (int64_t id = 1; id <= 8; ++id) {
    const ds::DemoRecord a = ds::ReadDemo(dir.path() / "plain.h5", id);
    const ds::DemoRecord b = ds::ReadDemo(dir.path() / "rollout.h5", id);
    EXPECT_FALSE(a.rollout);
    EXPECT_EQ(a.start_camera_centre_m, b.start_camera_centre_m) << "demo " << id;
    EXPECT_EQ(a.split, b.split) << "demo " << id;
    ASSERT_FALSE(b.fast_option.empty());
    EXPECT_EQ(a.fast_option[0], b.fast_option[0]) << "demo " << id;
    EXPECT_EQ(std::vector<double>(a.fast_command.begin(), a.fast_command.begin() + ds::kCommandSize),
              std::vector<double>(b.fast_command.begin(), b.fast_command.begin() + ds::kCommandSize))
        << "demo " << id;
    if (!b.rollout) {
      EXPECT_EQ(a.rgb, b.rgb) << "demo " << id;
      EXPECT_EQ(a.fast_command, b.fast_command) << "demo " << id;
      EXPECT_EQ(a.fast_option, b.fast_option) << "demo " << id;
      EXPECT_TRUE(b.executed_option.empty());
      continue;
    }
    ++rollouts;
    const size_t n = b.fast_option.size();
    ASSERT_EQ(b.executed_option.size(), n);
    ASSERT_EQ(b.executed_command.size(), n * ds::kCommandSize);
    for (size_t t = 0; t < n; ++t) {
      if (t + 1 < n) {
        EXPECT_EQ(static_cast<int>(b.fast_proprio[(t + 1) * ds::kProprioSize + 11]), b.executed_option[t])
            << "demo " << id << " tick " << t;
      }
      disagreements += b.executed_option[t] != b.fast_option[t];
    }
    const int j = b.num_slow() - 1;
    const seereach::sim::Observation obs = ds::ReplayObservation(dir.path() / "rollout.h5", id, j);
    EXPECT_TRUE(std::equal(obs.rgb.begin(), obs.rgb.end(), b.rgb.begin() + j * 32 * 32 * 3)) << "demo " << id;
  }
  EXPECT_EQ(with.rollout_episodes, rollouts);
  EXPECT_EQ(info.rollout_demos, rollouts);
  EXPECT_EQ(info.rollout_successes, with.rollout_successes);
  EXPECT_NE(info.ToText().find(fmt::format("rollouts: {} demos", rollouts)), std::string::npos) << info.ToText();
  EXPECT_GT(rollouts, 0);
  EXPECT_LT(rollouts, 8);
  // A model with random weights is not the expert.
  EXPECT_GT(disagreements, 0);
  // Same bytes for any thread count.
  Build(plain + "rollout: {policy: m.srm, fraction: 0.5}\n", dir.path() / "rollout1.h5", 1);
  EXPECT_EQ(seereach::ReadFileBytes(dir.path() / "rollout.h5"), seereach::ReadFileBytes(dir.path() / "rollout1.h5"));
}

TEST(DatasetBuild, BadRolloutsAreRefusedNamingTheKey) {
  TempDir dir;
  namespace pol = seereach::policy;
  pol::ModelConfig m = pol::test::SmallConfig(pol::Variant::kFull, 0.25, 32, 32);
  m.vocab_size = static_cast<int>(seereach::sim::HarvestVocabulary().size());
  pol::WriteModelFile(dir.path() / "m.srm", m, pol::test::RandomTensors(m, 7));
  auto error = [&](const std::string& text) {
    try {
      ds::LoadDatasetConfig(WriteText(dir.path() / "c.yaml", text));
    } catch (const UsageError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error("scenes: {count: 1}\nrollout: {policy: missing.srm}\n").find("no such model file"),
            std::string::npos);
  EXPECT_NE(error("scenes: {count: 1}\nrollout: {policy: m.srm, fraction: 1.5}\n").find("rollout"), std::string::npos);
  EXPECT_NE(error("scenes: {count: 1}\nrollout: {fraction: 0.5}\n").find("policy"), std::string::npos);
  const std::string pinned =
      error("scenes: {count: 1}\nrollout: {policy: m.srm, policy_sha256: " + std::string(64, 'a') + "}\n");
  EXPECT_NE(pinned.find("policy_sha256"), std::string::npos) << pinned;
  EXPECT_NE(
      error("scenes: {count: 1}\nexpert_switch_delay_probability: 0.2\nrollout: {policy: m.srm}\n").find("choose one"),
      std::string::npos);
  // The model's image size must be the observation's: an input error at
  // build time, and nothing is written.
  std::string small = kTinyConfig;  // 24 x 24 observations
  EXPECT_THROW(Build(small + "rollout: {policy: m.srm}\n", dir.path() / "x.h5", 1), InputError);
  EXPECT_FALSE(fs::exists(dir.path() / "x.h5"));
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
  const auto show = RunProcess(
      {SEEREACH_BIN, "dataset", "show", TinyFile().string(), "--demo", "3", "--out", (dir.path() / "show").string()});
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
  const auto r =
      RunProcess({SEEREACH_BIN, "dataset", "build", "--config", bad.string(), "--out", (dir.path() / "x.h5").string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.stderr_text.find("bad.yaml:2"), std::string::npos) << r.stderr_text;
  const fs::path good = WriteText(dir.path() / "good.yaml", kTinyConfig);
  const auto u = RunProcess(
      {SEEREACH_BIN, "dataset", "build", "--config", good.string(), "--out", (dir.path() / "nodir" / "x.h5").string()});
  EXPECT_EQ(u.exit_code, 1);
  EXPECT_NE(u.stderr_text.find("does not exist"), std::string::npos) << u.stderr_text;
  EXPECT_FALSE(fs::exists(dir.path() / "x.h5"));
}

// sign_source reconstruction: every slow tick gets the label of its view
// (or is counted as missing), the targets are distributions with
// E[s] = helps - hurts, they carry the belief's uncertainty (not one-hot
// like the truth's), and the file is the same for 1 and 2 threads.
TEST(DatasetBuild, ReconstructionTargetsAreLabelsOfTheEpisodesViews) {
  TempDir dir;
  std::string text = kTinyConfig;
  text += "sign_source: reconstruction\n";
  const fs::path config = WriteText(dir.path() / "rec.yaml", text);
  ds::DatasetBuildOptions o;
  o.config = ds::LoadDatasetConfig(config);
  o.out_file = dir.path() / "rec1.h5";
  o.num_threads = 1;
  ds::BuildDataset(o);
  o.out_file = dir.path() / "rec2.h5";
  o.num_threads = 2;
  ds::BuildDataset(o);
  EXPECT_EQ(seereach::ReadFileBytes(dir.path() / "rec1.h5"), seereach::ReadFileBytes(dir.path() / "rec2.h5"));

  const ds::DatasetInfo info = ds::ReadDatasetInfo(dir.path() / "rec1.h5");
  EXPECT_EQ(info.meta.at("sign_source"), "reconstruction");
  const seereach::Json& counts = info.meta.at("reconstruction_targets");
  EXPECT_EQ(counts.at("labelled").get<int64_t>() + counts.at("missing").get<int64_t>(), info.slow_ticks);
  EXPECT_GT(counts.at("labelled").get<int64_t>(), info.slow_ticks / 2);
  int soft = 0, differs_from_truth = 0;
  for (int64_t id = 1; id <= info.demos; ++id) {
    const ds::DemoRecord d = ds::ReadDemo(dir.path() / "rec1.h5", id);
    for (int j = 0; j < d.num_slow(); ++j) {
      const float* t = &d.sign_target[3 * j];
      EXPECT_NEAR(t[0] + t[1] + t[2], 1.0, 1e-5);
      EXPECT_NEAR(d.gate_target[j], t[0] - t[1], 1e-6);
      EXPECT_TRUE(t[0] == 0.0f || t[1] == 0.0f) << "helps and hurts are never both positive";
      soft += *std::max_element(t, t + 3) < 0.999f;
      const int truth_index = d.s_phys[j] > 0 ? 0 : (d.s_phys[j] < 0 ? 1 : 2);
      differs_from_truth += t[truth_index] < 0.999f;
    }
  }
  EXPECT_GT(soft, 0) << "labels from a belief carry uncertainty";
  EXPECT_GT(differs_from_truth, 0);
}

// A dataset of 6 scenes: enough parts for shards of unequal size and for a
// kill to land between parts.
std::string SixSceneConfig() {
  std::string text = kTinyConfig;
  text.replace(text.find("count: 2"), 8, "count: 6");
  return text;
}

std::vector<fs::path> HiddenFiles(const fs::path& dir) {
  std::vector<fs::path> hidden;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.path().filename().string()[0] == '.') hidden.push_back(e.path());
  }
  return hidden;
}

TEST(DatasetBuild, ShardsMergedEqualASingleProcessBuild) {
  TempDir dir;
  const fs::path config = WriteText(dir.path() / "six.yaml", SixSceneConfig());
  ds::DatasetBuildOptions single;
  single.config = ds::LoadDatasetConfig(config);
  single.out_file = dir.path() / "single.h5";
  const ds::DatasetBuildSummary s = ds::BuildDataset(single);
  EXPECT_EQ(s.parts_built, 6);
  EXPECT_FALSE(fs::exists(dir.path() / "single.h5.parts")) << "the work directory is removed after assembling";

  // Three shards into one work directory, in an order other than 0, 1, 2.
  ds::DatasetBuildOptions shard = single;
  shard.out_file = dir.path() / "sharded.h5";
  shard.shard_count = 3;
  for (int index : {2, 0, 1}) {
    shard.shard_index = index;
    shard.num_threads = 1 + index % 2;
    const ds::DatasetBuildSummary part = ds::BuildDataset(shard);
    EXPECT_FALSE(part.assembled);
    EXPECT_EQ(part.parts_built, 2);
    EXPECT_FALSE(fs::exists(shard.out_file)) << "a shard does not assemble";
  }
  // Merging before every shard has run names what is missing.
  const fs::path work = shard.EffectiveWorkDir();
  fs::rename(work / "part-00004-medium_leaf-44.h5", dir.path() / "held.h5");
  try {
    ds::MergeDatasetParts(shard);
    ADD_FAILURE() << "merge with a missing part must fail";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("1 of 6 parts are missing (part-00004-medium_leaf-44.h5)"), std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(fs::exists(shard.out_file));
  fs::rename(dir.path() / "held.h5", work / "part-00004-medium_leaf-44.h5");
  const ds::DatasetBuildSummary merged = ds::MergeDatasetParts(shard);
  EXPECT_TRUE(merged.assembled);
  EXPECT_EQ(seereach::ReadFileBytes(shard.out_file), seereach::ReadFileBytes(single.out_file));
  EXPECT_FALSE(fs::exists(work));
}

TEST(DatasetBuild, PartsOfAnotherConfigurationOrAStaleWorkDirAreRefused) {
  TempDir dir;
  ds::DatasetBuildOptions o;
  o.config = ds::LoadDatasetConfig(WriteText(dir.path() / "c.yaml", kTinyConfig));
  o.out_file = dir.path() / "x.h5";
  o.shard_count = 2;
  ds::BuildDataset(o);  // shard 0: one part in x.h5.parts
  o.shard_count = 1;
  try {
    ds::BuildDataset(o);
    ADD_FAILURE() << "a work directory with parts needs --resume";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("--resume"), std::string::npos) << e.what();
  }
  ds::DatasetBuildOptions other = o;
  std::string text = kTinyConfig;
  text.replace(text.find("seed: 3"), 7, "seed: 4");
  other.config = ds::LoadDatasetConfig(WriteText(dir.path() / "other.yaml", text));
  other.resume = true;
  try {
    ds::BuildDataset(other);
    ADD_FAILURE() << "a part of another configuration must be refused";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("another configuration"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("part-00000-medium_leaf-40.h5"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(o.out_file));
  o.resume = true;
  const ds::DatasetBuildSummary resumed = ds::BuildDataset(o);
  EXPECT_EQ(resumed.parts_reused, 1);
  EXPECT_EQ(resumed.parts_built, 1);
  EXPECT_EQ(seereach::ReadFileBytes(o.out_file), seereach::ReadFileBytes(TinyFile()));
}

TEST(DatasetBuild, ShardSpecs) {
  EXPECT_EQ(ds::ParseShardSpec("0/1"), std::make_pair(0, 1));
  EXPECT_EQ(ds::ParseShardSpec("3/4"), std::make_pair(3, 4));
  for (const char* bad : {"4/4", "-1/2", "1", "a/2", "1/0", "1/2x"}) {
    EXPECT_THROW(ds::ParseShardSpec(bad), UsageError) << bad;
  }
  ::setenv("SLURM_ARRAY_TASK_ID", "5", 1);
  ::setenv("SLURM_ARRAY_TASK_COUNT", "4", 1);
  ::setenv("SLURM_ARRAY_TASK_MIN", "3", 1);
  EXPECT_EQ(ds::ParseShardSpec("slurm"), std::make_pair(2, 4));
  ::unsetenv("SLURM_ARRAY_TASK_ID");
  EXPECT_THROW(ds::ParseShardSpec("slurm"), UsageError);
  ::unsetenv("SLURM_ARRAY_TASK_COUNT");
  ::unsetenv("SLURM_ARRAY_TASK_MIN");
}

// kill -9 of a real `seereach dataset build` between and inside parts, then
// --resume: the file is byte-identical to an uninterrupted build's and no
// temporary is left.
TEST(DatasetCli, KilledBuildResumedEqualsAnUninterruptedOne) {
  TempDir dir;
  const fs::path config = WriteText(dir.path() / "six.yaml", SixSceneConfig());
  auto args = [&](const fs::path& out, bool resume) {
    std::vector<std::string> a = {SEEREACH_BIN, "dataset",    "build",     "--config", config.string(),
                                  "--out",      out.string(), "--threads", "2"};
    if (resume) a.push_back("--resume");
    return a;
  };
  const auto reference = RunProcess(args(dir.path() / "reference.h5", false));
  ASSERT_EQ(reference.exit_code, 0) << reference.stderr_text;

  const fs::path out = dir.path() / "killed.h5";
  const fs::path work = dir.path() / "killed.h5.parts";
  int killed_midway = 0;
  std::string log;
  for (int attempt = 0; attempt < 8 && !fs::exists(out); ++attempt) {
    const size_t before = fs::exists(work) ? std::distance(fs::directory_iterator(work), fs::directory_iterator()) : 0;
    const pid_t pid = seereach::test_support::Spawn(args(out, attempt > 0), dir.path() / "killed.log");
    // Kill once this attempt has committed a part (or after a timeout).
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (std::chrono::steady_clock::now() < deadline) {
      size_t parts = 0;
      if (fs::exists(work)) {
        for (const auto& e : fs::directory_iterator(work)) parts += e.path().filename().string()[0] != '.';
      }
      if (parts > before || fs::exists(out)) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(40 * attempt));
    ::kill(pid, SIGKILL);
    const int status = seereach::test_support::Wait(pid);
    size_t parts = 0;
    if (fs::exists(work)) {
      for (const auto& e : fs::directory_iterator(work)) parts += e.path().filename().string()[0] != '.';
    }
    log += "attempt " + std::to_string(attempt) + ": " + (status == 128 + SIGKILL ? "killed" : "finished") + ", " +
           std::to_string(parts) + "/6 parts\n";
    if (status == 128 + SIGKILL && parts > 0 && parts < 6) ++killed_midway;
  }
  EXPECT_GE(killed_midway, 2) << log;
  const auto rerun = RunProcess(args(out, false));
  if (fs::exists(work)) {
    EXPECT_EQ(rerun.exit_code, 2) << "a leftover work directory needs --resume\n" << rerun.stderr_text;
  }
  const auto resumed = RunProcess(args(out, true));
  ASSERT_EQ(resumed.exit_code, 0) << resumed.stderr_text << log;
  EXPECT_EQ(seereach::ReadFileBytes(out), seereach::ReadFileBytes(dir.path() / "reference.h5")) << log;
  EXPECT_FALSE(fs::exists(work));
  EXPECT_TRUE(HiddenFiles(dir.path()).empty()) << HiddenFiles(dir.path()).front();
  RecordProperty("kills", log);
}

}  // namespace
