#pragma once
// Export of a trainer checkpoint for the edge (docs/policy.md "Export"):
// the native model file the runtime in policy/ maps, or the two ONNX graphs
// (onnx_export.h). libtorch stays inside export_model.cc.

#include <filesystem>
#include <string>
#include <vector>

namespace seereach::policy_export {

enum class ExportFormat { kNative, kOnnx };

struct ExportModelOptions {
  std::filesystem::path checkpoint;  // RUN_DIR, RUN_DIR/checkpoints/<step> or its model/ folder
  ExportFormat format = ExportFormat::kNative;
  bool int8 = false;
  std::filesystem::path out_dir;
  bool overwrite = false;
  // --int8 calibration: the dataset (empty: the one the checkpoint was
  // trained on, from its training_state/state.json), its split (empty: the
  // run's valid split) and how many of its samples (evenly spaced; all when
  // the split has fewer).
  std::filesystem::path calibration_dataset;
  std::string calibration_split;
  int calibration_samples = 256;
  // False, saying why, on a missing path or a meaningless combination.
  bool IsValid(std::string* error) const;
};

struct ExportModelSummary {
  std::filesystem::path file;                // the written model (native: model.srm; onnx: slow.onnx, beside fast.onnx)
  std::vector<std::filesystem::path> files;  // every file written
  size_t bytes = 0;
  int tensors = 0;
  std::string variant;
  double width = 0;
  bool int8 = false;
  int calibration_samples = 0;  // int8: samples the activation scales were calibrated on
  std::string calibration_dataset;
  std::string ToText() const;
};

// Loads the checkpoint (trainer/policy_model.h), checks its config against
// the runtime's reading of the contract, and writes OUT_DIR/model.srm (fp32,
// or int8 calibrated on the dataset's valid split: policy/quantize.h); the
// directory appears atomically; --format onnx writes OUT_DIR/slow.onnx and
// OUT_DIR/fast.onnx instead. Throws InputError for a bad checkpoint or
// calibration dataset (another dataset hash or image size included).
ExportModelSummary ExportModel(const ExportModelOptions& options);

}  // namespace seereach::policy_export
