#pragma once
// The training loss L = L_action + lambda_sign L_sign + lambda_gate L_gate
// and its terms (docs/trainer.md "Loss").

#include <torch/types.h>

#include "trainer/model_config.h"

namespace seereach::trainer {

struct LossWeights {
  double lambda_sign = 1.0;
  double lambda_gate = 0.5;
  double lambda_cmd = 1.0;
  // Per sign class (helps, hurts, ambiguous) weights of L_sign; undefined =
  // every class 1 (SignClassWeights).
  torch::Tensor sign_class_weights;
};

// Mean over the batch of -sum_j target_j log softmax(logits)_j.
torch::Tensor SoftTargetCrossEntropy(const torch::Tensor& logits, const torch::Tensor& target);
// The same with class j's term weighted by class_weights[j]:
// mean over the batch of -sum_j w_j target_j log softmax(logits)_j.
torch::Tensor WeightedSoftTargetCrossEntropy(const torch::Tensor& logits, const torch::Tensor& target,
                                             const torch::Tensor& class_weights);
// Class weights w_j = f_j^-alpha / sum_k f_k^(1-alpha) from the shares f_j of
// the hard labels (argmax of the target, N x 3) of the train split, so the
// expected weight of a sample is 1; alpha = 0 gives all ones, alpha = 1
// inverse-frequency (balanced) weights. A class without samples gets the
// share of one sample.
torch::Tensor SignClassWeights(const torch::Tensor& targets, double alpha);
// Mean of (prediction - target)^2 over the elements where mask (per chunk
// tick, N x K) is 1; prediction/target N x 6K in the [k*6 + c] layout.
torch::Tensor MaskedCommandMse(const torch::Tensor& prediction, const torch::Tensor& target, const torch::Tensor& mask);

struct LossTerms {
  torch::Tensor total;
  torch::Tensor option_ce;
  torch::Tensor command_mse;
  torch::Tensor sign;  // L_sign, 0 for no-sign-head
  torch::Tensor gate;  // L_gate, 0 unless full
};

struct LossInputs {
  torch::Tensor option_logits;        // N x 8
  torch::Tensor commands_normalised;  // N x 6K
  torch::Tensor sign_logits;          // per variant (policy_model.h SlowOutputs)
  torch::Tensor g;                    // N
  torch::Tensor option;               // N int64
  torch::Tensor actions_normalised;   // N x 6K, actions / command_scale
  torch::Tensor action_mask;          // N x K float
  torch::Tensor sign_target;          // N x 3
  torch::Tensor gate_target;          // N
  torch::Tensor visible_fraction;     // N
};

LossTerms ComputeLoss(Variant variant, const LossWeights& weights, const LossInputs& in);

}  // namespace seereach::trainer
