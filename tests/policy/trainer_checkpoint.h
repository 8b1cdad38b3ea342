#pragma once
// A trainer checkpoint with random libtorch weights, written exactly as the
// trainer writes one (model/config.json + weights.pt), for the export tests.

#include <filesystem>

#include <torch/torch.h>

#include "policy/model_config.h"
#include "trainer/policy_model.h"

namespace seereach::policy::test {

inline trainer::ModelConfig TrainerConfig(trainer::Variant variant, double width) {
  trainer::ModelConfig c;
  c.variant = variant;
  c.width = width;
  c.image_height = 48;
  c.image_width = 64;
  c.vocab_size = 24;
  c.action_chunk = 5;
  for (int i = 0; i < kProprioSize; ++i) {
    c.proprio_mean[i] = 0.2f * static_cast<float>(i) - 1.0f;
    c.proprio_std[i] = 0.3f + 0.07f * static_cast<float>(i);
  }
  c.command_scale = {0.1f, 0.1f, 0.2f, 0.05f, 0.3f, 0.3f};
  c.dataset_hash = "parity";
  return c;
}

// RUN/checkpoints/000010 with the module's fresh weights (seeded) and a
// non-zero gate, so the g path is exercised.
inline std::filesystem::path WriteCheckpoint(const std::filesystem::path& run, const trainer::ModelConfig& config,
                                             uint64_t seed) {
  torch::manual_seed(seed);
  trainer::PolicyModel model = trainer::MakePolicyModel(config);
  {
    torch::NoGradGuard no_grad;
    model->gate->w.copy_(torch::randn({kNumOptions}));
  }
  const std::filesystem::path dir = run / "checkpoints" / "000010" / "model";
  std::filesystem::create_directories(dir);
  trainer::WriteModelConfig(dir / "config.json", config);
  trainer::SavePolicyWeights(*model, dir / "weights.pt");
  return run / "checkpoints" / "000010";
}

}  // namespace seereach::policy::test
