#pragma once
// Test support for the policy runtime: a model with random weights for a
// given config, and a straightforward reference implementation of the model
// contract (naive loops in double precision, the attention computed exactly
// as the contract writes it: k and v projections of every token), which the
// runtime is checked against.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "policy/model_file.h"

namespace seereach::policy::test {

inline ModelConfig SmallConfig(Variant variant = Variant::kFull, double width = 0.5, int h = 32, int w = 48) {
  ModelConfig c;
  c.variant = variant;
  c.width = width;
  c.image_height = h;
  c.image_width = w;
  c.vocab_size = 23;
  c.action_chunk = 4;
  for (int i = 0; i < kProprioSize; ++i) {
    c.proprio_mean[i] = 0.1f * static_cast<float>(i) - 0.5f;
    c.proprio_std[i] = 0.5f + 0.1f * static_cast<float>(i);
  }
  for (int i = 0; i < kCommandSize; ++i) c.command_scale[i] = 0.2f + 0.05f * static_cast<float>(i);
  c.dataset_hash = "test-hash";
  return c;
}

// Uniform weights scaled by 1/sqrt(fan_in) (as a fresh libtorch module), so
// activations stay of order one through the graph.
inline std::vector<TensorToWrite> RandomTensors(const ModelConfig& config, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<TensorToWrite> out;
  for (const TensorSpec& spec : ContractTensors(config)) {
    TensorToWrite t;
    t.name = spec.name;
    t.shape = spec.shape;
    int64_t n = 1;
    for (int64_t d : spec.shape) n *= d;
    const double fan_in = spec.shape.size() >= 2 ? static_cast<double>(n / spec.shape[0]) : 4.0;
    const double bound = spec.name == "enc.instr_embed.weight" ? 1.0 : 1.0 / std::sqrt(fan_in);
    std::uniform_real_distribution<double> u(-bound, bound);
    t.values.resize(n);
    for (auto& v : t.values) v = static_cast<float>(u(rng));
    if (spec.name == "gate.w" && (config.variant == Variant::kNoGate || config.variant == Variant::kNoSignHead ||
                                  config.variant == Variant::kPresence)) {
      std::fill(t.values.begin(), t.values.end(), 0.0f);
    }
    out.push_back(std::move(t));
  }
  return out;
}

struct Reference {
  std::vector<double> tokens, z, intent, sign_logits;
  double g = 0;
  std::vector<double> option_logits, commands;
};

class ReferenceModel {
 public:
  ReferenceModel(const ModelConfig& config, const std::vector<TensorToWrite>& tensors) : c_(config) {
    for (const auto& t : tensors) w_[t.name] = t.values;
  }
  // The int8 model as simulated quantization: `tensors` hold the dequantized
  // weights (scale * q), and each layer's input is rounded to its grid
  // (input_scales[layer] * round(x / scale), clamped to +-127) before the
  // layer, as the runtime's int8 kernels do: k's input is not rounded (the
  // runtime applies k to q), and v is applied to the attention-weighted
  // mean of the tokens (docs/policy.md "Runtime").
  ReferenceModel(const ModelConfig& config, const std::vector<TensorToWrite>& tensors,
                 std::map<std::string, double> input_scales)
      : ReferenceModel(config, tensors) {
    input_scale_ = std::move(input_scales);
  }

  std::vector<double> Rounded(const std::string& layer, std::vector<double> x) const {
    auto it = input_scale_.find(layer);
    if (it == input_scale_.end()) return x;
    for (auto& v : x) {
      const double q =
          std::clamp(static_cast<double>(static_cast<float>(v) * static_cast<float>(1.0 / it->second)), -127.0, 127.0);
      v = it->second * (q >= 0 ? std::floor(q + 0.5) : std::ceil(q - 0.5));
    }
    return x;
  }

  std::vector<double> Linear(const std::string& name, const std::vector<double>& input, bool round = true) const {
    const std::vector<double> x = round ? Rounded(name, input) : input;
    const auto& w = w_.at(name + ".weight");
    const auto& b = w_.at(name + ".bias");
    const size_t out = b.size(), in = x.size();
    std::vector<double> y(out);
    for (size_t o = 0; o < out; ++o) {
      double s = b[o];
      for (size_t i = 0; i < in; ++i) s += double(w[o * in + i]) * x[i];
      y[o] = s;
    }
    return y;
  }
  static std::vector<double> Relu(std::vector<double> x) {
    for (auto& v : x) v = std::max(v, 0.0);
    return x;
  }
  static std::vector<double> Softmax(const std::vector<double>& x) {
    double m = x[0];
    for (double v : x) m = std::max(m, v);
    std::vector<double> p(x.size());
    double s = 0;
    for (size_t i = 0; i < x.size(); ++i) s += (p[i] = std::exp(x[i] - m));
    for (auto& v : p) v /= s;
    return p;
  }
  std::vector<double> Normalized(const float* proprio) const {
    std::vector<double> pn(kProprioSize);
    for (int i = 0; i < kProprioSize; ++i) pn[i] = (double(proprio[i]) - c_.proprio_mean[i]) / c_.proprio_std[i];
    return pn;
  }

  void Slow(const float* rgbd, const int32_t* instruction, const float* proprio, Reference* r) const {
    int h = c_.image_height, w = c_.image_width, cin = 4;
    std::vector<double> x(rgbd, rgbd + 4 * h * w);
    for (int l = 0; l < 4; ++l) {
      const std::string name = "enc.conv" + std::to_string(l);
      x = Rounded(name, std::move(x));
      const auto& wt = w_.at(name + ".weight");
      const auto& b = w_.at(name + ".bias");
      const int cout = static_cast<int>(b.size()), ho = h / 2, wo = w / 2;
      std::vector<double> y(static_cast<size_t>(cout) * ho * wo);
      for (int co = 0; co < cout; ++co)
        for (int oy = 0; oy < ho; ++oy)
          for (int ox = 0; ox < wo; ++ox) {
            double s = b[co];
            for (int ci = 0; ci < cin; ++ci)
              for (int ky = 0; ky < 3; ++ky)
                for (int kx = 0; kx < 3; ++kx) {
                  const int iy = oy * 2 - 1 + ky, ix = ox * 2 - 1 + kx;
                  if (iy < 0 || iy >= h || ix < 0 || ix >= w) continue;
                  s += double(wt[((co * cin + ci) * 3 + ky) * 3 + kx]) * x[(ci * h + iy) * w + ix];
                }
            y[(co * ho + oy) * wo + ox] = std::max(s, 0.0);
          }
      x = std::move(y);
      h = ho;
      w = wo;
      cin = cout;
    }
    const int t = h * w, d = c_.feature_dim();
    r->tokens.assign(static_cast<size_t>(t) * d, 0);
    std::vector<double> mean(d, 0);
    for (int ti = 0; ti < t; ++ti) {
      std::vector<double> feat(cin);
      for (int ch = 0; ch < cin; ++ch) feat[ch] = x[ch * t + ti];
      const auto tok = Linear("enc.token_proj", feat);
      for (int j = 0; j < d; ++j) {
        r->tokens[ti * d + j] = tok[j];
        mean[j] += tok[j] / t;
      }
    }
    const auto glob = Relu(Linear("enc.global_proj", mean));
    std::vector<double> instr(d, 0);
    int count = 0;
    for (int i = 0; i < kInstructionLength; ++i) {
      if (instruction[i] == 0) continue;
      for (int j = 0; j < d; ++j) instr[j] += w_.at("enc.instr_embed.weight")[instruction[i] * d + j];
      ++count;
    }
    for (auto& v : instr) v = count ? v / count : 0.0;
    const auto ps = Relu(Linear("enc.proprio_fc2", Relu(Linear("enc.proprio_fc1", Normalized(proprio)))));
    std::vector<double> cat = glob;
    cat.insert(cat.end(), instr.begin(), instr.end());
    cat.insert(cat.end(), ps.begin(), ps.end());
    r->z = Relu(Linear("enc.fuse", cat));
    r->intent = Linear("intent", r->z);
    r->g = 0;
    r->sign_logits.clear();
    if (c_.variant == Variant::kFull || c_.variant == Variant::kNoGate) {
      r->sign_logits = Linear("sign.fc2", Relu(Linear("sign.fc1", r->z)));
      const auto p = Softmax(r->sign_logits);
      r->g = p[0] - p[1];
    } else if (c_.variant == Variant::kRegression) {
      r->sign_logits = Linear("sign.fc2", Relu(Linear("sign.fc1", r->z)));
      r->g = std::tanh(r->sign_logits[0]);
    } else if (c_.variant == Variant::kPresence) {
      r->sign_logits = Linear("presence.fc2", Relu(Linear("presence.fc1", r->z)));
    }
  }

  void Fast(const float* proprio, double g, Reference* r) const {
    const int d = c_.feature_dim(), t = c_.tokens(), k = c_.action_chunk;
    const auto pf = Relu(Linear("fast.proprio_fc2", Relu(Linear("fast.proprio_fc1", Normalized(proprio)))));
    std::vector<double> q0(d);
    for (int j = 0; j < d; ++j) q0[j] = r->z[j] + pf[j];
    std::vector<double> opt_sum(kNumOptions, 0), cmd[2];
    int si = 0;
    for (const char* s : {"base", "arm"}) {
      const std::string p = s;
      const auto q = Linear(p + ".q", q0);
      std::vector<double> scores(t);
      std::vector<std::vector<double>> v(t);
      const bool simulated = !input_scale_.empty();
      for (int ti = 0; ti < t; ++ti) {
        std::vector<double> tok(r->tokens.begin() + ti * d, r->tokens.begin() + (ti + 1) * d);
        const auto kk = Linear(p + ".k", tok, /*round=*/false);
        v[ti] = simulated ? tok : Linear(p + ".v", tok);
        double dot = 0;
        for (int j = 0; j < d; ++j) dot += kk[j] * q[j];
        scores[ti] = dot / std::sqrt(double(d));
      }
      const auto a = Softmax(scores);
      std::vector<double> cat(2 * d, 0);
      for (int ti = 0; ti < t; ++ti)
        for (int j = 0; j < d; ++j) cat[j] += a[ti] * v[ti][j];
      if (simulated) {
        const auto ctx = Linear(p + ".v", std::vector<double>(cat.begin(), cat.begin() + d));
        std::copy(ctx.begin(), ctx.end(), cat.begin());
      }
      for (int j = 0; j < d; ++j) cat[d + j] = q0[j];
      const auto h = Relu(Linear(p + ".fc1", cat));
      cmd[si++] = Linear(p + ".cmd", h);
      const auto o = Linear(p + ".opt", h);
      for (int j = 0; j < kNumOptions; ++j) opt_sum[j] += o[j];
    }
    r->option_logits.assign(kNumOptions, 0);
    for (int j = 0; j < kNumOptions; ++j) r->option_logits[j] = r->intent[j] + opt_sum[j] + g * w_.at("gate.w")[j];
    r->commands.assign(kCommandSize * k, 0);
    for (int kk = 0; kk < k; ++kk)
      for (int ch = 0; ch < kCommandSize; ++ch)
        r->commands[kk * 6 + ch] = (ch < 3 ? cmd[0][kk * 3 + ch] : cmd[1][kk * 3 + ch - 3]) * c_.command_scale[ch];
  }

 private:
  ModelConfig c_;
  std::map<std::string, std::vector<float>> w_;
  std::map<std::string, double> input_scale_;
};

// A random observation in the model's input ranges.
struct RandomInputs {
  std::vector<float> rgbd, proprio;
  std::vector<int32_t> instruction;
};
inline RandomInputs MakeInputs(const ModelConfig& c, uint64_t seed, int words = 5) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  RandomInputs in;
  in.rgbd.resize(4 * static_cast<size_t>(c.image_height) * c.image_width);
  for (auto& v : in.rgbd) v = u(rng);
  in.proprio.resize(kProprioSize);
  for (int i = 0; i < kProprioSize; ++i) in.proprio[i] = c.proprio_mean[i] + c.proprio_std[i] * (2 * u(rng) - 1);
  in.instruction.assign(kInstructionLength, 0);
  for (int i = 0; i < words && i < kInstructionLength; ++i) {
    in.instruction[i] = 1 + static_cast<int32_t>(rng() % (c.vocab_size - 1));
  }
  return in;
}

}  // namespace seereach::policy::test
