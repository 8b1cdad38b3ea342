// The runtime as the harvest simulator's policy: the callbacks compute what
// the branches compute, invalid observations pause, and an exported model
// runs closed-loop episodes deterministically for any thread count.

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/json.h"
#include "policy/harvest_adapter.h"
#include "sim/harvest.h"
#include "tests/policy/reference_model.h"
#include "tests/support/temp_dir.h"

namespace seereach::policy {
namespace {

std::shared_ptr<const PolicyModel> Model(const test_support::TempDir& dir, int size) {
  ModelConfig c = test::SmallConfig(Variant::kFull, 0.5, size, size);
  c.vocab_size = static_cast<int>(sim::HarvestVocabulary().size());
  c.action_chunk = 5;
  WriteModelFile(dir.path() / "m.srm", c, test::RandomTensors(c, 4));
  return PolicyModel::Load(dir.path() / "m.srm");
}

sim::Observation Observation(int size, double t) {
  sim::Observation o;
  o.width = o.height = size;
  o.rgb.resize(3 * size * size);
  o.depth_mm.resize(size * size);
  for (size_t i = 0; i < o.rgb.size(); ++i) o.rgb[i] = static_cast<uint8_t>(i * 37 % 251);
  for (size_t i = 0; i < o.depth_mm.size(); ++i) o.depth_mm[i] = static_cast<uint16_t>(300 + i * 13 % 1500);
  o.instruction_tokens = sim::TokenizeInstruction("harvest the bunch");
  o.time_s = o.proprio.time_s = t;
  o.proprio.arm_extension_m = 0.3;
  return o;
}

TEST(RuntimeHarvestPolicy, CallbacksComputeWhatTheBranchesCompute) {
  test_support::TempDir dir("policy-adapter");
  auto model = Model(dir, 32);
  RuntimeHarvestPolicy policy(model, {1.5, 3.0}, "model");
  const sim::Observation obs = Observation(32, 1.0);
  const sim::SlowResult r = policy.Slow(obs);
  ASSERT_TRUE(r.valid);
  // The same through the branches directly.
  std::vector<float> rgbd(4 * 32 * 32);
  FillRgbd(obs.rgb.data(), obs.depth_mm.data(), 32, 32, rgbd.data());
  std::vector<int32_t> instr(kInstructionLength, 0);
  for (size_t k = 0; k < obs.instruction_tokens.size() && k < instr.size(); ++k) instr[k] = obs.instruction_tokens[k];
  const auto pv = sim::ProprioVector(obs.proprio);
  SlowBranch slow(model);
  ASSERT_EQ(slow.Run(rgbd.data(), instr.data(), pv.data()), RunStatus::kOk);
  EXPECT_EQ(r.gate, slow.g());
  EXPECT_EQ(r.sign_probabilities, slow.sign_probabilities());
  sim::Proprioception p = obs.proprio;
  p.time_s = 1.2;
  const sim::Action a = policy.Fast(r, p);
  FastBranch fast(model);
  const auto pv2 = sim::ProprioVector(p);
  ASSERT_EQ(fast.Run(slow.features(), slow.g(), pv2.data()), RunStatus::kOk);
  for (int o = 0; o < kNumOptions; ++o) EXPECT_FLOAT_EQ(a.option_probabilities[o], fast.option_probabilities()[o]);
  for (int ch = 0; ch < 3; ++ch) {
    EXPECT_FLOAT_EQ(a.base_command[ch], fast.commands()[ch]);
    EXPECT_FLOAT_EQ(a.arm_command[ch], fast.commands()[3 + ch]);
  }
  // Stale past 1.5 s: g = 0; past 3 s: pause.
  p.time_s = 1.0 + 2.0;
  policy.Fast(r, p);
  EXPECT_EQ(policy.stale_ticks(), 1);
  p.time_s = 1.0 + 3.5;
  const sim::Action paused = policy.Fast(r, p);
  EXPECT_EQ(paused.option_probabilities[kPauseOption], 1.0);
  EXPECT_EQ(policy.paused_ticks(), 1);
}

TEST(RuntimeHarvestPolicy, WrongImageSizeOrNanIsNotRunAndPauses) {
  test_support::TempDir dir("policy-adapter-bad");
  auto model = Model(dir, 32);
  RuntimeHarvestPolicy policy(model, {1.5, 3.0}, "model");
  const sim::SlowResult r = policy.Slow(Observation(48, 0.0));
  EXPECT_FALSE(r.valid);
  EXPECT_EQ(policy.rejected_observations(), 1);
  sim::Proprioception p;
  p.time_s = 0.1;
  EXPECT_EQ(policy.Fast(r, p).option_probabilities[kPauseOption], 1.0);
  sim::Observation nan_obs = Observation(32, 0.0);
  nan_obs.proprio.base_x_m = std::nan("");
  EXPECT_FALSE(policy.Slow(nan_obs).valid);
  EXPECT_EQ(policy.rejected_observations(), 2);
}

TEST(RuntimeHarvestPolicy, ClosedLoopEpisodesAreDeterministicForAnyThreadCount) {
  test_support::TempDir dir("policy-adapter-loop");
  auto model = Model(dir, 32);
  std::string bytes[2];
  for (int k = 0; k < 2; ++k) {
    sim::HarvestRunOptions o;
    o.policy = "model:m.srm";
    o.policy_factory = [model] {
      return std::make_unique<RuntimeHarvestPolicy>(model, WatchdogOptions{}, "model:m.srm");
    };
    o.episodes = 3;
    o.seed = 2;
    o.num_threads = k + 1;
    o.svg_episodes = 0;
    o.harvest.image_width = o.harvest.image_height = 32;
    o.harvest.bunches_per_scene = 2;
    o.out_dir = dir.path() / ("run" + std::to_string(k));
    const sim::HarvestRunSummary s = sim::RunHarvest(o);
    EXPECT_EQ(s.episodes, 3);
    EXPECT_GT(s.ticks, 3);
    bytes[k] = ReadFileBytes(o.out_dir / "episodes.jsonl");
  }
  EXPECT_EQ(bytes[0], bytes[1]);
  EXPECT_NE(bytes[0].find("model:m.srm"), std::string::npos);
}

}  // namespace
}  // namespace seereach::policy
