#include "policy_export/export_model.h"

#include <fmt/format.h>
#include <torch/torch.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/json.h"
#include "policy/model_file.h"
#include "policy/quantize.h"
#include "policy_export/onnx_export.h"
#include "trainer/dataset_reader.h"
#include "trainer/policy_model.h"

namespace seereach::policy_export {
namespace fs = std::filesystem;

bool ExportModelOptions::IsValid(std::string* error) const {
  if (checkpoint.empty()) {
    *error = "the checkpoint directory is required";
  } else if (out_dir.empty()) {
    *error = "--out is required";
  } else if (int8 && format != ExportFormat::kNative) {
    *error = "--int8 is for --format native";
  } else if (calibration_samples < 1) {
    *error = "--calibration-samples must be at least 1";
  } else if (!int8 && (!calibration_dataset.empty() || !calibration_split.empty())) {
    *error = "--calibration-dataset and --calibration-split go with --int8";
  } else {
    return true;
  }
  return false;
}

std::string ExportModelSummary::ToText() const {
  std::string names;
  for (const auto& f : files) names += (names.empty() ? "" : " + ") + f.string();
  std::string text = fmt::format("{} ({} bytes, {} tensors, variant {}, width {}, {})", names, bytes, tensors, variant,
                                 width, int8 ? "int8" : "fp32");
  if (int8)
    text += fmt::format("; activation scales calibrated on {} samples of {}", calibration_samples, calibration_dataset);
  return text;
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

// Where the int8 calibration reads its samples: the options, else the
// dataset and valid split the checkpoint's training state names.
struct CalibrationSource {
  fs::path dataset;
  std::string split;
  // The training's extra datasets (TRAIN.yaml extra_datasets): the model
  // records the aggregate hash of dataset and these.
  std::vector<fs::path> extra_datasets;
};
CalibrationSource FindCalibrationSource(const ExportModelOptions& options, const fs::path& model_dir) {
  CalibrationSource source{options.calibration_dataset, options.calibration_split, {}};
  if (!source.dataset.empty() && !source.split.empty()) return source;
  const fs::path state = model_dir.parent_path() / "training_state" / "state.json";
  if (!fs::is_regular_file(state)) {
    if (source.dataset.empty()) {
      throw UsageError("export model: --int8 needs --calibration-dataset (" + state.string() +
                       " is missing, so the training dataset is unknown)");
    }
    source.split = "valid";
    return source;
  }
  const Json j = ReadJsonFile(state);
  const Json* train = j.contains("train_config") ? &j["train_config"] : nullptr;
  if (source.dataset.empty()) {
    if (!train || !train->contains("dataset") || !(*train)["dataset"].is_string()) {
      throw InputError(Issue{state.string(), "training state", "/train_config/dataset",
                             "missing: cannot find the calibration dataset"});
    }
    source.dataset = (*train)["dataset"].get<std::string>();
    if (train->contains("extra_datasets")) {
      for (const std::string& e : (*train)["extra_datasets"].get<std::vector<std::string>>()) {
        source.extra_datasets.emplace_back(e);
      }
    }
  }
  if (source.split.empty()) {
    source.split = "valid";
    if (train && train->contains("data") && (*train)["data"].contains("valid_split")) {
      source.split = (*train)["data"]["valid_split"].get<std::string>();
    }
  }
  return source;
}

// Calibrates the fp32 model on evenly spaced samples of the split and
// returns the int8 tensors and the record stored beside them.
std::vector<policy::TensorToWrite> Quantize(const policy::ModelConfig& config,
                                            const std::vector<policy::TensorToWrite>& fp32,
                                            const CalibrationSource& source, int max_samples, Json* record, int* used) {
  const trainer::DatasetHeader header = trainer::ReadDatasetHeader(source.dataset);
  std::vector<std::string> hashes = {header.config_hash};
  for (const fs::path& extra : source.extra_datasets) hashes.push_back(trainer::ReadDatasetHeader(extra).config_hash);
  if (trainer::AggregateDatasetHash(hashes) != config.dataset_hash) {
    throw InputError(
        Issue{source.dataset.string(), "calibration dataset", "/meta/config_hash",
              "is " + header.config_hash +
                  (source.extra_datasets.empty()
                       ? ""
                       : fmt::format(" (with the {} extra datasets of the training, aggregate {})",
                                     source.extra_datasets.size(), trainer::AggregateDatasetHash(hashes))) +
                  ", the model was trained on " + config.dataset_hash});
  }
  const trainer::SplitData split = trainer::ReadSplit(source.dataset, header, source.split);
  if (split.height != config.image_height || split.width != config.image_width) {
    throw InputError(Issue{source.dataset.string(), "calibration dataset", "/meta",
                           fmt::format("images are {}x{}, the model takes {}x{}", split.width, split.height,
                                       config.image_width, config.image_height)});
  }
  const int64_t n = std::min<int64_t>(max_samples, split.size);
  // The fp32 model in memory: the bytes outlive the model below.
  const std::string bytes = policy::ModelFileBytes(config, fp32);
  auto model = std::make_shared<const policy::PolicyModel>(
      policy::ModelFile::FromBytes(bytes.data(), bytes.size(), "(fp32 model for calibration)"));
  const size_t pixels = static_cast<size_t>(split.height) * split.width;
  policy::ActivationRanges ranges;
  try {
    ranges = policy::CalibrateRanges(model, static_cast<int>(n), [&](int i, policy::CalibrationSample* s) {
      const int64_t at = i * split.size / n;
      policy::FillRgbd(split.rgb.data() + at * pixels * 3, split.depth_mm.data() + at * pixels, split.height,
                       split.width, s->rgbd.data());
      std::copy_n(split.instruction.data() + at * policy::kInstructionLength, policy::kInstructionLength,
                  s->instruction.begin());
      std::copy_n(split.proprio.data() + at * policy::kProprioSize, policy::kProprioSize, s->proprio.begin());
    });
  } catch (const policy::ModelError& e) {
    throw InputError(Issue{source.dataset.string(), source.split + " " + e.field(), "", e.message()});
  }
  *used = static_cast<int>(n);
  *record = Json{{"format", "seereach.int8_calibration"},
                 {"format_version", 1},
                 {"weights", "int8, symmetric, one scale per output channel: max |row| / 127"},
                 {"activations", "int8, symmetric, one scale per layer input: max |x| / 127 over the calibration runs"},
                 {"dataset", source.dataset.filename().string()},
                 {"dataset_hash", header.config_hash},
                 {"split", source.split},
                 {"split_samples", split.size},
                 {"samples", n},
                 {"selection", "evenly spaced: sample floor(i * split_samples / samples), i < samples"},
                 {"layers", static_cast<int>(model->layer_names().size())}};
  RequireJsonSchema(*record, "policy_quantization.schema.json", "(int8 calibration record)");
  return policy::QuantizeTensors(config, fp32, *model, ranges);
}

}  // namespace

ExportModelSummary ExportModel(const ExportModelOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("export model: " + error);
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

  Json record;
  int calibrated = 0;
  CalibrationSource source;
  if (options.int8) {
    source = FindCalibrationSource(options, model_dir);
    tensors = Quantize(config, tensors, source, options.calibration_samples, &record, &calibrated);
  }

  AtomicDirectory dir(options.out_dir, options.overwrite);
  ExportModelSummary summary;
  summary.tensors = static_cast<int>(tensors.size());
  summary.variant = policy::VariantName(config.variant);
  summary.width = config.width;
  if (options.format == ExportFormat::kOnnx) {
    OnnxGraphs graphs;
    try {
      graphs = BuildOnnxGraphs(config, tensors);
    } catch (const std::runtime_error& e) {
      throw InputError(Issue{(model_dir / "weights.pt").string(), "ONNX graph", "", e.what()});
    }
    AtomicWriteFile(dir.staging() / "slow.onnx", graphs.slow);
    AtomicWriteFile(dir.staging() / "fast.onnx", graphs.fast);
    summary.bytes = graphs.slow.size() + graphs.fast.size();
    dir.Commit();
    summary.file = options.out_dir / "slow.onnx";
    summary.files = {summary.file, options.out_dir / "fast.onnx"};
    return summary;
  }
  const fs::path staged = dir.staging() / "model.srm";
  try {
    policy::WriteModelFile(staged, config, tensors, options.int8 ? record.dump() : "");
  } catch (const policy::ModelError& e) {
    throw InputError(Issue{(model_dir / "weights.pt").string(), "tensor", e.field(), e.message()});
  }
  summary.bytes = fs::file_size(staged);
  summary.int8 = options.int8;
  summary.calibration_samples = calibrated;
  summary.calibration_dataset = source.dataset.string();
  dir.Commit();
  summary.file = options.out_dir / "model.srm";
  summary.files = {summary.file};
  return summary;
}

}  // namespace seereach::policy_export
