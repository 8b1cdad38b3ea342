// Parity of the exported models on a trained checkpoint: the smoke training
// set built by `seereach dataset build`, a short run of the trainer, then
// on every sample of the valid split: the native fp32 export against
// libtorch, the int8 export (calibrated on the run's valid split, found
// through the checkpoint) against fp32, and the ONNX graphs run by OpenCV's
// DNN module against fp32. One test, so the run is trained once.

#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/error.h"
#include "core/json.h"
#include "policy/runtime.h"
#include "policy_export/export_model.h"
#include "policy_export/opencv_dnn_policy.h"
#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"
#include "trainer/dataset_reader.h"
#include "trainer/policy_model.h"
#include "trainer/train.h"

namespace seereach::policy {
namespace {

namespace fs = std::filesystem;
const fs::path kSource = SEEREACH_SOURCE_DIR;

int Argmax(const float* x, int n) {
  int best = 0;
  for (int i = 1; i < n; ++i) {
    if (x[i] > x[best]) best = i;
  }
  return best;
}

// The trained run: 80 steps of experiments/smoke-train.yaml (full, width
// 0.5) on the smoke training set.
fs::path TrainSmokeRun(const fs::path& dir, fs::path* dataset) {
  *dataset = dir / "smoke-train-dataset.h5";
  const auto r = test_support::RunProcess(
      {SEEREACH_BIN, "dataset", "build", "--config", (kSource / "experiments" / "smoke-train-dataset.yaml").string(),
       "--out", dataset->string()},
      "");
  if (r.exit_code != 0) throw std::runtime_error("dataset build failed: " + r.stderr_text);
  trainer::TrainOptions o;
  o.config = trainer::LoadTrainConfig(kSource / "experiments" / "smoke-train.yaml");
  o.config.dataset = *dataset;
  o.config.steps = 80;
  o.config.eval_every = 80;
  o.config.checkpoint_every = 80;
  o.config.document = o.config.ToJson();
  o.out_dir = dir / "run";
  trainer::Train(o);
  return o.out_dir;
}

TEST(TrainedCheckpoint, Int8AndOnnxAgreeWithFp32AndFp32WithLibtorchOnTheValidSplit) {
  test_support::TempDir dir("policy-trained");
  fs::path dataset;
  const fs::path run = TrainSmokeRun(dir.path(), &dataset);

  policy_export::ExportModelOptions options;
  options.checkpoint = run;
  options.out_dir = dir.path() / "fp32";
  const auto fp32_summary = policy_export::ExportModel(options);
  options.out_dir = dir.path() / "int8";
  options.int8 = true;
  const auto int8_summary = policy_export::ExportModel(options);
  options.out_dir = dir.path() / "onnx";
  options.int8 = false;
  options.format = policy_export::ExportFormat::kOnnx;
  policy_export::ExportModel(options);
  EXPECT_TRUE(int8_summary.int8);
  EXPECT_EQ(int8_summary.calibration_dataset, dataset.string());  // found through the checkpoint's state
  EXPECT_LT(int8_summary.bytes, fp32_summary.bytes / 2);

  auto fp32 = PolicyModel::Load(fp32_summary.file);
  auto int8 = PolicyModel::Load(int8_summary.file);
  ASSERT_TRUE(int8->quantized());
  const Json record = Json::parse(int8->file().quantization_json());
  EXPECT_TRUE(ValidateJsonSchema(record, "policy_quantization.schema.json", "record").empty()) << record.dump();
  EXPECT_EQ(record["split"], "valid");
  EXPECT_EQ(record["dataset_hash"], fp32->config().dataset_hash);

  const trainer::DatasetHeader header = trainer::ReadDatasetHeader(dataset);
  const trainer::SplitData valid = trainer::ReadSplit(dataset, header, "valid");
  ASSERT_GE(valid.size, 100);
  EXPECT_EQ(record["samples"], std::min<int64_t>(256, valid.size));
  const ModelConfig& c = fp32->config();
  const size_t pixels = static_cast<size_t>(c.image_height) * c.image_width;
  SlowBranch slow32(fp32), slow8(int8);
  FastBranch fast32(fp32), fast8(int8);
  policy_export::OpenCvDnnPolicy dnn(dir.path() / "onnx", c);
  std::vector<float> rgbd(4 * pixels);
  int options_agree = 0, sign32 = 0, sign8 = 0, dnn_options_agree = 0;
  double max_sign_p = 0, max_command = 0, dnn_sign_p = 0, dnn_command = 0;
  std::vector<float> sign_p32(valid.size * 3), commands32(valid.size * 6 * c.action_chunk);
  for (int64_t i = 0; i < valid.size; ++i) {
    FillRgbd(valid.rgb.data() + i * pixels * 3, valid.depth_mm.data() + i * pixels, c.image_height, c.image_width,
             rgbd.data());
    const int32_t* instr = valid.instruction.data() + i * kInstructionLength;
    const float* proprio = valid.proprio.data() + i * kProprioSize;
    ASSERT_EQ(slow32.Run(rgbd.data(), instr, proprio), RunStatus::kOk);
    ASSERT_EQ(slow8.Run(rgbd.data(), instr, proprio), RunStatus::kOk);
    ASSERT_EQ(fast32.Run(slow32.features(), slow32.g(), proprio), RunStatus::kOk);
    ASSERT_EQ(fast8.Run(slow8.features(), slow8.g(), proprio), RunStatus::kOk);
    dnn.RunSlow(rgbd.data(), instr, proprio);
    dnn.RunFast(proprio);
    const int best32 = Argmax(fast32.option_logits().data(), kNumOptions);
    options_agree += best32 == Argmax(fast8.option_logits().data(), kNumOptions);
    dnn_options_agree += best32 == Argmax(dnn.option_logits().data(), kNumOptions);
    for (int k = 0; k < 3; ++k) {
      dnn_sign_p = std::max(dnn_sign_p, double(std::abs(slow32.sign_probabilities()[k] - dnn.sign_probabilities()[k])));
    }
    for (size_t k = 0; k < fast32.commands().size(); ++k) {
      dnn_command = std::max(dnn_command, double(std::abs(fast32.commands()[k] - dnn.commands()[k])));
    }
    const int target = Argmax(valid.sign_target.data() + i * 3, 3);
    sign32 += Argmax(slow32.sign_probabilities().data(), 3) == target;
    sign8 += Argmax(slow8.sign_probabilities().data(), 3) == target;
    for (int k = 0; k < 3; ++k) {
      sign_p32[i * 3 + k] = slow32.sign_probabilities()[k];
      max_sign_p =
          std::max(max_sign_p, double(std::abs(slow32.sign_probabilities()[k] - slow8.sign_probabilities()[k])));
    }
    for (size_t k = 0; k < fast32.commands().size(); ++k) {
      commands32[i * fast32.commands().size() + k] = fast32.commands()[k];
      max_command = std::max(max_command, double(std::abs(fast32.commands()[k] - fast8.commands()[k])));
    }
  }
  const double n = static_cast<double>(valid.size);
  const double agreement = options_agree / n, acc32 = sign32 / n, acc8 = sign8 / n;
  char figures[300];
  std::snprintf(figures, sizeof figures,
                "valid samples %lld: option agreement %.4f, sign accuracy fp32 %.4f int8 %.4f, max |dp_sign| %.3g, "
                "max |dcommand| %.3g; files %zu / %zu bytes",
                static_cast<long long>(valid.size), agreement, acc32, acc8, max_sign_p, max_command, fp32_summary.bytes,
                int8_summary.bytes);
  std::printf("%s\n", figures);
  RecordProperty("int8_vs_fp32", figures);
  EXPECT_GE(agreement, 0.99) << figures;
  EXPECT_LE(std::abs(acc32 - acc8), 0.01) << figures;
  std::snprintf(figures, sizeof figures,
                "OpenCV DNN vs native fp32: max |dp_sign| %.3g, max |dcommand| %.3g, same option %d / %lld", dnn_sign_p,
                dnn_command, dnn_options_agree, static_cast<long long>(valid.size));
  std::printf("%s\n", figures);
  RecordProperty("onnx_vs_fp32", figures);
  EXPECT_LE(dnn_sign_p, 1e-4) << figures;
  EXPECT_LE(dnn_command, 1e-4) << figures;
  EXPECT_EQ(dnn_options_agree, valid.size) << figures;

  // fp32 against libtorch on the same split, batched.
  trainer::LoadedPolicy loaded = trainer::LoadPolicyCheckpoint(run);
  torch::NoGradGuard no_grad;
  const int64_t h = valid.height, w = valid.width;
  torch::Tensor rgb = torch::from_blob(const_cast<uint8_t*>(valid.rgb.data()), {valid.size, h, w, 3}, torch::kUInt8);
  torch::Tensor depth =
      torch::from_blob(const_cast<uint16_t*>(valid.depth_mm.data()), {valid.size, 1, h, w}, torch::kInt16)
          .to(torch::kInt32)
          .bitwise_and(0xffff)
          .to(torch::kFloat32);
  const torch::Tensor x =
      torch::cat({rgb.permute({0, 3, 1, 2}).to(torch::kFloat32) / 255.0, depth.clamp_max(2000.0) / 2000.0}, 1);
  const torch::Tensor instr =
      torch::from_blob(const_cast<int32_t*>(valid.instruction.data()), {valid.size, 16}, torch::kInt32);
  const torch::Tensor pr = torch::from_blob(const_cast<float*>(valid.proprio.data()), {valid.size, 14});
  const trainer::SlowOutputs s = loaded.model->SlowPart(x, instr, pr);
  const trainer::FastOutputs f = loaded.model->FastPart(s.tokens, s.z, s.intent_logits, s.g, pr);
  const torch::Tensor dp = (torch::from_blob(sign_p32.data(), {valid.size, 3}) - s.sign_probs).abs().max();
  const torch::Tensor dc = (torch::from_blob(commands32.data(), f.commands.sizes()) - f.commands).abs().max();
  EXPECT_LE(dp.item<double>(), 1e-4);
  EXPECT_LE(dc.item<double>(), 1e-4);
  std::printf("fp32 vs libtorch: max |dp_sign| %.3g, max |dcommand| %.3g\n", dp.item<double>(), dc.item<double>());
}

TEST(Int8Export, CalibrationOnAnotherDatasetIsRefused) {
  test_support::TempDir dir("policy-int8-other");
  fs::path dataset;
  // A checkpoint whose config names another dataset hash than the file's.
  trainer::ModelConfig config;
  config.variant = trainer::Variant::kFull;
  config.width = 0.25;
  config.image_height = config.image_width = 48;
  config.vocab_size = 64;
  config.action_chunk = 5;
  for (int i = 0; i < kProprioSize; ++i) config.proprio_std[i] = 1.0f;
  config.command_scale = {1, 1, 1, 1, 1, 1};
  config.dataset_hash = "not-the-smoke-set";
  const fs::path ckpt = dir.path() / "run" / "checkpoints" / "000001";
  fs::create_directories(ckpt / "model");
  torch::manual_seed(1);
  trainer::PolicyModel model = trainer::MakePolicyModel(config);
  trainer::WriteModelConfig(ckpt / "model" / "config.json", config);
  trainer::SavePolicyWeights(*model, ckpt / "model" / "weights.pt");
  dataset = dir.path() / "smoke.h5";
  const auto r =
      test_support::RunProcess({SEEREACH_BIN, "dataset", "build", "--config",
                                (kSource / "experiments" / "smoke-dataset.yaml").string(), "--out", dataset.string()},
                               "");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  policy_export::ExportModelOptions options;
  options.checkpoint = ckpt;
  options.out_dir = dir.path() / "int8";
  options.int8 = true;
  // No training state: the dataset must be named.
  EXPECT_THROW(policy_export::ExportModel(options), UsageError);
  options.calibration_dataset = dataset;
  try {
    policy_export::ExportModel(options);
    ADD_FAILURE() << "exported";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("config_hash"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("not-the-smoke-set"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(dir.path() / "int8"));
}

}  // namespace
}  // namespace seereach::policy
