#pragma once
// The policy model's configuration (docs/policy.md "Model config"): the JSON
// the trainer writes beside its weights and the native model file embeds.
// Everything the runtime allocates is derived from it.

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace seereach::policy {

// Bad model input (file, config, tensor): carries where and what, so a
// caller can turn it into the CLI's input error.
class ModelError : public std::runtime_error {
 public:
  ModelError(std::string file, std::string field, const std::string& message);
  const std::string& file() const { return file_; }
  const std::string& field() const { return field_; }
  const std::string& message() const { return message_; }

 private:
  std::string file_;
  std::string field_;
  std::string message_;
};

enum class Variant { kFull, kNoGate, kNoSignHead, kRegression, kPresence };
const char* VariantName(Variant variant);

inline constexpr int kProprioSize = 14;
inline constexpr int kInstructionLength = 16;
inline constexpr int kNumOptions = 8;
inline constexpr int kCommandSize = 6;  // base (3) + arm (3)
inline constexpr int kModelConfigFormatVersion = 1;

struct ModelConfig {
  Variant variant = Variant::kFull;
  double width = 1.0;
  int image_height = 96;
  int image_width = 96;
  int vocab_size = 0;
  int instruction_length = kInstructionLength;
  int proprio_size = kProprioSize;
  int action_chunk = 5;
  int num_options = kNumOptions;
  std::array<float, kProprioSize> proprio_mean{};
  std::array<float, kProprioSize> proprio_std{};
  std::array<float, kCommandSize> command_scale{};
  std::string dataset_hash;

  // Derived sizes of the contract.
  int channels() const;     // c = max(4, round(16 w))
  int feature_dim() const;  // D = max(16, round(64 w))
  int tokens() const;       // T = (H/16)(W/16)
  int command_outputs() const { return kCommandSize * action_chunk; }
  bool has_sign_head() const {
    return variant == Variant::kFull || variant == Variant::kNoGate || variant == Variant::kRegression;
  }
  // Width of the sign logits output: 3, 1 (regression) or 0.
  int sign_logits_size() const;
};

// Parses and validates (meaning, not only syntax); throws ModelError naming
// `file` and the JSON pointer of the offending field.
ModelConfig ModelConfigFromJsonText(const std::string& text, const std::string& file);
// Deterministic JSON text (sorted keys, shortest round-trip floats).
std::string ModelConfigToJsonText(const ModelConfig& config);

// One tensor the contract requires: its libtorch parameter/buffer name and shape.
struct TensorSpec {
  std::string name;
  std::vector<int64_t> shape;
  // Weight matrices (Linear, Conv2d) may be stored as int8 with per-output-
  // channel scales; biases, embeddings and the gate stay fp32.
  bool quantizable = false;
};
// The tensors of the contract's graph for `config`, in a fixed order.
std::vector<TensorSpec> ContractTensors(const ModelConfig& config);

}  // namespace seereach::policy
