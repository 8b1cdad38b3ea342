#pragma once
// The runtime of the policy model (docs/policy.md "Runtime"), fp32 and int8
// layers alike (an int8 file runs its quantized layers through the int8
// kernels, any fp32 layer through the fp32 ones): the contract's slow part (encoder, sign head, intent) and fast part
// (two attention decoders over the cached tokens) as two independent objects, each owning its preallocated buffers, so
// the two branches run on two threads without sharing anything but the (read-only) weights and the features the slow
// one hands over. No heap allocation happens in Run().

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "policy/model_file.h"

namespace seereach::policy {

// What a Run() reports besides its outputs.
enum class RunStatus {
  kOk = 0,
  kNonFiniteInput,   // a NaN or infinity in the inputs: outputs untouched
  kBadToken,         // an instruction token outside [0, vocab_size): outputs untouched
  kNonFiniteOutput,  // the model produced a NaN or infinity
};
const char* RunStatusName(RunStatus status);

// The model's weights, resolved once from the file (which it owns).
class PolicyModel {
 public:
  explicit PolicyModel(ModelFile file);
  static std::shared_ptr<const PolicyModel> Load(const std::filesystem::path& path);
  const ModelConfig& config() const { return file_.config(); }
  const ModelFile& file() const { return file_; }

  // An int8 weight as the kernels use it: the file's int8 values widened
  // once at load to int16 lanes (SSE2 multiplies 16-bit lanes; the values
  // stay in [-127, 127]), each row zero-padded to `k_padded` (a multiple of
  // 8) so the dot products need no tail.
  struct QuantWeight {
    const int16_t* values = nullptr;      // [out, k_padded]
    const float* weight_scale = nullptr;  // [out]: w = weight_scale[o] * q
    float input_scale = 0.0f;             // x = input_scale * q, calibrated at export
    int k_padded = 0;
  };
  struct Linear {
    const float* weight = nullptr;  // [out, in] row-major; null for an int8 layer
    const float* bias = nullptr;    // [out]
    int out = 0, in = 0;
    QuantWeight q;  // q.values non-null for an int8 layer
    int id = -1;    // index into layer_names()
  };
  struct Conv {
    const float* weight = nullptr;  // [out, in, 3, 3]; null for an int8 layer
    const float* bias = nullptr;
    int out = 0, in = 0;
    QuantWeight q;  // k = in * 9
    int id = -1;
    // An int8 layer's weights for the AVX-512 VNNI kernel (on a CPU that has
    // it; else null): per output row, the k groups (g, tap) in order, each 4
    // bytes holding the weights of input channels 4g .. 4g + 3 at that tap
    // (0 past the last channel); and per row 128 x the sum of its weights,
    // the term the kernel's unsigned inputs (q + 128) add to each sum.
    const int8_t* vnni = nullptr;
    const int32_t* vnni_offset = nullptr;
    int groups = 0;  // ceil(in / 4)
  };
  struct Stream {
    Linear q, k, v, fc1, cmd, opt;
  };
  std::array<Conv, 4> conv;
  Linear token_proj, global_proj, proprio_fc1, proprio_fc2, fuse, intent, head_fc1, head_fc2;
  const float* instr_embed = nullptr;  // [V, D]
  Linear fast_proprio_fc1, fast_proprio_fc2;
  Stream base, arm;
  const float* gate_w = nullptr;  // [8]

  // The quantizable layers (conv, linear) by id: "enc.conv0", "base.k", ...
  const std::vector<std::string>& layer_names() const { return layer_names_; }
  // Whether any layer runs through the int8 kernels.
  bool quantized() const { return file_.quantized(); }

 private:
  void ResolveQuant(const std::string& layer, int k, QuantWeight* q, const float** weight);
  ModelFile file_;
  std::vector<std::string> layer_names_;
  std::vector<int16_t> widened_;  // every QuantWeight's values, allocated once at load
  size_t widened_used_ = 0;
  std::vector<int8_t> vnni_;           // every Conv::vnni, allocated once at load
  std::vector<int32_t> vnni_offsets_;  // every Conv::vnni_offset
};

// Max |x| over every input each quantizable layer sees, indexed by
// PolicyModel::layer_names() (the int8 export's calibration). The input is
// the layer's input in the contract graph: for base/arm.k and .v that is the
// tokens (the runtime itself applies them through the identities of
// docs/policy.md "Runtime").
struct ActivationRanges {
  std::vector<float> max_abs;
};

// Converts a wrist observation to the model's rgbd input (4 x H x W, CHW):
// R, G, B = byte / 255, D = min(depth_mm, 2000) / 2000, 0 = no reading.
void FillRgbd(const uint8_t* rgb_hwc, const uint16_t* depth_mm, int height, int width, float* rgbd_chw);

// The features the slow part hands to the fast part.
struct SlowFeatures {
  const float* tokens = nullptr;         // T x D
  const float* z = nullptr;              // D
  const float* intent_logits = nullptr;  // 8
  float g = 0.0f;
};

class SlowBranch {
 public:
  explicit SlowBranch(std::shared_ptr<const PolicyModel> model);
  // rgbd: 4 x H x W (CHW); instruction: 16 token ids; proprio: 14 raw values.
  RunStatus Run(const float* rgbd, const int32_t* instruction, const float* proprio);
  // Calibration: while set, Run() also records each layer's input range
  // (sized to the model's layers by the caller; nullptr to stop).
  void set_observer(ActivationRanges* ranges) { observer_ = ranges; }

  const std::vector<float>& tokens() const { return tokens_; }  // T x D
  const std::vector<float>& z() const { return z_; }
  const std::array<float, kNumOptions>& intent_logits() const { return intent_; }
  // 3 (full, no-gate), 1 (regression; presence: the occlusion logit) or 0 values.
  const std::vector<float>& sign_logits() const { return sign_logits_; }
  // helps, hurts, ambiguous (no sign head: 0, 0, 1).
  const std::array<float, 3>& sign_probabilities() const { return sign_p_; }
  float g() const { return g_; }
  SlowFeatures features() const { return {tokens_.data(), z_.data(), intent_.data(), g_}; }
  const PolicyModel& model() const { return *model_; }

 private:
  std::shared_ptr<const PolicyModel> model_;
  ActivationRanges* observer_ = nullptr;
  std::vector<float> act_[2];                       // conv ping-pong, CHW
  std::vector<float> phases_, tile_, col_;          // fp32 convolutions: input phases, output tile, portable runs
  std::vector<const float*> b_rows_;                // fp32 GEMM operand rows
  std::vector<int16_t> qin_, qcol_;                 // int8 layers: quantized input, quantized im2col tile
  std::vector<uint8_t> uphases_, uplanes_, urows_;  // VNNI convolutions: input phases (q + 128), rounded input, rows
  std::vector<const uint8_t*> ub_rows_;             // VNNI GEMM operand rows
  std::vector<int32_t> itile_;                      // VNNI output tile
  int vnni_row_ = 0;                                // values per channel in urows_
  std::vector<float> tokens_t_;                     // D x T, the token projection before its transpose
  std::vector<float> tokens_, z_, glob_, instr_, pn_, h_, ps_, cat_, head_h_, sign_logits_;
  std::array<float, kNumOptions> intent_{};
  std::array<float, 3> sign_p_{};
  float g_ = 0.0f;
};

class FastBranch {
 public:
  explicit FastBranch(std::shared_ptr<const PolicyModel> model);
  // `features` from a SlowBranch of the same model (or a copy of them); `g`
  // is the gate value to use (the watchdog may override the slow one).
  RunStatus Run(const SlowFeatures& features, float g, const float* proprio);
  void set_observer(ActivationRanges* ranges) { observer_ = ranges; }

  const std::array<float, kNumOptions>& option_logits() const { return option_logits_; }
  const std::array<float, kNumOptions>& option_probabilities() const { return option_p_; }
  const std::vector<float>& commands() const { return commands_; }  // K x 6, dataset units
  const PolicyModel& model() const { return *model_; }

 private:
  std::shared_ptr<const PolicyModel> model_;
  ActivationRanges* observer_ = nullptr;
  std::vector<int16_t> qin_;
  std::vector<float> pn_, h_, pf_, q0_, q_, u_, scores_, tbar_, ctx_, cat_, hid_, cmd_base_, cmd_arm_, commands_;
  std::array<float, kNumOptions> opt_base_{}, opt_arm_{}, option_logits_{}, option_p_{};
};

// The instruction sets of the kernels, narrowest first. The runtime takes
// the widest the CPU has (the build itself targets baseline x86-64):
// AVX-512 (F) for the fp32 GEMMs, AVX2 + FMA for them and the int8 dot
// products, else the portable path (Eigen's SSE2 GEMMs, SSE2 int8).
enum class KernelIsa { kPortable = 0, kAvx2 = 1, kAvx512 = 2 };
// Caps the kernels at `widest` (default kAvx512, i.e. no cap), so tests and
// benchmarks run every path on one machine. Not meant to change while a
// branch runs.
void LimitKernels(KernelIsa widest);
KernelIsa ActiveKernels();  // what Run() uses now: the CPU's widest within the cap
KernelIsa CpuKernels();     // the CPU's widest
// Whether the CPU has the 8-bit dot product (AVX-512 VNNI) that the int8
// convolutions take at kAvx512 (else they run the int16 AVX2 kernels).
bool CpuHasInt8DotProduct();
const char* KernelIsaName(KernelIsa isa);

// FLOPs (multiply-adds count as two) of one run at batch 1.
struct BranchFlops {
  double slow = 0, fast = 0;
};
BranchFlops CountFlops(const ModelConfig& config);

}  // namespace seereach::policy
