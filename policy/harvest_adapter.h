#pragma once
// The runtime as the harvest simulator's policy (sim/harvest_policy.h), so
// an exported model runs closed-loop episodes through the same two
// callbacks a robot would call: Slow() runs the slow branch on the wrist
// observation, Fast() the fast branch (with the stale watchdog) on the
// cached features and fresh proprioception. Header-only types of the
// simulator: nothing of it is linked.

#include <memory>
#include <string>
#include <vector>

#include "policy/two_rate.h"
#include "sim/harvest_policy.h"

namespace seereach::policy {

class RuntimeHarvestPolicy final : public sim::HarvestPolicy {
 public:
  RuntimeHarvestPolicy(std::shared_ptr<const PolicyModel> model, WatchdogOptions watchdog, std::string name);
  std::string Name() const override { return name_; }
  sim::SlowResult Slow(const sim::Observation& observation) override;
  sim::Action Fast(const sim::SlowResult& cached, const sim::Proprioception& proprio) override;
  // Slow calls that were not run (wrong image size, NaN, bad token) and fast
  // ticks the watchdog degraded.
  int64_t rejected_observations() const { return rejected_; }
  int64_t stale_ticks() const { return stale_; }
  int64_t paused_ticks() const { return paused_; }

 private:
  std::shared_ptr<const PolicyModel> model_;
  std::string name_;
  SlowBranch slow_;
  FastController fast_;
  std::vector<float> rgbd_;
  std::vector<int32_t> instruction_;
  FeaturePacket packet_;
  int64_t rejected_ = 0, stale_ = 0, paused_ = 0;
};

}  // namespace seereach::policy
