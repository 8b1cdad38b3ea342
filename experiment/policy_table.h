#pragma once
// The policy table of the experiment runner: a policy type's name -> how
// to make one HarvestPolicy per episode. The config's `type:` keys are this
// table's keys, so a new policy kind is one entry here (docs/EXPERIMENTS.md
// "Adding a policy").

#include <functional>
#include <map>
#include <memory>
#include <string>

#include "policy/runtime.h"
#include "sim/harvest.h"

namespace seereach::experiment {

struct PolicyContext {
  std::shared_ptr<const policy::PolicyModel> model;  // the exported runtime (types that need one)
  const sim::HarvestOptions* harvest = nullptr;
  std::string name;
};

struct PolicyType {
  bool needs_model = false;  // trained, exported and measured by the runner
  std::string description;
  std::function<std::unique_ptr<sim::HarvestPolicy>(const PolicyContext&)> make;
};

const std::map<std::string, PolicyType>& PolicyTable();
// The keys, comma-separated (for error messages).
std::string PolicyTypeNames();

}  // namespace seereach::experiment
