#include "policy_export/export_model.h"

#include <fmt/format.h>
#include <torch/torch.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "policy/model_file.h"
#include "trainer/policy_model.h"

namespace seereach::policy_export {
namespace fs = std::filesystem;

void ExportModelOptions::Check() const {
  if (checkpoint.empty()) throw UsageError("export model: the checkpoint directory is required");
  if (out_dir.empty()) throw UsageError("export model: --out is required");
  if (format == ExportFormat::kOnnx) {
    throw UsageError("export model: --format onnx is not available in this build (only native)");
  }
  if (int8) throw UsageError("export model: --int8 is not available in this build (only fp32)");
}

std::string ExportModelSummary::ToText() const {
  return fmt::format("{} ({} bytes, {} tensors, variant {}, width {})", file.string(), bytes, tensors, variant, width);
}

namespace {

// The runtime's config, parsed from the checkpoint's own config.json text,
// so the exported file carries exactly what the trainer wrote and the
// runtime's validation has seen it.
policy::ModelConfig RuntimeConfig(const fs::path& model_dir) {
  const fs::path file = model_dir / "config.json";
  try {
    return policy::ModelConfigFromJsonText(ReadFileBytes(file), file.string());
  } catch (const policy::ModelError& e) {
    throw InputError(Issue{e.file(), "model config", e.field(), e.message()});
  }
}

}  // namespace

ExportModelSummary ExportModel(const ExportModelOptions& options) {
  options.Check();
  const fs::path model_dir = trainer::ResolveModelDir(options.checkpoint);
  const policy::ModelConfig config = RuntimeConfig(model_dir);
  trainer::LoadedPolicy loaded = trainer::LoadPolicyCheckpoint(options.checkpoint);

  std::vector<policy::TensorToWrite> tensors;
  auto add = [&](const std::string& name, const torch::Tensor& value) {
    const torch::Tensor t = value.detach().to(torch::kFloat32).contiguous();
    policy::TensorToWrite w;
    w.name = name;
    for (int64_t d : t.sizes()) w.shape.push_back(d);
    w.values.assign(t.data_ptr<float>(), t.data_ptr<float>() + t.numel());
    tensors.push_back(std::move(w));
  };
  for (const auto& item : loaded.model->named_parameters(true)) add(item.key(), item.value());
  for (const auto& item : loaded.model->named_buffers(true)) add(item.key(), item.value());

  AtomicDirectory dir(options.out_dir, options.overwrite);
  const fs::path staged = dir.staging() / "model.srm";
  try {
    policy::WriteModelFile(staged, config, tensors);
  } catch (const policy::ModelError& e) {
    throw InputError(Issue{(model_dir / "weights.pt").string(), "tensor", e.field(), e.message()});
  }
  ExportModelSummary summary;
  summary.bytes = fs::file_size(staged);
  summary.tensors = static_cast<int>(tensors.size());
  summary.variant = policy::VariantName(config.variant);
  summary.width = config.width;
  dir.Commit();
  summary.file = options.out_dir / "model.srm";
  return summary;
}

}  // namespace seereach::policy_export
