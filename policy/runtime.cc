#include "policy/runtime.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Core>

namespace seereach::policy {
namespace {

using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ColMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor>;
using Vec = Eigen::Matrix<float, Eigen::Dynamic, 1>;

// Output columns per im2col tile in the convolutions.
constexpr int kConvTile = 64;
// GEMM tiles: Eigen packs blocks of the operands into buffers it takes from
// the stack below 128 KiB and from the heap above; tiles of at most 64 x 128
// (A) and 128 x 64 (B) floats keep every product on the stack path, so
// Run() never allocates whatever the width.
constexpr int kGemmM = 64, kGemmK = 128, kGemmN = 64;

// c = a * b, tile by tile.
template <typename C, typename A, typename B>
void TiledGemm(C& c, const A& a, const B& b) {
  const Eigen::Index m = a.rows(), k = a.cols(), n = b.cols();
  c.setZero();
  for (Eigen::Index i = 0; i < m; i += kGemmM) {
    const Eigen::Index mi = std::min<Eigen::Index>(kGemmM, m - i);
    for (Eigen::Index j = 0; j < n; j += kGemmN) {
      const Eigen::Index nj = std::min<Eigen::Index>(kGemmN, n - j);
      for (Eigen::Index kk = 0; kk < k; kk += kGemmK) {
        const Eigen::Index kj = std::min<Eigen::Index>(kGemmK, k - kk);
        c.block(i, j, mi, nj).noalias() += a.block(i, kk, mi, kj) * b.block(kk, j, kj, nj);
      }
    }
  }
}

const float* F32(const ModelFile& file, const std::string& name) { return file.tensor(name).f32(); }

PolicyModel::Linear MakeLinear(const ModelFile& file, const std::string& name) {
  const TensorView& w = file.tensor(name + ".weight");
  if (w.dtype != DType::kFloat32) {
    throw ModelError(file.path(), "tensor " + name + ".weight", "int8 weights need the int8 runtime");
  }
  return {w.f32(), F32(file, name + ".bias"), static_cast<int>(w.shape[0]), static_cast<int>(w.shape[1])};
}

// y = W x + b
void Apply(const PolicyModel::Linear& l, const float* x, float* y) {
  Eigen::Map<const RowMat> w(l.weight, l.out, l.in);
  Eigen::Map<const Vec> xv(x, l.in);
  Eigen::Map<Vec> yv(y, l.out);
  yv.noalias() = w * xv;
  for (int o = 0; o < l.out; ++o) y[o] += l.bias[o];
}

void Relu(float* x, int n) {
  for (int i = 0; i < n; ++i) x[i] = std::max(x[i], 0.0f);
}

void Softmax(const float* logits, float* p, int n) {
  float m = logits[0];
  for (int i = 1; i < n; ++i) m = std::max(m, logits[i]);
  float s = 0;
  for (int i = 0; i < n; ++i) s += (p[i] = std::exp(logits[i] - m));
  for (int i = 0; i < n; ++i) p[i] /= s;
}

bool AllFinite(const float* x, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    if (!std::isfinite(x[i])) return false;
  }
  return true;
}

void Normalize(const ModelConfig& c, const float* proprio, float* pn) {
  for (int i = 0; i < kProprioSize; ++i) pn[i] = (proprio[i] - c.proprio_mean[i]) / c.proprio_std[i];
}

// 3x3, stride 2, padding 1 convolution + bias + ReLU: im2col over tiles of
// output pixels, GEMM through Eigen.
void Conv3x3s2(const PolicyModel::Conv& conv, const float* in, int h, int w, float* out, float* col) {
  const int ho = h / 2, wo = w / 2, p = ho * wo, k = conv.in * 9;
  Eigen::Map<const RowMat> weight(conv.weight, conv.out, k);
  for (int p0 = 0; p0 < p; p0 += kConvTile) {
    const int n = std::min(kConvTile, p - p0);
    for (int ci = 0; ci < conv.in; ++ci) {
      const float* plane = in + static_cast<size_t>(ci) * h * w;
      for (int ky = 0; ky < 3; ++ky) {
        for (int kx = 0; kx < 3; ++kx) {
          float* row = col + static_cast<size_t>(ci * 9 + ky * 3 + kx) * n;
          for (int j = 0; j < n; ++j) {
            const int oy = (p0 + j) / wo, ox = (p0 + j) % wo;
            const int iy = 2 * oy - 1 + ky, ix = 2 * ox - 1 + kx;
            row[j] = (iy >= 0 && iy < h && ix >= 0 && ix < w) ? plane[iy * w + ix] : 0.0f;
          }
        }
      }
    }
    Eigen::Map<const RowMat> cols(col, k, n);
    Eigen::Map<RowMat, 0, Eigen::OuterStride<>> o(out + p0, conv.out, n, Eigen::OuterStride<>(p));
    TiledGemm(o, weight, cols);
  }
  for (int co = 0; co < conv.out; ++co) {
    float* plane = out + static_cast<size_t>(co) * p;
    const float b = conv.bias[co];
    for (int i = 0; i < p; ++i) plane[i] = std::max(plane[i] + b, 0.0f);
  }
}

}  // namespace

const char* RunStatusName(RunStatus status) {
  switch (status) {
    case RunStatus::kOk: return "ok";
    case RunStatus::kNonFiniteInput: return "non-finite input";
    case RunStatus::kBadToken: return "instruction token out of range";
    case RunStatus::kNonFiniteOutput: return "non-finite output";
  }
  return "?";
}

PolicyModel::PolicyModel(ModelFile file) : file_(std::move(file)) {
  const ModelFile& f = file_;
  if (f.quantized()) throw ModelError(f.path(), "", "an int8 model file: load it with the int8 runtime");
  for (int i = 0; i < 4; ++i) {
    const std::string name = "enc.conv" + std::to_string(i);
    const TensorView& w = f.tensor(name + ".weight");
    conv[i] = {w.f32(), F32(f, name + ".bias"), static_cast<int>(w.shape[0]), static_cast<int>(w.shape[1])};
  }
  token_proj = MakeLinear(f, "enc.token_proj");
  global_proj = MakeLinear(f, "enc.global_proj");
  proprio_fc1 = MakeLinear(f, "enc.proprio_fc1");
  proprio_fc2 = MakeLinear(f, "enc.proprio_fc2");
  fuse = MakeLinear(f, "enc.fuse");
  intent = MakeLinear(f, "intent");
  instr_embed = F32(f, "enc.instr_embed.weight");
  const Variant v = config().variant;
  if (v == Variant::kFull || v == Variant::kNoGate || v == Variant::kRegression) {
    head_fc1 = MakeLinear(f, "sign.fc1");
    head_fc2 = MakeLinear(f, "sign.fc2");
  } else if (v == Variant::kPresence) {
    head_fc1 = MakeLinear(f, "presence.fc1");
    head_fc2 = MakeLinear(f, "presence.fc2");
  }
  fast_proprio_fc1 = MakeLinear(f, "fast.proprio_fc1");
  fast_proprio_fc2 = MakeLinear(f, "fast.proprio_fc2");
  for (auto [stream, name] : {std::pair{&base, "base"}, std::pair{&arm, "arm"}}) {
    const std::string p = name;
    stream->q = MakeLinear(f, p + ".q");
    stream->k = MakeLinear(f, p + ".k");
    stream->v = MakeLinear(f, p + ".v");
    stream->fc1 = MakeLinear(f, p + ".fc1");
    stream->cmd = MakeLinear(f, p + ".cmd");
    stream->opt = MakeLinear(f, p + ".opt");
  }
  gate_w = F32(f, "gate.w");
}

std::shared_ptr<const PolicyModel> PolicyModel::Load(const std::filesystem::path& path) {
  return std::make_shared<const PolicyModel>(ModelFile::Open(path));
}

void FillRgbd(const uint8_t* rgb, const uint16_t* depth_mm, int height, int width, float* out) {
  const size_t n = static_cast<size_t>(height) * width;
  for (size_t i = 0; i < n; ++i) {
    for (int ch = 0; ch < 3; ++ch) out[ch * n + i] = rgb[3 * i + ch] / 255.0f;
    out[3 * n + i] = std::min<float>(depth_mm[i], 2000.0f) / 2000.0f;
  }
}

SlowBranch::SlowBranch(std::shared_ptr<const PolicyModel> model) : model_(std::move(model)) {
  const ModelConfig& c = model_->config();
  const int d = c.feature_dim();
  size_t largest = 0, col = 0;
  int h = c.image_height, w = c.image_width;
  for (int i = 0; i < 4; ++i) {
    h /= 2;
    w /= 2;
    largest = std::max(largest, static_cast<size_t>(model_->conv[i].out) * h * w);
    col = std::max(col, static_cast<size_t>(model_->conv[i].in) * 9 * kConvTile);
  }
  act_[0].assign(largest, 0.0f);
  act_[1].assign(largest, 0.0f);
  col_.assign(col, 0.0f);
  tokens_.assign(static_cast<size_t>(c.tokens()) * d, 0.0f);
  for (auto* v : {&z_, &glob_, &instr_, &h_, &ps_, &head_h_}) v->assign(d, 0.0f);
  pn_.assign(kProprioSize, 0.0f);
  cat_.assign(3 * d, 0.0f);
  sign_logits_.assign(c.variant == Variant::kPresence ? 1 : c.sign_logits_size(), 0.0f);
}

RunStatus SlowBranch::Run(const float* rgbd, const int32_t* instruction, const float* proprio) {
  const PolicyModel& m = *model_;
  const ModelConfig& c = m.config();
  const int d = c.feature_dim(), t = c.tokens();
  const size_t pixels = static_cast<size_t>(c.image_height) * c.image_width;
  if (!AllFinite(rgbd, 4 * pixels) || !AllFinite(proprio, kProprioSize)) return RunStatus::kNonFiniteInput;
  for (int i = 0; i < kInstructionLength; ++i) {
    if (instruction[i] < 0 || instruction[i] >= c.vocab_size) return RunStatus::kBadToken;
  }

  // Encoder convolutions.
  const float* x = rgbd;
  int h = c.image_height, w = c.image_width;
  for (int i = 0; i < 4; ++i) {
    float* out = act_[i % 2].data();
    Conv3x3s2(m.conv[i], x, h, w, out, col_.data());
    x = out;
    h /= 2;
    w /= 2;
  }
  // tokens = X^T W^T + b: X is CHW (4c x T), i.e. T x 4c column-major.
  const int c4 = m.token_proj.in;
  Eigen::Map<const ColMat> xt(x, t, c4);
  Eigen::Map<const RowMat> wtp(m.token_proj.weight, d, c4);
  Eigen::Map<RowMat> tok(tokens_.data(), t, d);
  TiledGemm(tok, xt, wtp.transpose());
  for (int i = 0; i < t; ++i) {
    for (int j = 0; j < d; ++j) tokens_[static_cast<size_t>(i) * d + j] += m.token_proj.bias[j];
  }
  // glob = relu(global_proj(mean_t tokens)), into cat[0:D].
  std::fill(h_.begin(), h_.end(), 0.0f);
  for (int i = 0; i < t; ++i) {
    for (int j = 0; j < d; ++j) h_[j] += tokens_[static_cast<size_t>(i) * d + j];
  }
  for (int j = 0; j < d; ++j) h_[j] /= static_cast<float>(t);
  Apply(m.global_proj, h_.data(), cat_.data());
  Relu(cat_.data(), d);
  // Masked mean of the instruction embeddings, into cat[D:2D].
  float* instr = cat_.data() + d;
  std::fill(instr, instr + d, 0.0f);
  int count = 0;
  for (int i = 0; i < kInstructionLength; ++i) {
    if (instruction[i] == 0) continue;
    const float* e = m.instr_embed + static_cast<size_t>(instruction[i]) * d;
    for (int j = 0; j < d; ++j) instr[j] += e[j];
    ++count;
  }
  if (count > 0) {
    for (int j = 0; j < d; ++j) instr[j] /= static_cast<float>(count);
  }
  // Proprioception, into cat[2D:3D].
  Normalize(c, proprio, pn_.data());
  Apply(m.proprio_fc1, pn_.data(), h_.data());
  Relu(h_.data(), d);
  Apply(m.proprio_fc2, h_.data(), cat_.data() + 2 * d);
  Relu(cat_.data() + 2 * d, d);
  // z and intent.
  Apply(m.fuse, cat_.data(), z_.data());
  Relu(z_.data(), d);
  Apply(m.intent, z_.data(), intent_.data());
  // Sign head.
  g_ = 0.0f;
  sign_p_ = {0.0f, 0.0f, 1.0f};
  if (!sign_logits_.empty()) {
    Apply(m.head_fc1, z_.data(), head_h_.data());
    Relu(head_h_.data(), d);
    Apply(m.head_fc2, head_h_.data(), sign_logits_.data());
    if (c.variant == Variant::kFull || c.variant == Variant::kNoGate) {
      Softmax(sign_logits_.data(), sign_p_.data(), 3);
      g_ = sign_p_[0] - sign_p_[1];
    } else if (c.variant == Variant::kRegression) {
      g_ = std::tanh(sign_logits_[0]);
      sign_p_ = {std::max(g_, 0.0f), std::max(-g_, 0.0f), 1.0f - std::abs(g_)};
    }
  }
  if (!AllFinite(tokens_.data(), tokens_.size()) || !AllFinite(z_.data(), d) ||
      !AllFinite(intent_.data(), kNumOptions) || !std::isfinite(g_)) {
    return RunStatus::kNonFiniteOutput;
  }
  return RunStatus::kOk;
}

FastBranch::FastBranch(std::shared_ptr<const PolicyModel> model) : model_(std::move(model)) {
  const ModelConfig& c = model_->config();
  const int d = c.feature_dim();
  pn_.assign(kProprioSize, 0.0f);
  for (auto* v : {&h_, &pf_, &q0_, &q_, &u_, &tbar_, &ctx_, &hid_}) v->assign(d, 0.0f);
  scores_.assign(c.tokens(), 0.0f);
  cat_.assign(2 * d, 0.0f);
  cmd_base_.assign(3 * c.action_chunk, 0.0f);
  cmd_arm_.assign(3 * c.action_chunk, 0.0f);
  commands_.assign(kCommandSize * c.action_chunk, 0.0f);
}

RunStatus FastBranch::Run(const SlowFeatures& features, float g, const float* proprio) {
  const PolicyModel& m = *model_;
  const ModelConfig& c = m.config();
  const int d = c.feature_dim(), t = c.tokens(), k = c.action_chunk;
  if (!AllFinite(proprio, kProprioSize) || !std::isfinite(g)) return RunStatus::kNonFiniteInput;
  Normalize(c, proprio, pn_.data());
  Apply(m.fast_proprio_fc1, pn_.data(), h_.data());
  Relu(h_.data(), d);
  Apply(m.fast_proprio_fc2, h_.data(), pf_.data());
  Relu(pf_.data(), d);
  for (int j = 0; j < d; ++j) q0_[j] = features.z[j] + pf_[j];

  Eigen::Map<const RowMat> tok(features.tokens, t, d);
  const float inv_sqrt_d = 1.0f / std::sqrt(static_cast<float>(d));
  for (auto [s, cmd, opt] : {std::tuple{&m.base, &cmd_base_, &opt_base_}, std::tuple{&m.arm, &cmd_arm_, &opt_arm_}}) {
    Apply(s->q, q0_.data(), q_.data());
    // k_t.q = tokens_t.(Wk^T q) + bk.q; the constant bk.q cancels in the
    // softmax. ctx = sum_t a_t (Wv tokens_t + bv) = Wv (sum_t a_t tokens_t) + bv.
    // Both identities are exact and save the two T x D x D projections.
    Eigen::Map<const RowMat> wk(s->k.weight, d, d);
    Eigen::Map<Vec> u(u_.data(), d);
    u.noalias() = wk.transpose() * Eigen::Map<const Vec>(q_.data(), d);
    Eigen::Map<Vec> scores(scores_.data(), t);
    scores.noalias() = tok * u;
    for (int i = 0; i < t; ++i) scores_[i] *= inv_sqrt_d;
    Softmax(scores_.data(), scores_.data(), t);
    Eigen::Map<Vec> tbar(tbar_.data(), d);
    tbar.noalias() = tok.transpose() * scores;
    Apply(s->v, tbar_.data(), cat_.data());
    std::copy(q0_.begin(), q0_.end(), cat_.begin() + d);
    Apply(s->fc1, cat_.data(), hid_.data());
    Relu(hid_.data(), d);
    Apply(s->cmd, hid_.data(), cmd->data());
    Apply(s->opt, hid_.data(), opt->data());
  }
  for (int o = 0; o < kNumOptions; ++o) {
    option_logits_[o] = features.intent_logits[o] + opt_base_[o] + opt_arm_[o] + g * m.gate_w[o];
  }
  Softmax(option_logits_.data(), option_p_.data(), kNumOptions);
  for (int kk = 0; kk < k; ++kk) {
    for (int ch = 0; ch < kCommandSize; ++ch) {
      const float v = ch < 3 ? cmd_base_[kk * 3 + ch] : cmd_arm_[kk * 3 + ch - 3];
      commands_[kk * kCommandSize + ch] = v * c.command_scale[ch];
    }
  }
  if (!AllFinite(option_logits_.data(), kNumOptions) || !AllFinite(commands_.data(), commands_.size())) {
    return RunStatus::kNonFiniteOutput;
  }
  return RunStatus::kOk;
}

BranchFlops CountFlops(const ModelConfig& c) {
  const double d = c.feature_dim(), t = c.tokens(), k = c.action_chunk;
  BranchFlops f;
  double h = c.image_height, w = c.image_width;
  const double cin[4] = {4.0, double(c.channels()), 2.0 * c.channels(), 4.0 * c.channels()};
  const double cout[4] = {double(c.channels()), 2.0 * c.channels(), 4.0 * c.channels(), 4.0 * c.channels()};
  for (int i = 0; i < 4; ++i) {
    h /= 2;
    w /= 2;
    f.slow += 2.0 * cout[i] * cin[i] * 9 * h * w;
  }
  f.slow += 2.0 * t * 4 * c.channels() * d;          // token_proj
  f.slow += 2.0 * (d * d + kProprioSize * d + d * d + 3 * d * d + d * kNumOptions);
  if (c.has_sign_head() || c.variant == Variant::kPresence) f.slow += 2.0 * (d * d + d * c.sign_logits_size());
  f.fast += 2.0 * (kProprioSize * d + d * d);
  // Per stream as the contract writes it (q, k, v projections of all tokens, attention, fc1, heads).
  f.fast += 2 * (2.0 * (d * d + 2 * t * d * d + 2 * t * d + 2 * d * d + d * 3 * k + d * kNumOptions));
  return f;
}

}  // namespace seereach::policy
