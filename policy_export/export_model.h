#pragma once
// Export of a trainer checkpoint for the edge (docs/policy.md "Export"):
// the native model file the runtime in policy/ maps. libtorch stays inside
// export_model.cc.

#include <filesystem>
#include <string>

namespace seereach::policy_export {

enum class ExportFormat { kNative, kOnnx };

struct ExportModelOptions {
  std::filesystem::path checkpoint;  // RUN_DIR, RUN_DIR/checkpoints/<step> or its model/ folder
  ExportFormat format = ExportFormat::kNative;
  bool int8 = false;
  std::filesystem::path out_dir;
  bool overwrite = false;
  // Throws UsageError on a meaningless combination.
  void Check() const;
};

struct ExportModelSummary {
  std::filesystem::path file;  // the written model
  size_t bytes = 0;
  int tensors = 0;
  std::string variant;
  double width = 0;
  std::string ToText() const;
};

// Loads the checkpoint (trainer/policy_model.h), checks its config against
// the runtime's reading of the contract, and writes OUT_DIR/model.srm; the
// directory appears atomically. Throws InputError for a bad checkpoint.
ExportModelSummary ExportModel(const ExportModelOptions& options);

}  // namespace seereach::policy_export
