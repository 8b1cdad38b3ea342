#pragma once
// The policy model's configuration (checkpoints/<step>/model/config.json),
// kept free of libtorch so that commands and summaries can read it without
// the heavy headers. The graph it parameterises is in policy_model.h and
// docs/trainer.md.

#include <filesystem>
#include <string>
#include <vector>

#include "core/json.h"

namespace seereach::trainer {

// One flag per ablation; every variant runs the same code path.
enum class Variant {
  kFull,        // sign head (3 classes), learned gate bias w_gate
  kNoGate,      // sign head trained, w_gate a zero buffer
  kNoSignHead,  // no head, g = 0, no gate
  kRegression,  // head regresses E[s] with tanh; g is that value
  kPresence,    // occlusion-presence head (instruction-aware stand-in); g = 0
};

const char* VariantName(Variant v);
// Throws UsageError naming `what` for an unknown name.
Variant ParseVariant(const std::string& name, const std::string& what);

inline constexpr int kNumOptions = 8;
inline constexpr int kProprioSize = 14;
inline constexpr int kInstructionLength = 16;
inline constexpr int kCommandChannels = 6;

struct ModelConfig {
  Variant variant = Variant::kFull;
  double width = 1.0;
  int image_height = 48;
  int image_width = 48;
  int vocab_size = 1;
  int instruction_length = kInstructionLength;
  int proprio_size = kProprioSize;
  int action_chunk = 5;
  int num_options = kNumOptions;
  std::vector<float> proprio_mean = std::vector<float>(kProprioSize, 0.0f);
  std::vector<float> proprio_std = std::vector<float>(kProprioSize, 1.0f);
  std::vector<float> command_scale = std::vector<float>(kCommandChannels, 1.0f);
  std::string dataset_hash;

  // c = max(4, round(16 w)) convolution channels of the first layer.
  int Channels() const;
  // D = max(16, round(64 w)) feature width.
  int Dim() const;
  // T = (H/16)(W/16) spatial tokens.
  int Tokens() const;
  bool HasSignHead() const { return variant == Variant::kFull || variant == Variant::kNoGate; }
  bool HasGate() const { return variant == Variant::kFull || variant == Variant::kRegression; }

  bool IsValid(std::string* error) const;
  Json ToJson() const;
  // Field-by-field equality (what decides whether a checkpoint fits a run).
  // Returns the first differing key, or "" when equal.
  std::string FirstDifference(const ModelConfig& other) const;
};

// Parses and checks config.json (format, version, every field's meaning);
// throws InputError naming `file` and the field.
ModelConfig ModelConfigFromJson(const Json& json, const std::string& file);
ModelConfig ReadModelConfig(const std::filesystem::path& file);
void WriteModelConfig(const std::filesystem::path& file, const ModelConfig& config);

}  // namespace seereach::trainer
