// The policy graph (docs/trainer.md "Model"), its parameter and MAC counts,
// and weights/checkpoint I/O with shape checks.

#include "trainer/policy_model.h"

#include <cmath>
#include <set>

#include <fmt/format.h>
#include <torch/nn/functional/activation.h>
#include <torch/serialize/input-archive.h>
#include <torch/serialize/output-archive.h>
#include <torch/utils.h>

#include "core/atomic_file.h"
#include "core/error.h"

namespace fs = std::filesystem;

namespace seereach::trainer {
namespace {

torch::nn::Conv2d Conv(int in, int out) {
  return torch::nn::Conv2d(torch::nn::Conv2dOptions(in, out, 3).stride(2).padding(1).bias(true));
}

torch::Tensor FloatVector(const std::vector<float>& values) {
  return torch::tensor(values, torch::dtype(torch::kFloat32));
}

}  // namespace

EncoderImpl::EncoderImpl(const ModelConfig& config) {
  const int c = config.Channels();
  const int d = config.Dim();
  conv0 = register_module("conv0", Conv(4, c));
  conv1 = register_module("conv1", Conv(c, 2 * c));
  conv2 = register_module("conv2", Conv(2 * c, 4 * c));
  conv3 = register_module("conv3", Conv(4 * c, 4 * c));
  token_proj = register_module("token_proj", torch::nn::Linear(4 * c, d));
  global_proj = register_module("global_proj", torch::nn::Linear(d, d));
  instr_embed = register_module("instr_embed", torch::nn::Embedding(config.vocab_size, d));
  proprio_fc1 = register_module("proprio_fc1", torch::nn::Linear(config.proprio_size, d));
  proprio_fc2 = register_module("proprio_fc2", torch::nn::Linear(d, d));
  fuse = register_module("fuse", torch::nn::Linear(3 * d, d));
}

EncoderImpl::Output EncoderImpl::forward(const torch::Tensor& rgbd, const torch::Tensor& instruction,
                                         const torch::Tensor& proprio_normalised) {
  torch::Tensor x = torch::relu(conv0(rgbd));
  x = torch::relu(conv1(x));
  x = torch::relu(conv2(x));
  x = torch::relu(conv3(x));
  // N x 4c x h x w -> N x T x 4c, tokens row-major over (y, x).
  x = x.flatten(2).transpose(1, 2);
  Output out;
  out.tokens = token_proj(x);
  const torch::Tensor glob = torch::relu(global_proj(out.tokens.mean(1)));
  const torch::Tensor ids = instruction.to(torch::kInt64);
  const torch::Tensor mask = ids.ne(0).to(torch::kFloat32).unsqueeze(2);  // N x 16 x 1
  const torch::Tensor count = mask.sum(1).clamp_min(1.0f);                // all-pad -> zeros
  const torch::Tensor instr = (instr_embed(ids) * mask).sum(1) / count;
  const torch::Tensor ps = torch::relu(proprio_fc2(torch::relu(proprio_fc1(proprio_normalised))));
  out.z = torch::relu(fuse(torch::cat({glob, instr, ps}, 1)));
  return out;
}

HeadImpl::HeadImpl(int dim, int outputs) {
  fc1 = register_module("fc1", torch::nn::Linear(dim, dim));
  fc2 = register_module("fc2", torch::nn::Linear(dim, outputs));
}

torch::Tensor HeadImpl::forward(const torch::Tensor& z) { return fc2(torch::relu(fc1(z))); }

FastProprioImpl::FastProprioImpl(int dim) {
  proprio_fc1 = register_module("proprio_fc1", torch::nn::Linear(kProprioSize, dim));
  proprio_fc2 = register_module("proprio_fc2", torch::nn::Linear(dim, dim));
}

torch::Tensor FastProprioImpl::forward(const torch::Tensor& proprio_normalised) {
  return torch::relu(proprio_fc2(torch::relu(proprio_fc1(proprio_normalised))));
}

StreamImpl::StreamImpl(int dim, int action_chunk, int num_options) {
  q = register_module("q", torch::nn::Linear(dim, dim));
  k = register_module("k", torch::nn::Linear(dim, dim));
  v = register_module("v", torch::nn::Linear(dim, dim));
  fc1 = register_module("fc1", torch::nn::Linear(2 * dim, dim));
  cmd = register_module("cmd", torch::nn::Linear(dim, 3 * action_chunk));
  opt = register_module("opt", torch::nn::Linear(dim, num_options));
}

StreamImpl::Output StreamImpl::forward(const torch::Tensor& tokens, const torch::Tensor& q0) {
  const double scale = 1.0 / std::sqrt(static_cast<double>(q0.size(1)));
  const torch::Tensor query = q(q0);                                                     // N x D
  const torch::Tensor keys = k(tokens);                                                  // N x T x D
  const torch::Tensor values = v(tokens);                                                // N x T x D
  const torch::Tensor scores = torch::bmm(keys, query.unsqueeze(2)).squeeze(2) * scale;  // N x T
  const torch::Tensor a = torch::softmax(scores, 1);
  const torch::Tensor ctx = torch::bmm(a.unsqueeze(1), values).squeeze(1);  // N x D
  const torch::Tensor h = torch::relu(fc1(torch::cat({ctx, q0}, 1)));
  return Output{cmd(h), opt(h)};
}

GateImpl::GateImpl(int num_options, bool learned) {
  if (learned) {
    w = register_parameter("w", torch::zeros({num_options}));
  } else {
    w = register_buffer("w", torch::zeros({num_options}));
  }
}

PolicyModelImpl::PolicyModelImpl(const ModelConfig& config) : config_(config) {
  std::string error;
  if (!config.IsValid(&error)) throw UsageError("model config: " + error);
  const int d = config.Dim();
  enc = register_module("enc", Encoder(config));
  intent = register_module("intent", torch::nn::Linear(d, config.num_options));
  switch (config.variant) {
    case Variant::kFull:
    case Variant::kNoGate: sign = register_module("sign", Head(d, 3)); break;
    case Variant::kRegression: sign = register_module("sign", Head(d, 1)); break;
    case Variant::kPresence: presence = register_module("presence", Head(d, 1)); break;
    case Variant::kNoSignHead: break;
  }
  fast = register_module("fast", FastProprio(d));
  base = register_module("base", Stream(d, config.action_chunk, config.num_options));
  arm = register_module("arm", Stream(d, config.action_chunk, config.num_options));
  gate = register_module("gate", Gate(config.num_options, config.HasGate()));
  proprio_mean_ = FloatVector(config.proprio_mean);
  proprio_std_ = FloatVector(config.proprio_std);
  command_scale_ = FloatVector(config.command_scale);
}

torch::Tensor PolicyModelImpl::NormaliseProprio(const torch::Tensor& proprio) const {
  return (proprio - proprio_mean_) / proprio_std_;
}

SlowOutputs PolicyModelImpl::SlowPart(const torch::Tensor& rgbd, const torch::Tensor& instruction,
                                      const torch::Tensor& proprio) {
  const EncoderImpl::Output e = enc(rgbd, instruction, NormaliseProprio(proprio));
  SlowOutputs out;
  out.tokens = e.tokens;
  out.z = e.z;
  out.intent_logits = intent(e.z);
  const int64_t n = rgbd.size(0);
  switch (config_.variant) {
    case Variant::kFull:
    case Variant::kNoGate: {
      out.sign_logits = sign(e.z);
      out.sign_probs = torch::softmax(out.sign_logits, 1);
      out.g = out.sign_probs.select(1, 0) - out.sign_probs.select(1, 1);
      break;
    }
    case Variant::kRegression: {
      out.sign_logits = sign(e.z);
      out.g = torch::tanh(out.sign_logits.squeeze(1));
      out.sign_probs = torch::stack({out.g.clamp_min(0.0), (-out.g).clamp_min(0.0), 1.0 - out.g.abs()}, 1);
      break;
    }
    case Variant::kPresence:
      out.sign_logits = presence(e.z);
      out.g = torch::zeros({n});
      break;
    case Variant::kNoSignHead: out.g = torch::zeros({n}); break;
  }
  return out;
}

FastOutputs PolicyModelImpl::FastPart(const torch::Tensor& tokens, const torch::Tensor& z,
                                      const torch::Tensor& intent_logits, const torch::Tensor& g,
                                      const torch::Tensor& proprio) {
  const torch::Tensor q0 = z + fast(NormaliseProprio(proprio));
  const StreamImpl::Output b = base(tokens, q0);
  const StreamImpl::Output a = arm(tokens, q0);
  FastOutputs out;
  out.f_action = intent_logits + b.option_logits + a.option_logits;
  out.option_logits = out.f_action + g.unsqueeze(1) * gate->w.unsqueeze(0);
  const int64_t n = z.size(0);
  const int64_t k = config_.action_chunk;
  // [k*3 + c] per stream -> [k*6 + c] with base channels first.
  out.commands_normalised =
      torch::cat({b.commands_normalised.view({n, k, 3}), a.commands_normalised.view({n, k, 3})}, 2).view({n, 6 * k});
  out.commands = (out.commands_normalised.view({n, k, 6}) * command_scale_).view({n, 6 * k});
  return out;
}

PolicyModel MakePolicyModel(const ModelConfig& config) { return PolicyModel(config); }

ParameterCounts CountParameters(PolicyModelImpl& model) {
  ParameterCounts counts;
  for (const auto& item : model.named_parameters(true)) {
    const std::string& name = item.key();
    const bool fast_part = name.rfind("fast.", 0) == 0 || name.rfind("base.", 0) == 0 || name.rfind("arm.", 0) == 0 ||
                           name.rfind("gate.", 0) == 0;
    (fast_part ? counts.fast : counts.slow) += item.value().numel();
  }
  return counts;
}

MacCounts CountMacs(const ModelConfig& config) {
  const int64_t c = config.Channels();
  const int64_t d = config.Dim();
  const int64_t t = config.Tokens();
  const int64_t k = config.action_chunk;
  const int64_t channels[5] = {4, c, 2 * c, 4 * c, 4 * c};
  MacCounts m;
  int64_t h = config.image_height;
  int64_t w = config.image_width;
  for (int i = 0; i < 4; ++i) {
    h = (h + 1) / 2;
    w = (w + 1) / 2;
    m.slow += h * w * channels[i + 1] * channels[i] * 9;
  }
  m.slow += t * 4 * c * d + d * d + kProprioSize * d + d * d + 3 * d * d + d * kNumOptions;
  if (config.HasSignHead()) m.slow += d * d + d * 3;
  if (config.variant == Variant::kRegression || config.variant == Variant::kPresence) m.slow += d * d + d;
  m.fast += kProprioSize * d + d * d;
  const int64_t stream = d * d + 2 * t * d * d + 2 * t * d + 2 * d * d + d * 3 * k + d * kNumOptions;
  m.fast += 2 * stream;
  return m;
}

void SavePolicyWeights(PolicyModelImpl& model, const fs::path& file) {
  torch::serialize::OutputArchive archive;
  model.save(archive);
  const fs::path tmp = file.parent_path() / ("." + file.filename().string() + ".tmp");
  archive.save_to(tmp.string());
  fs::rename(tmp, file);
}

namespace {

void LoadModuleChecked(torch::nn::Module& module, torch::serialize::InputArchive& archive, const std::string& prefix,
                       const std::string& file) {
  auto fail = [&](const std::string& field, const std::string& message) {
    throw InputError(Issue{file, "weights", field, message});
  };
  std::set<std::string> expected;
  torch::NoGradGuard no_grad;
  auto read = [&](const std::string& name, torch::Tensor& target, bool is_buffer) {
    expected.insert(name);
    torch::Tensor stored;
    if (!archive.try_read(name, stored, is_buffer)) fail(prefix + name, "missing from the file");
    if (stored.sizes() != target.sizes() || stored.scalar_type() != target.scalar_type()) {
      fail(prefix + name, fmt::format("shape {} in the file, the model has {}", fmt::join(stored.sizes(), "x"),
                                      fmt::join(target.sizes(), "x")));
    }
    target.copy_(stored);
  };
  for (auto& item : module.named_parameters(false)) read(item.key(), item.value(), false);
  for (auto& item : module.named_buffers(false)) read(item.key(), item.value(), true);
  for (const auto& child : module.named_children()) {
    expected.insert(child.key());
    torch::serialize::InputArchive child_archive;
    if (!archive.try_read(child.key(), child_archive)) fail(prefix + child.key(), "module missing from the file");
    LoadModuleChecked(*child.value(), child_archive, prefix + child.key() + ".", file);
  }
  for (const std::string& key : archive.keys()) {
    if (key != "training" && !expected.count(key)) fail(prefix + key, "in the file but not in this model");
  }
}

}  // namespace

void LoadPolicyWeights(PolicyModelImpl& model, const fs::path& file) {
  if (!fs::is_regular_file(file)) throw InputError(Issue{file.string(), "weights", "", "no such file"});
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(file.string());
  } catch (const c10::Error& e) {
    throw InputError(
        Issue{file.string(), "weights", "", std::string("not a torch archive: ") + e.what_without_backtrace()});
  }
  LoadModuleChecked(model, archive, "", file.string());
}

fs::path ResolveModelDir(const fs::path& dir) {
  if (fs::is_regular_file(dir / "config.json")) return dir;
  if (fs::is_regular_file(dir / "model" / "config.json")) return dir / "model";
  const fs::path last = dir / "checkpoints" / "last";
  if (fs::exists(last)) {
    std::string step = fs::is_symlink(last) ? fs::read_symlink(last).filename().string() : ReadFileBytes(last);
    while (!step.empty() && (step.back() == '\n' || step.back() == ' ')) step.pop_back();
    const fs::path model = dir / "checkpoints" / step / "model";
    if (fs::is_regular_file(model / "config.json")) return model;
    throw InputError(Issue{last.string(), "checkpoint", "", "names '" + step + "', which has no model/config.json"});
  }
  throw InputError(Issue{dir.string(), "checkpoint", "",
                         "not a policy checkpoint (no config.json, model/config.json or checkpoints/last)"});
}

LoadedPolicy LoadPolicyCheckpoint(const fs::path& dir) {
  const fs::path model_dir = ResolveModelDir(dir);
  LoadedPolicy loaded;
  loaded.config = ReadModelConfig(model_dir / "config.json");
  loaded.model = MakePolicyModel(loaded.config);
  LoadPolicyWeights(*loaded.model, model_dir / "weights.pt");
  loaded.model->eval();
  return loaded;
}

}  // namespace seereach::trainer
