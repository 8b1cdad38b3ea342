#pragma once
// The sign-aware policy in libtorch: one module per part, the slow part
// (encoder + sign head + intent, 1-2 Hz) and the fast part (dual-stream
// decoders on the cached tokens + fresh proprioception, 10-30 Hz) as
// separate functions, because the export and the edge runtime use exactly
// that cut. Parameter names (named_parameters / named_buffers) are the
// interchange contract with the exporter; docs/trainer.md lists them.

#include <filesystem>
#include <string>

#include <torch/nn/module.h>
#include <torch/nn/modules/conv.h>
#include <torch/nn/modules/embedding.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/pimpl.h>

#include "trainer/model_config.h"

namespace seereach::trainer {

// enc.*: RGB-D backbone (four stride-2 convolutions), spatial tokens, global
// vector, instruction embedding, proprioception MLP, fusion into z.
class EncoderImpl : public torch::nn::Module {
 public:
  explicit EncoderImpl(const ModelConfig& config);
  struct Output {
    torch::Tensor tokens;  // N x T x D
    torch::Tensor z;       // N x D
  };
  // rgbd N x 4 x H x W, instruction N x 16 (int), proprio_normalised N x 14.
  Output forward(const torch::Tensor& rgbd, const torch::Tensor& instruction, const torch::Tensor& proprio_normalised);

  torch::nn::Conv2d conv0{nullptr}, conv1{nullptr}, conv2{nullptr}, conv3{nullptr};
  torch::nn::Linear token_proj{nullptr}, global_proj{nullptr};
  torch::nn::Embedding instr_embed{nullptr};
  torch::nn::Linear proprio_fc1{nullptr}, proprio_fc2{nullptr}, fuse{nullptr};
};
TORCH_MODULE(Encoder);

// sign.* (D -> D -> 3, or -> 1 for regression) and presence.* (D -> D -> 1):
// a two-layer head on z.
class HeadImpl : public torch::nn::Module {
 public:
  HeadImpl(int dim, int outputs);
  torch::Tensor forward(const torch::Tensor& z);
  torch::nn::Linear fc1{nullptr}, fc2{nullptr};
};
TORCH_MODULE(Head);

// fast.*: the fast part's own proprioception MLP.
class FastProprioImpl : public torch::nn::Module {
 public:
  explicit FastProprioImpl(int dim);
  torch::Tensor forward(const torch::Tensor& proprio_normalised);
  torch::nn::Linear proprio_fc1{nullptr}, proprio_fc2{nullptr};
};
TORCH_MODULE(FastProprio);

// base.* / arm.*: one decoder stream, single-query attention over the tokens.
class StreamImpl : public torch::nn::Module {
 public:
  StreamImpl(int dim, int action_chunk, int num_options);
  struct Output {
    torch::Tensor commands_normalised;  // N x 3K, [k*3 + c]
    torch::Tensor option_logits;        // N x 8
  };
  Output forward(const torch::Tensor& tokens, const torch::Tensor& q0);
  torch::nn::Linear q{nullptr}, k{nullptr}, v{nullptr}, fc1{nullptr}, cmd{nullptr}, opt{nullptr};
};
TORCH_MODULE(Stream);

// gate.w: the learned bias of the options on g (a parameter for full and
// regression; a zero buffer, never trained, for the other variants).
class GateImpl : public torch::nn::Module {
 public:
  GateImpl(int num_options, bool learned);
  torch::Tensor w;
};
TORCH_MODULE(Gate);

struct SlowOutputs {
  torch::Tensor tokens;         // N x T x D
  torch::Tensor z;              // N x D
  torch::Tensor intent_logits;  // N x 8
  torch::Tensor g;              // N, the gate value p_helps - p_hurts (tanh output for regression, 0 without a head)
  // N x 3 (helps, hurts, ambiguous) for full / no-gate; N x 1 pre-tanh value
  // for regression; N x 1 "target occluded" logit for presence; undefined
  // for no-sign-head.
  torch::Tensor sign_logits;
  // N x 3 reported sign probabilities (softmax, or max(g,0), max(-g,0),
  // 1-|g| for regression); undefined for no-sign-head and presence.
  torch::Tensor sign_probs;
};

struct FastOutputs {
  torch::Tensor option_logits;        // N x 8: f_action + g * w_gate
  torch::Tensor f_action;             // N x 8: intent + base.opt + arm.opt
  torch::Tensor commands_normalised;  // N x 6K, dataset layout [k*6 + c], divided by command_scale
  torch::Tensor commands;             // N x 6K, dataset layout and units
};

class PolicyModelImpl : public torch::nn::Module {
 public:
  explicit PolicyModelImpl(const ModelConfig& config);

  // proprio raw N x 14 -> (p - mean) / std.
  torch::Tensor NormaliseProprio(const torch::Tensor& proprio) const;
  SlowOutputs SlowPart(const torch::Tensor& rgbd, const torch::Tensor& instruction, const torch::Tensor& proprio);
  FastOutputs FastPart(const torch::Tensor& tokens, const torch::Tensor& z, const torch::Tensor& intent_logits,
                       const torch::Tensor& g, const torch::Tensor& proprio);

  const ModelConfig& config() const { return config_; }

  Encoder enc{nullptr};
  torch::nn::Linear intent{nullptr};
  Head sign{nullptr};      // full, no-gate, regression
  Head presence{nullptr};  // presence
  FastProprio fast{nullptr};
  Stream base{nullptr}, arm{nullptr};
  Gate gate{nullptr};

 private:
  ModelConfig config_;
  torch::Tensor proprio_mean_, proprio_std_, command_scale_;  // not registered: they live in config.json
};
TORCH_MODULE(PolicyModel);

// The model of a config, its parameters initialised from torch's global
// generator (seed it first for reproducible weights).
PolicyModel MakePolicyModel(const ModelConfig& config);

// Number of trainable parameters of the slow part (enc, intent, sign or
// presence) and of the fast part (fast, base, arm, gate).
struct ParameterCounts {
  int64_t slow = 0;
  int64_t fast = 0;
};
ParameterCounts CountParameters(PolicyModelImpl& model);
// Multiply-accumulates of one sample through each part (convolutions,
// linear layers, attention), counted from the config.
struct MacCounts {
  int64_t slow = 0;
  int64_t fast = 0;
};
MacCounts CountMacs(const ModelConfig& config);

// weights.pt: torch::save of the module (TorchScript archive).
void SavePolicyWeights(PolicyModelImpl& model, const std::filesystem::path& file);
// Loads weights.pt into `model`, checking that every parameter and buffer
// is present with the module's shape and that the file has no others.
// Throws InputError naming the file and tensor.
void LoadPolicyWeights(PolicyModelImpl& model, const std::filesystem::path& file);

struct LoadedPolicy {
  ModelConfig config;
  PolicyModel model{nullptr};
};
// dir = RUN_DIR/checkpoints/<step> or its model/ folder, or RUN_DIR itself
// (then checkpoints/last). Throws InputError when it is not a policy
// checkpoint.
LoadedPolicy LoadPolicyCheckpoint(const std::filesystem::path& dir);
// The model/ folder a checkpoint path resolves to (same rules).
std::filesystem::path ResolveModelDir(const std::filesystem::path& dir);

}  // namespace seereach::trainer
