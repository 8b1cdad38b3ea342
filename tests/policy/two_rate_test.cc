// The two-rate executor: the latest-value handoff never tears, the watchdog
// zeroes g past the stale bound and pauses past the pause bound, and a
// stalled slow thread does not stall the fast one.

#include <cmath>
#include <mutex>
#include <thread>

#include <gtest/gtest.h>

#include "policy/two_rate.h"
#include "tests/policy/reference_model.h"
#include "tests/support/temp_dir.h"

namespace seereach::policy {
namespace {

// The payload of packet `seq`: every value a function of seq, so a packet
// mixing two publishes shows.
float Value(uint64_t seq, size_t i) { return static_cast<float>((seq * 7919 + i * 31) % 65521); }

TEST(LatestFeatures, MillionHandoffsNoTornRead) {
  constexpr uint64_t kPublishes = 1'000'000;
  const int td = 48, d = 16;
  LatestFeatures latest(td, d);
  std::atomic<bool> done{false};
  std::thread writer([&] {
    for (uint64_t s = 1; s <= kPublishes; ++s) {
      FeaturePacket& p = latest.back();
      for (size_t i = 0; i < p.tokens.size(); ++i) p.tokens[i] = Value(s, i);
      for (size_t i = 0; i < p.z.size(); ++i) p.z[i] = Value(s, 1000 + i);
      for (int i = 0; i < kNumOptions; ++i) p.intent_logits[i] = Value(s, 2000 + i);
      p.g = Value(s, 3000);
      p.observation_time_s = static_cast<double>(s);
      latest.Publish();
    }
    done = true;
  });
  uint64_t reads = 0, torn = 0, distinct = 0, last_seq = 0, backwards = 0;
  while (true) {
    const bool finished = done.load();
    const FeaturePacket& p = latest.Latest();
    ++reads;
    if (p.sequence != 0) {
      const uint64_t s = p.sequence;
      bool ok = p.observation_time_s == static_cast<double>(s) && p.g == Value(s, 3000);
      for (size_t i = 0; i < p.tokens.size(); ++i) ok = ok && p.tokens[i] == Value(s, i);
      for (size_t i = 0; i < p.z.size(); ++i) ok = ok && p.z[i] == Value(s, 1000 + i);
      for (int i = 0; i < kNumOptions; ++i) ok = ok && p.intent_logits[i] == Value(s, 2000 + i);
      torn += ok ? 0 : 1;
      backwards += s < last_seq ? 1 : 0;
      distinct += s != last_seq ? 1 : 0;
      last_seq = s;
    }
    if (finished) break;
  }
  writer.join();
  EXPECT_EQ(torn, 0u);
  EXPECT_EQ(backwards, 0u);
  EXPECT_EQ(last_seq, kPublishes);  // the reader ends on the newest packet
  EXPECT_GT(distinct, 1u);
  RecordProperty("reads", std::to_string(reads));
  RecordProperty("distinct_packets_seen", std::to_string(distinct));
}

std::shared_ptr<const PolicyModel> SmallModel(const test_support::TempDir& dir) {
  const ModelConfig c = test::SmallConfig(Variant::kFull, 0.5, 32, 32);
  WriteModelFile(dir.path() / "m.srm", c, test::RandomTensors(c, 21));
  return PolicyModel::Load(dir.path() / "m.srm");
}

TEST(Watchdog, StaleFeaturesZeroTheGateThenPause) {
  test_support::TempDir dir("policy-watchdog");
  auto model = SmallModel(dir);
  const ModelConfig& c = model->config();
  SlowBranch slow(model);
  LatestFeatures latest(c.tokens() * c.feature_dim(), c.feature_dim());
  const WatchdogOptions watchdog{1.0, 2.0};
  FastController controller(model, watchdog);
  FastBranch direct(model);
  ManualClock clock;
  const auto in = test::MakeInputs(c, 8);

  // Before anything is published: the safe option.
  EXPECT_TRUE(controller.Tick(latest.Latest(), 0.0, in.proprio.data()).paused);

  ASSERT_EQ(RunSlowAndPublish(slow, in.rgbd.data(), in.instruction.data(), in.proprio.data(), 0.0, latest),
            RunStatus::kOk);
  ASSERT_GT(std::abs(slow.g()), 1e-4f);  // so g = 0 is observable
  const double tick = 0.1;
  int first_stale = -1, first_pause = -1;
  for (int i = 0; i <= 35; ++i) {
    clock.Set(i * tick);
    const FastDecision& d = controller.Tick(latest.Latest(), clock.NowSeconds(), in.proprio.data());
    const double age = clock.NowSeconds();
    EXPECT_NEAR(d.feature_age_s, age, 1e-9);
    if (age <= 1.0 + 1e-9) {
      EXPECT_FALSE(d.stale) << i;
      EXPECT_EQ(d.g_used, slow.g()) << i;
      ASSERT_EQ(direct.Run(slow.features(), slow.g(), in.proprio.data()), RunStatus::kOk);
      for (int o = 0; o < kNumOptions; ++o)
        EXPECT_FLOAT_EQ(d.option_probabilities[o], direct.option_probabilities()[o]);
    } else if (age <= 2.0 + 1e-9) {
      if (first_stale < 0) first_stale = i;
      EXPECT_TRUE(d.stale) << i;
      EXPECT_FALSE(d.paused) << i;
      EXPECT_EQ(d.g_used, 0.0f);
      ASSERT_EQ(direct.Run(slow.features(), 0.0f, in.proprio.data()), RunStatus::kOk);
      for (int o = 0; o < kNumOptions; ++o)
        EXPECT_FLOAT_EQ(d.option_probabilities[o], direct.option_probabilities()[o]);
    } else {
      if (first_pause < 0) first_pause = i;
      EXPECT_TRUE(d.paused) << i;
      EXPECT_EQ(d.option_probabilities[kPauseOption], 1.0f);
      for (float v : d.commands) EXPECT_EQ(v, 0.0f);
    }
  }
  EXPECT_EQ(first_stale, 11);  // the first tick past the 1.0 s bound
  EXPECT_EQ(first_pause, 21);
  // A fresh publish recovers at once.
  ASSERT_EQ(RunSlowAndPublish(slow, in.rgbd.data(), in.instruction.data(), in.proprio.data(), 3.5, latest),
            RunStatus::kOk);
  const FastDecision& d = controller.Tick(latest.Latest(), 3.6, in.proprio.data());
  EXPECT_FALSE(d.stale);
  EXPECT_FALSE(d.paused);
  EXPECT_EQ(d.feature_sequence, 2u);
}

TEST(Watchdog, NonFiniteProprioceptionPausesAndFlags) {
  test_support::TempDir dir("policy-watchdog-nan");
  auto model = SmallModel(dir);
  const ModelConfig& c = model->config();
  SlowBranch slow(model);
  LatestFeatures latest(c.tokens() * c.feature_dim(), c.feature_dim());
  FastController controller(model, {1.0, 2.0});
  auto in = test::MakeInputs(c, 8);
  ASSERT_EQ(RunSlowAndPublish(slow, in.rgbd.data(), in.instruction.data(), in.proprio.data(), 0.0, latest),
            RunStatus::kOk);
  in.proprio[3] = std::nanf("");
  const FastDecision& d = controller.Tick(latest.Latest(), 0.1, in.proprio.data());
  EXPECT_TRUE(d.paused);
  EXPECT_EQ(d.status, RunStatus::kNonFiniteInput);
  // A NaN image is not published: the fast branch keeps the last good packet.
  auto bad = test::MakeInputs(c, 9);
  bad.rgbd[0] = std::nanf("");
  EXPECT_EQ(RunSlowAndPublish(slow, bad.rgbd.data(), bad.instruction.data(), bad.proprio.data(), 0.5, latest),
            RunStatus::kNonFiniteInput);
  EXPECT_EQ(latest.Latest().sequence, 1u);
}

TEST(TwoRateRunner, SlowBranchStalledThreeSecondsZeroesGThenPauses) {
  test_support::TempDir dir("policy-runner");
  auto model = SmallModel(dir);
  const ModelConfig& c = model->config();
  TwoRateOptions options;
  options.slow_rate_hz = 5.0;
  options.fast_rate_hz = 20.0;
  options.watchdog = {0.6, 1.5};
  const auto in = test::MakeInputs(c, 8);
  SteadyClock clock;
  const double start = clock.NowSeconds();
  std::atomic<int> slow_calls{0};
  struct Tick {
    double t, age;
    bool stale, paused;
    uint64_t seq;
    float g;
  };
  std::vector<Tick> ticks;
  ticks.reserve(1000);
  std::mutex mu;
  TwoRateRunner runner(
      model, options, &clock,
      [&](double now, SlowInputs* inputs) {
        const int call = slow_calls.fetch_add(1);
        if (call == 3) std::this_thread::sleep_for(std::chrono::seconds(3));  // the stall
        inputs->rgbd = in.rgbd;
        inputs->instruction = in.instruction;
        inputs->proprio = in.proprio;
        inputs->observation_time_s = call == 3 ? now : clock.NowSeconds();
        return true;
      },
      [&](double, float* proprio) { std::copy(in.proprio.begin(), in.proprio.end(), proprio); },
      [&](double now, const FastDecision& d) {
        std::lock_guard<std::mutex> lock(mu);
        ticks.push_back({now - start, d.feature_age_s, d.stale, d.paused, d.feature_sequence, d.g_used});
      });
  runner.Start();
  std::this_thread::sleep_for(std::chrono::milliseconds(4500));
  runner.Stop();
  std::lock_guard<std::mutex> lock(mu);
  ASSERT_GT(ticks.size(), 20u);
  int stale_ticks = 0, paused_ticks = 0, fresh_after = 0;
  bool seen_pause = false;
  for (const Tick& t : ticks) {
    if (t.seq == 0) continue;
    // Every tick applies the bounds to the age it saw: the first tick past
    // the stale bound has g = 0, the first past the pause bound pauses.
    EXPECT_EQ(t.stale, t.age > 0.6) << t.t;
    EXPECT_EQ(t.paused, t.age > 1.5) << t.t;
    if (t.stale) {
      EXPECT_EQ(t.g, 0.0f);
    }
    stale_ticks += t.stale && !t.paused;
    paused_ticks += t.paused;
    seen_pause = seen_pause || t.paused;
    fresh_after += seen_pause && !t.stale;
  }
  // The fast thread kept its rate while the slow one was stuck for 3 s:
  // ~0.9 s of stale-but-running ticks, ~1.5 s of pause, then recovery.
  EXPECT_GE(stale_ticks, 6);
  EXPECT_GE(paused_ticks, 10);
  EXPECT_GT(fresh_after, 0);
  EXPECT_GE(runner.slow_runs(), 4);
}

TEST(TwoRateRunner, InputsOfTheWrongSizeAreSkippedAndTheFastBranchPauses) {
  test_support::TempDir dir("policy-runner-size");
  auto model = SmallModel(dir);
  TwoRateOptions options;
  options.slow_rate_hz = 20.0;
  options.fast_rate_hz = 20.0;
  SteadyClock clock;
  std::atomic<int> ticks{0}, paused{0};
  TwoRateRunner runner(
      model, options, &clock,
      [&](double now, SlowInputs* inputs) {
        inputs->rgbd.assign(10, 0.5f);  // not 4 x H x W
        inputs->observation_time_s = now;
        return true;
      },
      [&](double, float* proprio) { std::fill(proprio, proprio + kProprioSize, 0.0f); },
      [&](double, const FastDecision& d) {
        ++ticks;
        paused += d.paused ? 1 : 0;
      });
  runner.Start();
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  runner.Stop();
  EXPECT_EQ(runner.slow_runs(), 0);
  EXPECT_GT(ticks.load(), 0);
  EXPECT_EQ(paused.load(), ticks.load());
}

}  // namespace
}  // namespace seereach::policy
