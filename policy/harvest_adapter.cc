#include "policy/harvest_adapter.h"

#include <algorithm>

namespace seereach::policy {

static_assert(kProprioSize == sim::kProprioVectorSize, "the model reads the dataset's proprioception vector");

RuntimeHarvestPolicy::RuntimeHarvestPolicy(std::shared_ptr<const PolicyModel> model, WatchdogOptions watchdog,
                                           std::string name)
    : model_(model), name_(std::move(name)), slow_(model), fast_(model, watchdog) {
  const ModelConfig& c = model_->config();
  rgbd_.assign(4 * static_cast<size_t>(c.image_height) * c.image_width, 0.0f);
  instruction_.assign(kInstructionLength, 0);
  packet_.tokens.assign(static_cast<size_t>(c.tokens()) * c.feature_dim(), 0.0f);
  packet_.z.assign(c.feature_dim(), 0.0f);
}

sim::SlowResult RuntimeHarvestPolicy::Slow(const sim::Observation& obs) {
  const ModelConfig& c = model_->config();
  sim::SlowResult out;
  const size_t pixels = static_cast<size_t>(c.image_height) * c.image_width;
  if (obs.width != c.image_width || obs.height != c.image_height || obs.rgb.size() != 3 * pixels ||
      obs.depth_mm.size() != pixels) {
    ++rejected_;
    return out;  // not valid: the fast branch pauses
  }
  FillRgbd(obs.rgb.data(), obs.depth_mm.data(), c.image_height, c.image_width, rgbd_.data());
  for (int k = 0; k < kInstructionLength; ++k) {
    instruction_[k] = k < static_cast<int>(obs.instruction_tokens.size()) ? obs.instruction_tokens[k] : 0;
  }
  const auto proprio = sim::ProprioVector(obs.proprio);
  if (slow_.Run(rgbd_.data(), instruction_.data(), proprio.data()) != RunStatus::kOk) {
    ++rejected_;
    return out;
  }
  out.valid = true;
  out.observation_time_s = obs.time_s;
  // features = tokens (T x D), then z (D), then the intent logits (8).
  out.features.reserve(slow_.tokens().size() + slow_.z().size() + kNumOptions);
  out.features.insert(out.features.end(), slow_.tokens().begin(), slow_.tokens().end());
  out.features.insert(out.features.end(), slow_.z().begin(), slow_.z().end());
  out.features.insert(out.features.end(), slow_.intent_logits().begin(), slow_.intent_logits().end());
  out.intent = static_cast<int>(std::max_element(slow_.intent_logits().begin(), slow_.intent_logits().end()) -
                                slow_.intent_logits().begin());
  out.sign_probabilities = slow_.sign_probabilities();
  out.gate = slow_.g();
  return out;
}

sim::Action RuntimeHarvestPolicy::Fast(const sim::SlowResult& cached, const sim::Proprioception& proprio) {
  const size_t td = packet_.tokens.size(), d = packet_.z.size();
  if (cached.valid && cached.features.size() == td + d + kNumOptions) {
    std::copy(cached.features.begin(), cached.features.begin() + td, packet_.tokens.begin());
    std::copy(cached.features.begin() + td, cached.features.begin() + td + d, packet_.z.begin());
    std::copy(cached.features.begin() + td + d, cached.features.end(), packet_.intent_logits.begin());
    packet_.g = cached.gate;
    packet_.observation_time_s = cached.observation_time_s;
    packet_.sequence = 1;
  } else {
    packet_.sequence = 0;  // nothing usable: the watchdog pauses
  }
  const auto pv = sim::ProprioVector(proprio);
  const FastDecision& d_out = fast_.Tick(packet_, proprio.time_s, pv.data());
  stale_ += d_out.stale && !d_out.paused;
  paused_ += d_out.paused;
  sim::Action a;
  for (int o = 0; o < kNumOptions; ++o) a.option_probabilities[o] = d_out.option_probabilities[o];
  // The first step of the command chunk is the command for this tick.
  for (int ch = 0; ch < 3; ++ch) {
    a.base_command[ch] = d_out.commands[ch];
    a.arm_command[ch] = d_out.commands[3 + ch];
  }
  return a;
}

}  // namespace seereach::policy
