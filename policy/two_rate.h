#pragma once
// Two-rate execution (docs/policy.md "Two-rate execution"): the slow branch
// publishes its features through a lock-free latest-value handoff, the fast
// branch reads the newest at every control tick, and a watchdog degrades
// safely when the features age: older than `stale_after_s` the sign is
// treated as ambiguous (g = 0, flagged), older than `pause_after_s` the
// output is the safe option (pause, zero commands).

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "policy/runtime.h"

namespace seereach::policy {

inline constexpr int kPauseOption = 5;  // the harvest simulator's "pause"

// Time source of the executor, injectable so tests need not wait on the wall clock.
class Clock {
 public:
  virtual ~Clock() = default;
  virtual double NowSeconds() const = 0;
  // Blocks until NowSeconds() >= t_s or `stop` is set.
  virtual void SleepUntil(double t_s, const std::atomic<bool>& stop) const = 0;
};

class SteadyClock final : public Clock {
 public:
  double NowSeconds() const override;
  void SleepUntil(double t_s, const std::atomic<bool>& stop) const override;
};

// A clock that moves only when told to (tests).
class ManualClock final : public Clock {
 public:
  double NowSeconds() const override { return static_cast<double>(now_ns_.load()) * 1e-9; }
  void Set(double t_s) { now_ns_.store(static_cast<int64_t>(t_s * 1e9 + 0.5)); }
  void Advance(double dt_s) { now_ns_.fetch_add(static_cast<int64_t>(dt_s * 1e9 + 0.5)); }
  void SleepUntil(double t_s, const std::atomic<bool>& stop) const override;

 private:
  std::atomic<int64_t> now_ns_{0};
};

// What the slow branch hands over.
struct FeaturePacket {
  std::vector<float> tokens;  // T x D
  std::vector<float> z;       // D
  std::array<float, kNumOptions> intent_logits{};
  std::array<float, 3> sign_probabilities{};
  float g = 0.0f;
  double observation_time_s = 0.0;  // when the image was taken
  uint64_t sequence = 0;            // 1, 2, ... per publish; 0 = nothing yet
};

// Single-writer, single-reader latest-value handoff without locks: three
// preallocated slots; the writer fills its back slot and swaps it with the
// middle one (atomic exchange), the reader swaps its front slot with the
// middle one when a newer packet is there. Neither side ever waits, the
// reader always sees a whole packet, and nothing allocates after
// construction.
class LatestFeatures {
 public:
  LatestFeatures(int tokens_times_dim, int dim);
  // Writer side: the slot to fill, then Publish() it.
  FeaturePacket& back() { return slots_[back_]; }
  void Publish();
  // Reader side: the newest packet published (sequence 0 if none yet). The
  // reference stays valid and unchanged until the next Latest() call.
  const FeaturePacket& Latest();

 private:
  static constexpr uint32_t kFresh = 4;  // flag bit in middle_: unread packet
  std::array<FeaturePacket, 3> slots_;
  std::atomic<uint32_t> middle_{1};
  uint32_t back_ = 0;   // writer-owned
  uint32_t front_ = 2;  // reader-owned
  uint64_t next_sequence_ = 1;
};

struct WatchdogOptions {
  double stale_after_s = 1.5;  // older features: g = 0, flagged
  double pause_after_s = 3.0;  // older features: the safe option
  bool IsValid(std::string* error) const;
};

struct FastDecision {
  std::array<float, kNumOptions> option_probabilities{};
  std::vector<float> commands;  // K x 6 (zeros when paused)
  float g_used = 0.0f;
  double feature_age_s = 0.0;
  uint64_t feature_sequence = 0;
  bool stale = false;   // g forced to 0
  bool paused = false;  // safe option output (no features, too old, or bad input)
  RunStatus status = RunStatus::kOk;
};

// The fast branch with its watchdog, one tick at a time.
class FastController {
 public:
  FastController(std::shared_ptr<const PolicyModel> model, WatchdogOptions watchdog);
  // Runs the fast branch on `features` (from LatestFeatures) at `now_s`.
  // No heap allocation.
  const FastDecision& Tick(const FeaturePacket& features, double now_s, const float* proprio);
  const FastDecision& last() const { return decision_; }

 private:
  void Pause(const FeaturePacket& features, double age_s);
  FastBranch fast_;
  WatchdogOptions watchdog_;
  FastDecision decision_;
};

// Runs the slow branch once and publishes into `out` (writer side). Returns
// the run status; nothing is published unless it is kOk.
RunStatus RunSlowAndPublish(SlowBranch& slow, const float* rgbd, const int32_t* instruction, const float* proprio,
                            double observation_time_s, LatestFeatures& out);

struct TwoRateOptions {
  double slow_rate_hz = 2.0;
  double fast_rate_hz = 10.0;
  WatchdogOptions watchdog;
  bool IsValid(std::string* error) const;
};

// The inputs of one slow tick, filled by the caller's source.
struct SlowInputs {
  std::vector<float> rgbd;           // 4 x H x W
  std::vector<int32_t> instruction;  // 16
  std::vector<float> proprio;        // 14
  double observation_time_s = 0.0;
};

// Two threads: the slow branch at slow_rate_hz, the fast branch at
// fast_rate_hz, sharing only the model's weights and the handoff.
class TwoRateRunner {
 public:
  // slow_source fills the next observation (return false to skip a tick;
  // inputs not of the model's sizes are skipped too);
  // fast_source fills the 14 proprioception values; sink receives every
  // fast decision. The callbacks run on the branch threads.
  using SlowSource = std::function<bool(double now_s, SlowInputs* inputs)>;
  using FastSource = std::function<void(double now_s, float* proprio)>;
  using Sink = std::function<void(double now_s, const FastDecision& decision)>;

  TwoRateRunner(std::shared_ptr<const PolicyModel> model, TwoRateOptions options, const Clock* clock,
                SlowSource slow_source, FastSource fast_source, Sink sink);
  ~TwoRateRunner();
  void Start();
  void Stop();
  int64_t slow_runs() const { return slow_runs_.load(); }
  int64_t fast_ticks() const { return fast_ticks_.load(); }

 private:
  void SlowLoop();
  void FastLoop();

  std::shared_ptr<const PolicyModel> model_;
  TwoRateOptions options_;
  const Clock* clock_;
  SlowSource slow_source_;
  FastSource fast_source_;
  Sink sink_;
  LatestFeatures latest_;
  SlowBranch slow_;
  FastController fast_;
  SlowInputs inputs_;
  std::atomic<bool> stop_{false};
  std::atomic<int64_t> slow_runs_{0}, fast_ticks_{0};
  std::thread slow_thread_, fast_thread_;
};

}  // namespace seereach::policy
