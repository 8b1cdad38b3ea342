// Loss terms per variant.

#include "trainer/losses.h"

#include <algorithm>

#include <torch/nn/functional/loss.h>

namespace seereach::trainer {

torch::Tensor SoftTargetCrossEntropy(const torch::Tensor& logits, const torch::Tensor& target) {
  return -(target * torch::log_softmax(logits, 1)).sum(1).mean();
}

torch::Tensor WeightedSoftTargetCrossEntropy(const torch::Tensor& logits, const torch::Tensor& target,
                                             const torch::Tensor& class_weights) {
  return -(class_weights.unsqueeze(0) * target * torch::log_softmax(logits, 1)).sum(1).mean();
}

torch::Tensor SignClassWeights(const torch::Tensor& targets, double alpha) {
  const int64_t n = targets.size(0);
  const torch::Tensor counts = torch::bincount(targets.argmax(1), {}, 3).to(torch::kFloat64);
  const torch::Tensor share = counts.clamp_min(1.0) / static_cast<double>(std::max<int64_t>(n, 1));
  const torch::Tensor w = share.pow(-alpha);
  return (w / (share * w).sum()).to(torch::kFloat32);
}

torch::Tensor MaskedCommandMse(const torch::Tensor& prediction, const torch::Tensor& target,
                               const torch::Tensor& mask) {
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
      t.sign = weights.sign_class_weights.defined()
                   ? WeightedSoftTargetCrossEntropy(in.sign_logits, in.sign_target, weights.sign_class_weights)
                   : SoftTargetCrossEntropy(in.sign_logits, in.sign_target);
      break;
    case Variant::kRegression: {
      // Weighted per sample by the class of its hard label.
      const torch::Tensor sq = (in.g - in.gate_target).square();
      t.sign = weights.sign_class_weights.defined()
                   ? (weights.sign_class_weights.index_select(0, in.sign_target.argmax(1)) * sq).mean()
                   : sq.mean();
      break;
    }
    case Variant::kPresence: {
      const torch::Tensor occluded = in.visible_fraction.lt(0.95).to(torch::kFloat32);
      t.sign = torch::nn::functional::binary_cross_entropy_with_logits(in.sign_logits.squeeze(1), occluded);
      break;
    }
    case Variant::kNoSignHead: t.sign = zero; break;
  }
  t.gate = variant == Variant::kFull ? (in.g - in.gate_target).square().mean() : zero;
  t.total =
      t.option_ce + weights.lambda_cmd * t.command_mse + weights.lambda_sign * t.sign + weights.lambda_gate * t.gate;
  return t;
}

}  // namespace seereach::trainer
