// Loss terms per variant.

#include "trainer/losses.h"

#include <torch/nn/functional/loss.h>

namespace seereach::trainer {

torch::Tensor SoftTargetCrossEntropy(const torch::Tensor& logits, const torch::Tensor& target) {
  return -(target * torch::log_softmax(logits, 1)).sum(1).mean();
}

torch::Tensor MaskedCommandMse(const torch::Tensor& prediction, const torch::Tensor& target, const torch::Tensor& mask) {
  const int64_t n = prediction.size(0);
  const int64_t k = mask.size(1);
  const torch::Tensor m = mask.view({n, k, 1}).expand({n, k, kCommandChannels});
  const torch::Tensor sq = (prediction.view({n, k, kCommandChannels}) - target.view({n, k, kCommandChannels})).square();
  return (sq * m).sum() / m.sum().clamp_min(1.0);
}

LossTerms ComputeLoss(Variant variant, const LossWeights& weights, const LossInputs& in) {
  LossTerms t;
  t.option_ce = torch::nn::functional::cross_entropy(in.option_logits, in.option);
  t.command_mse = MaskedCommandMse(in.commands_normalised, in.actions_normalised, in.action_mask);
  const torch::Tensor zero = torch::zeros({}, in.option_logits.options());
  switch (variant) {
    case Variant::kFull:
    case Variant::kNoGate:
      t.sign = SoftTargetCrossEntropy(in.sign_logits, in.sign_target);
      break;
    case Variant::kRegression:
      t.sign = (in.g - in.gate_target).square().mean();
      break;
    case Variant::kPresence: {
      const torch::Tensor occluded = in.visible_fraction.lt(0.95).to(torch::kFloat32);
      t.sign = torch::nn::functional::binary_cross_entropy_with_logits(in.sign_logits.squeeze(1), occluded);
      break;
    }
    case Variant::kNoSignHead:
      t.sign = zero;
      break;
  }
  t.gate = variant == Variant::kFull ? (in.g - in.gate_target).square().mean() : zero;
  t.total = t.option_ce + weights.lambda_cmd * t.command_mse + weights.lambda_sign * t.sign +
            weights.lambda_gate * t.gate;
  return t;
}

}  // namespace seereach::trainer
