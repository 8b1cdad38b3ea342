#include "experiment/policy_table.h"

#include "planner/active_viewpoint.h"
#include "policy/harvest_adapter.h"

namespace seereach::experiment {
namespace {

PolicyType Reference(sim::ReferencePolicy which, std::string description) {
  return PolicyType{false, std::move(description),
                    [which](const PolicyContext& c) { return sim::MakeReferencePolicy(which, *c.harvest); }};
}

}  // namespace

const std::map<std::string, PolicyType>& PolicyTable() {
  static const std::map<std::string, PolicyType> table = {
      {"model",
       {true, "a trained policy, exported and run by the edge runtime (policy/harvest_adapter.h)",
        [](const PolicyContext& c) -> std::unique_ptr<sim::HarvestPolicy> {
          return std::make_unique<policy::RuntimeHarvestPolicy>(c.model, policy::WatchdogOptions{}, c.name);
        }}},
      {"active-viewpoint",
       {true, "the trained model plus the next-best-view planner of planner/ (ActiveVLA's role)",
        [](const PolicyContext& c) -> std::unique_ptr<sim::HarvestPolicy> {
          return planner::MakeActiveViewpointPolicy(
              std::make_unique<policy::RuntimeHarvestPolicy>(c.model, policy::WatchdogOptions{}, c.name),
              planner::ActiveViewpointOptions{}, *c.harvest);
        }}},
      {"always-approach", Reference(sim::ReferencePolicy::kAlwaysApproach, "approach to the closest reach, cut")},
      {"oracle-sign", Reference(sim::ReferencePolicy::kOracleSign, "sign-gated rule fed the true s_phys")},
      {"expert", Reference(sim::ReferencePolicy::kExpert, "ground-truth lookahead planner")},
      {"random", Reference(sim::ReferencePolicy::kRandom, "uniformly random options")},
  };
  return table;
}

std::string PolicyTypeNames() {
  std::string names;
  for (const auto& [name, type] : PolicyTable()) names += (names.empty() ? "" : ", ") + name;
  return names;
}

}  // namespace seereach::experiment
