// ModelConfig: JSON round trip and meaning checks.

#include "trainer/model_config.h"

#include <cmath>

#include <fmt/format.h>

namespace seereach::trainer {
namespace {

constexpr const char* kFormat = "seereach.policy_model";
constexpr int kFormatVersion = 1;

struct VariantEntry {
  Variant variant;
  const char* name;
};
constexpr VariantEntry kVariants[] = {{Variant::kFull, "full"},
                                      {Variant::kNoGate, "no-gate"},
                                      {Variant::kNoSignHead, "no-sign-head"},
                                      {Variant::kRegression, "regression"},
                                      {Variant::kPresence, "presence"}};

}  // namespace

const char* VariantName(Variant v) {
  for (const auto& e : kVariants) {
    if (e.variant == v) return e.name;
  }
  return "?";
}

Variant ParseVariant(const std::string& name, const std::string& what) {
  for (const auto& e : kVariants) {
    if (name == e.name) return e.variant;
  }
  throw UsageError(what + ": unknown variant '" + name + "' (full, no-gate, no-sign-head, regression, presence)");
}

int ModelConfig::Channels() const { return std::max(4, static_cast<int>(std::lround(16.0 * width))); }
int ModelConfig::Dim() const { return std::max(16, static_cast<int>(std::lround(64.0 * width))); }
int ModelConfig::Tokens() const { return (image_height / 16) * (image_width / 16); }

bool ModelConfig::IsValid(std::string* error) const {
  if (!(width > 0.0) || width > 16.0) {
    *error = fmt::format("width: must be in (0, 16], got {}", width);
    return false;
  }
  if (image_height < 16 || image_width < 16 || image_height % 16 != 0 || image_width % 16 != 0) {
    *error = fmt::format("image_height, image_width: must be positive multiples of 16, got {}x{}", image_height,
                         image_width);
    return false;
  }
  if (vocab_size < 1) {
    *error = "vocab_size: must be at least 1";
    return false;
  }
  if (instruction_length != kInstructionLength || proprio_size != kProprioSize || num_options != kNumOptions) {
    *error = fmt::format("instruction_length, proprio_size, num_options: must be {}, {}, {}", kInstructionLength,
                         kProprioSize, kNumOptions);
    return false;
  }
  if (action_chunk < 1) {
    *error = "action_chunk: must be at least 1";
    return false;
  }
  if (proprio_mean.size() != kProprioSize || proprio_std.size() != kProprioSize ||
      command_scale.size() != kCommandChannels) {
    *error = "proprio_mean, proprio_std, command_scale: must have 14, 14 and 6 entries";
    return false;
  }
  for (size_t i = 0; i < proprio_std.size(); ++i) {
    if (!std::isfinite(proprio_mean[i]) || !(proprio_std[i] >= 1e-3f) || !std::isfinite(proprio_std[i])) {
      *error = fmt::format("proprio_mean/proprio_std[{}]: must be finite with std >= 1e-3", i);
      return false;
    }
  }
  for (size_t i = 0; i < command_scale.size(); ++i) {
    if (!(command_scale[i] >= 1e-3f) || !std::isfinite(command_scale[i])) {
      *error = fmt::format("command_scale[{}]: must be finite and >= 1e-3", i);
      return false;
    }
  }
  return true;
}

Json ModelConfig::ToJson() const {
  return Json{{"format", kFormat},
              {"format_version", kFormatVersion},
              {"variant", VariantName(variant)},
              {"width", width},
              {"image_height", image_height},
              {"image_width", image_width},
              {"vocab_size", vocab_size},
              {"instruction_length", instruction_length},
              {"proprio_size", proprio_size},
              {"action_chunk", action_chunk},
              {"num_options", num_options},
              {"proprio_mean", proprio_mean},
              {"proprio_std", proprio_std},
              {"command_scale", command_scale},
              {"dataset_hash", dataset_hash}};
}

std::string ModelConfig::FirstDifference(const ModelConfig& other) const {
  const Json a = ToJson();
  const Json b = other.ToJson();
  for (const auto& [key, value] : a.items()) {
    if (!b.contains(key) || b.at(key) != value) return key;
  }
  return "";
}

ModelConfig ModelConfigFromJson(const Json& json, const std::string& file) {
  RequireJsonSchema(json, "policy_model_config.schema.json", file);
  auto fail = [&](const std::string& field, const std::string& message) {
    throw InputError(Issue{file, "model config", field, message});
  };
  if (json.at("format").get<std::string>() != kFormat) {
    fail("/format", "not a seereach policy model (format '" + json.at("format").get<std::string>() + "')");
  }
  if (json.at("format_version").get<int>() != kFormatVersion) {
    fail("/format_version", fmt::format("version {} is not supported (this build reads {})",
                                        json.at("format_version").get<int>(), kFormatVersion));
  }
  ModelConfig c;
  try {
    c.variant = ParseVariant(json.at("variant").get<std::string>(), "variant");
  } catch (const UsageError& e) {
    fail("/variant", e.what());
  }
  c.width = json.at("width").get<double>();
  c.image_height = json.at("image_height").get<int>();
  c.image_width = json.at("image_width").get<int>();
  c.vocab_size = json.at("vocab_size").get<int>();
  c.instruction_length = json.at("instruction_length").get<int>();
  c.proprio_size = json.at("proprio_size").get<int>();
  c.action_chunk = json.at("action_chunk").get<int>();
  c.num_options = json.at("num_options").get<int>();
  c.proprio_mean = json.at("proprio_mean").get<std::vector<float>>();
  c.proprio_std = json.at("proprio_std").get<std::vector<float>>();
  c.command_scale = json.at("command_scale").get<std::vector<float>>();
  c.dataset_hash = json.at("dataset_hash").get<std::string>();
  std::string error;
  if (!c.IsValid(&error)) fail("", error);
  return c;
}

ModelConfig ReadModelConfig(const std::filesystem::path& file) {
  return ModelConfigFromJson(ReadJsonFile(file), file.string());
}

void WriteModelConfig(const std::filesystem::path& file, const ModelConfig& config) {
  WriteJsonFile(file, config.ToJson());
}

}  // namespace seereach::trainer
