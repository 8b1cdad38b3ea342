// The ONNX export: both graphs of every variant pass python3-onnx's checker
// and strict shape inference (Debian's /usr/bin/python3, not seereach's
// code), and OpenCV's DNN module running them agrees with the native
// runtime, which is itself at parity with libtorch (export_parity_test).

#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "policy/runtime.h"
#include "policy_export/export_model.h"
#include "policy_export/onnx_export.h"
#include "policy_export/opencv_dnn_policy.h"
#include "tests/policy/reference_model.h"
#include "tests/policy/trainer_checkpoint.h"
#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"

namespace seereach::policy {
namespace {

namespace fs = std::filesystem;

int Argmax(const float* x, int n) {
  int best = 0;
  for (int i = 1; i < n; ++i) {
    if (x[i] > x[best]) best = i;
  }
  return best;
}

struct Delta {
  double tokens = 0, z = 0, sign_p = 0, g = 0, option_p = 0, commands = 0;
  int argmax_same = 0, n = 0;
};

void Max(double* m, const float* a, const float* b, size_t n) {
  for (size_t i = 0; i < n; ++i) *m = std::max(*m, double(std::abs(a[i] - b[i])));
}

// OpenCV DNN on DIR's graphs against the native fp32 file, on random inputs.
Delta CompareOnRandomInputs(const fs::path& onnx_dir, const fs::path& native, int n) {
  auto model = PolicyModel::Load(native);
  const ModelConfig& c = model->config();
  SlowBranch slow(model);
  FastBranch fast(model);
  policy_export::OpenCvDnnPolicy dnn(onnx_dir, c);
  Delta d;
  d.n = n;
  for (int i = 0; i < n; ++i) {
    const auto in = test::MakeInputs(c, 700 + i, i % 7);  // i % 7 == 0: an all-pad instruction
    const auto in2 = test::MakeInputs(c, 900 + i);
    EXPECT_EQ(slow.Run(in.rgbd.data(), in.instruction.data(), in.proprio.data()), RunStatus::kOk);
    EXPECT_EQ(fast.Run(slow.features(), slow.g(), in2.proprio.data()), RunStatus::kOk);
    dnn.RunSlow(in.rgbd.data(), in.instruction.data(), in.proprio.data());
    dnn.RunFast(in2.proprio.data());
    Max(&d.tokens, slow.tokens().data(), dnn.tokens().data(), slow.tokens().size());
    Max(&d.z, slow.z().data(), dnn.z().data(), slow.z().size());
    Max(&d.sign_p, slow.sign_probabilities().data(), dnn.sign_probabilities().data(), 3);
    d.g = std::max(d.g, double(std::abs(slow.g() - dnn.g())));
    Max(&d.option_p, fast.option_probabilities().data(), dnn.option_probabilities().data(), kNumOptions);
    Max(&d.commands, fast.commands().data(), dnn.commands().data(), fast.commands().size());
    d.argmax_same +=
        Argmax(fast.option_logits().data(), kNumOptions) == Argmax(dnn.option_logits().data(), kNumOptions);
  }
  return d;
}

struct Case {
  trainer::Variant variant;
  double width;
};
class OnnxExport : public ::testing::TestWithParam<Case> {};

TEST_P(OnnxExport, PythonOnnxChecksBothGraphsAndOpenCvDnnMatchesTheRuntime) {
  test_support::TempDir dir("policy-onnx");
  const fs::path ckpt =
      test::WriteCheckpoint(dir.path() / "run", test::TrainerConfig(GetParam().variant, GetParam().width), 17);
  policy_export::ExportModelOptions options;
  options.checkpoint = ckpt;
  options.out_dir = dir.path() / "native";
  const auto native = policy_export::ExportModel(options);
  options.out_dir = dir.path() / "onnx";
  options.format = policy_export::ExportFormat::kOnnx;
  const auto onnx = policy_export::ExportModel(options);
  ASSERT_EQ(onnx.files.size(), 2u);
  const std::string slow = (dir.path() / "onnx" / "slow.onnx").string(),
                    fast = (dir.path() / "onnx" / "fast.onnx").string();
  ASSERT_TRUE(fs::is_regular_file(slow));
  ASSERT_TRUE(fs::is_regular_file(fast));

  const auto r = test_support::RunProcess(
      {SEEREACH_DEBIAN_PYTHON, SEEREACH_SOURCE_DIR "/tests/policy/check_onnx.py", slow, fast}, "");
  EXPECT_EQ(r.exit_code, 0) << r.stdout_text << r.stderr_text;
  EXPECT_NE(r.stdout_text.find("slow.onnx: ok (IR 7, opset 13"), std::string::npos) << r.stdout_text;
  EXPECT_NE(r.stdout_text.find("fast.onnx: ok (IR 7, opset 13"), std::string::npos) << r.stdout_text;

  const Delta d = CompareOnRandomInputs(dir.path() / "onnx", native.file, 24);
  EXPECT_LE(d.tokens, 1e-4);
  EXPECT_LE(d.z, 1e-4);
  EXPECT_LE(d.sign_p, 1e-4);
  EXPECT_LE(d.g, 1e-4);
  EXPECT_LE(d.option_p, 1e-4);
  EXPECT_LE(d.commands, 1e-4);
  EXPECT_EQ(d.argmax_same, d.n);
  char figures[200];
  std::snprintf(figures, sizeof figures, "tokens %.3g, z %.3g, sign_p %.3g, g %.3g, option_p %.3g, commands %.3g",
                d.tokens, d.z, d.sign_p, d.g, d.option_p, d.commands);
  RecordProperty("opencv_dnn_vs_native_max_abs_delta", figures);
  std::printf("OpenCV DNN vs native: %s\n", figures);
}

INSTANTIATE_TEST_SUITE_P(Variants, OnnxExport,
                         ::testing::Values(Case{trainer::Variant::kFull, 1.0}, Case{trainer::Variant::kFull, 0.25},
                                           Case{trainer::Variant::kNoGate, 0.5},
                                           Case{trainer::Variant::kNoSignHead, 0.5},
                                           Case{trainer::Variant::kRegression, 0.5},
                                           Case{trainer::Variant::kPresence, 0.5}));

TEST(Onnx, InstructionWeightsGiveTheMaskedMean) {
  const int32_t ids[kInstructionLength] = {3, 5, 3, 0, 0, 7, 0};
  std::vector<float> w(10, -1.0f);
  policy_export::InstructionWeights(ids, 10, w.data());
  EXPECT_EQ(w[0], 0.0f);
  EXPECT_FLOAT_EQ(w[3], 0.5f);
  EXPECT_FLOAT_EQ(w[5], 0.25f);
  EXPECT_FLOAT_EQ(w[7], 0.25f);
  EXPECT_EQ(w[1], 0.0f);
  const int32_t pads[kInstructionLength] = {0};
  policy_export::InstructionWeights(pads, 10, w.data());
  for (float v : w) EXPECT_EQ(v, 0.0f);
}

TEST(Onnx, CheckerRefusesABrokenGraph) {
  test_support::TempDir dir("policy-onnx-bad");
  const fs::path ckpt =
      test::WriteCheckpoint(dir.path() / "run", test::TrainerConfig(trainer::Variant::kFull, 0.25), 2);
  policy_export::ExportModelOptions options;
  options.checkpoint = ckpt;
  options.out_dir = dir.path() / "onnx";
  options.format = policy_export::ExportFormat::kOnnx;
  policy_export::ExportModel(options);
  std::string bytes = ReadFileBytes(dir.path() / "onnx" / "fast.onnx");
  EXPECT_EQ(policy_export::CheckOnnx(bytes), "");
  EXPECT_NE(policy_export::CheckOnnx(bytes.substr(0, bytes.size() / 2)), "");
  // A node reading a value nothing produces.
  const size_t at = bytes.find("base.attention");
  ASSERT_NE(at, std::string::npos);
  bytes.replace(at, std::string("base.attention").size(), "base.attentioM");
  EXPECT_NE(policy_export::CheckOnnx(bytes), "");
}

}  // namespace
}  // namespace seereach::policy
