#include "policy/model_config.h"

#include <cmath>
#include <set>

#include <nlohmann/json.hpp>

namespace seereach::policy {

ModelError::ModelError(std::string file, std::string field, const std::string& message)
    : std::runtime_error(file + (field.empty() ? "" : " " + field) + ": " + message),
      file_(std::move(file)),
      field_(std::move(field)),
      message_(message) {}

const char* VariantName(Variant variant) {
  switch (variant) {
    case Variant::kFull: return "full";
    case Variant::kNoGate: return "no-gate";
    case Variant::kNoSignHead: return "no-sign-head";
    case Variant::kRegression: return "regression";
    case Variant::kPresence: return "presence";
  }
  return "full";
}

int ModelConfig::channels() const { return std::max(4, static_cast<int>(std::lround(16.0 * width))); }
int ModelConfig::feature_dim() const { return std::max(16, static_cast<int>(std::lround(64.0 * width))); }
int ModelConfig::tokens() const { return (image_height / 16) * (image_width / 16); }
int ModelConfig::sign_logits_size() const {
  switch (variant) {
    case Variant::kFull:
    case Variant::kNoGate: return 3;
    case Variant::kRegression: return 1;
    default: return 0;
  }
}

namespace {

using Json = nlohmann::json;

const Json& Field(const Json& doc, const std::string& key, const std::string& file) {
  auto it = doc.find(key);
  if (it == doc.end()) throw ModelError(file, "/" + key, "missing");
  return *it;
}

int IntField(const Json& doc, const std::string& key, const std::string& file, int lo, int hi) {
  const Json& v = Field(doc, key, file);
  if (!v.is_number_integer()) throw ModelError(file, "/" + key, "must be an integer");
  const int64_t x = v.get<int64_t>();
  if (x < lo || x > hi) {
    throw ModelError(
        file, "/" + key,
        "is " + std::to_string(x) + ", must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return static_cast<int>(x);
}

template <size_t N>
std::array<float, N> FloatArray(const Json& doc, const std::string& key, const std::string& file, bool positive) {
  const Json& v = Field(doc, key, file);
  if (!v.is_array() || v.size() != N) {
    throw ModelError(file, "/" + key, "must be an array of " + std::to_string(N) + " numbers");
  }
  std::array<float, N> out{};
  for (size_t i = 0; i < N; ++i) {
    const std::string where = "/" + key + "/" + std::to_string(i);
    if (!v[i].is_number()) throw ModelError(file, where, "must be a number");
    const double x = v[i].get<double>();
    if (!std::isfinite(x) || std::abs(x) > 1e30) throw ModelError(file, where, "must be finite");
    if (positive && !(x >= 1e-3 * (1 - 1e-6))) throw ModelError(file, where, "must be >= 1e-3 (floored std)");
    out[i] = static_cast<float>(x);
  }
  return out;
}

}  // namespace

ModelConfig ModelConfigFromJsonText(const std::string& text, const std::string& file) {
  Json doc;
  try {
    doc = Json::parse(text);
  } catch (const Json::exception& e) {
    throw ModelError(file, "", std::string("model config is not valid JSON: ") + e.what());
  }
  if (!doc.is_object()) throw ModelError(file, "", "model config must be a JSON object");
  static const std::set<std::string> kKeys = {"format",       "format_version", "variant",     "width",
                                              "image_height", "image_width",    "vocab_size",  "instruction_length",
                                              "proprio_size", "action_chunk",   "num_options", "proprio_mean",
                                              "proprio_std",  "command_scale",  "dataset_hash"};
  for (auto it = doc.begin(); it != doc.end(); ++it) {
    if (!kKeys.count(it.key())) throw ModelError(file, "/" + it.key(), "unknown key");
  }
  const Json& format = Field(doc, "format", file);
  if (!format.is_string() || format.get<std::string>() != "seereach.policy_model") {
    throw ModelError(file, "/format", "must be \"seereach.policy_model\"");
  }
  const int version = IntField(doc, "format_version", file, 1, 1 << 30);
  if (version > kModelConfigFormatVersion) {
    throw ModelError(file, "/format_version",
                     "is " + std::to_string(version) + ", newer than this runtime reads (" +
                         std::to_string(kModelConfigFormatVersion) + ")");
  }
  ModelConfig c;
  const Json& variant = Field(doc, "variant", file);
  const std::string name = variant.is_string() ? variant.get<std::string>() : "";
  bool known = false;
  for (Variant v : {Variant::kFull, Variant::kNoGate, Variant::kNoSignHead, Variant::kRegression, Variant::kPresence}) {
    if (name == VariantName(v)) {
      c.variant = v;
      known = true;
    }
  }
  if (!known) throw ModelError(file, "/variant", "must be one of full, no-gate, no-sign-head, regression, presence");
  const Json& width = Field(doc, "width", file);
  if (!width.is_number() || !std::isfinite(width.get<double>()) || width.get<double>() <= 0 ||
      width.get<double>() > 64) {
    throw ModelError(file, "/width", "must be a number in (0, 64]");
  }
  c.width = width.get<double>();
  c.image_height = IntField(doc, "image_height", file, 16, 4096);
  c.image_width = IntField(doc, "image_width", file, 16, 4096);
  if (c.image_height % 16 != 0) throw ModelError(file, "/image_height", "must be divisible by 16");
  if (c.image_width % 16 != 0) throw ModelError(file, "/image_width", "must be divisible by 16");
  c.vocab_size = IntField(doc, "vocab_size", file, 1, 1 << 20);
  c.instruction_length = IntField(doc, "instruction_length", file, kInstructionLength, kInstructionLength);
  c.proprio_size = IntField(doc, "proprio_size", file, kProprioSize, kProprioSize);
  c.action_chunk = IntField(doc, "action_chunk", file, 1, 1024);
  c.num_options = IntField(doc, "num_options", file, kNumOptions, kNumOptions);
  c.proprio_mean = FloatArray<kProprioSize>(doc, "proprio_mean", file, false);
  c.proprio_std = FloatArray<kProprioSize>(doc, "proprio_std", file, true);
  c.command_scale = FloatArray<kCommandSize>(doc, "command_scale", file, true);
  const Json& hash = Field(doc, "dataset_hash", file);
  if (!hash.is_string()) throw ModelError(file, "/dataset_hash", "must be a string");
  c.dataset_hash = hash.get<std::string>();
  return c;
}

std::string ModelConfigToJsonText(const ModelConfig& c) {
  Json doc;
  doc["format"] = "seereach.policy_model";
  doc["format_version"] = kModelConfigFormatVersion;
  doc["variant"] = VariantName(c.variant);
  doc["width"] = c.width;
  doc["image_height"] = c.image_height;
  doc["image_width"] = c.image_width;
  doc["vocab_size"] = c.vocab_size;
  doc["instruction_length"] = c.instruction_length;
  doc["proprio_size"] = c.proprio_size;
  doc["action_chunk"] = c.action_chunk;
  doc["num_options"] = c.num_options;
  doc["proprio_mean"] = std::vector<double>(c.proprio_mean.begin(), c.proprio_mean.end());
  doc["proprio_std"] = std::vector<double>(c.proprio_std.begin(), c.proprio_std.end());
  doc["command_scale"] = std::vector<double>(c.command_scale.begin(), c.command_scale.end());
  doc["dataset_hash"] = c.dataset_hash;
  return doc.dump(2) + "\n";
}

std::vector<TensorSpec> ContractTensors(const ModelConfig& config) {
  const int64_t c = config.channels(), d = config.feature_dim();
  const int64_t k3 = 3 * config.action_chunk;
  std::vector<TensorSpec> t;
  auto linear = [&](const std::string& name, int64_t out, int64_t in) {
    t.push_back({name + ".weight", {out, in}, true});
    t.push_back({name + ".bias", {out}, false});
  };
  const int64_t conv_in[4] = {4, c, 2 * c, 4 * c};
  const int64_t conv_out[4] = {c, 2 * c, 4 * c, 4 * c};
  for (int i = 0; i < 4; ++i) {
    const std::string name = "enc.conv" + std::to_string(i);
    t.push_back({name + ".weight", {conv_out[i], conv_in[i], 3, 3}, true});
    t.push_back({name + ".bias", {conv_out[i]}, false});
  }
  linear("enc.token_proj", d, 4 * c);
  linear("enc.global_proj", d, d);
  t.push_back({"enc.instr_embed.weight", {config.vocab_size, d}, false});
  linear("enc.proprio_fc1", d, kProprioSize);
  linear("enc.proprio_fc2", d, d);
  linear("enc.fuse", d, 3 * d);
  linear("intent", kNumOptions, d);
  switch (config.variant) {
    case Variant::kFull:
    case Variant::kNoGate:
      linear("sign.fc1", d, d);
      linear("sign.fc2", 3, d);
      break;
    case Variant::kRegression:
      linear("sign.fc1", d, d);
      linear("sign.fc2", 1, d);
      break;
    case Variant::kPresence:
      linear("presence.fc1", d, d);
      linear("presence.fc2", 1, d);
      break;
    case Variant::kNoSignHead: break;
  }
  linear("fast.proprio_fc1", d, kProprioSize);
  linear("fast.proprio_fc2", d, d);
  for (const char* s : {"base", "arm"}) {
    const std::string p = s;
    linear(p + ".q", d, d);
    linear(p + ".k", d, d);
    linear(p + ".v", d, d);
    linear(p + ".fc1", d, 2 * d);
    linear(p + ".cmd", k3, d);
    linear(p + ".opt", kNumOptions, d);
  }
  t.push_back({"gate.w", {kNumOptions}, false});
  return t;
}

}  // namespace seereach::policy
