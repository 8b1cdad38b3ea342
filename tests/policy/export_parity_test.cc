// Export parity: a randomly initialised libtorch policy (trainer/) saved as a
// checkpoint, exported to the native file and run by the runtime, against
// libtorch's own SlowPart / FastPart on the same inputs.

#include <cmath>
#include <cstdio>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/json.h"
#include "policy/runtime.h"
#include "policy_export/export_model.h"
#include "tests/policy/trainer_checkpoint.h"
#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"
#include "trainer/policy_model.h"

namespace seereach::policy {
namespace {

namespace fs = std::filesystem;

using test::TrainerConfig;
using test::WriteCheckpoint;

struct Parity {
  double sign_p = 0, commands = 0, g = 0, option_p = 0;
  int argmax_same = 0, n = 0;
};

Parity Compare(const fs::path& checkpoint, const fs::path& model_file, int n) {
  trainer::LoadedPolicy loaded = trainer::LoadPolicyCheckpoint(checkpoint);
  const trainer::ModelConfig& c = loaded.config;
  torch::manual_seed(99);
  const torch::Tensor rgbd = torch::rand({n, 4, c.image_height, c.image_width});
  torch::Tensor instruction = torch::randint(1, c.vocab_size, {n, kInstructionLength}, torch::kInt64);
  instruction.narrow(1, 6, kInstructionLength - 6).zero_();  // pads after six words
  instruction[0].zero_();                                    // one all-pad instruction
  const torch::Tensor proprio = torch::randn({n, kProprioSize}) * 2.0;
  const torch::Tensor proprio_fast = torch::randn({n, kProprioSize}) * 2.0;
  torch::NoGradGuard no_grad;
  const trainer::SlowOutputs s = loaded.model->SlowPart(rgbd, instruction, proprio);
  const trainer::FastOutputs f = loaded.model->FastPart(s.tokens, s.z, s.intent_logits, s.g, proprio_fast);
  const torch::Tensor option_p = torch::softmax(f.option_logits, 1);

  auto model = PolicyModel::Load(model_file);
  SlowBranch slow(model);
  FastBranch fast(model);
  Parity p;
  p.n = n;
  const torch::Tensor instr32 = instruction.to(torch::kInt32).contiguous();
  for (int i = 0; i < n; ++i) {
    const torch::Tensor x = rgbd[i].contiguous(), pr = proprio[i].contiguous(), pf = proprio_fast[i].contiguous();
    EXPECT_EQ(slow.Run(x.data_ptr<float>(), instr32[i].data_ptr<int32_t>(), pr.data_ptr<float>()), RunStatus::kOk);
    EXPECT_EQ(fast.Run(slow.features(), slow.g(), pf.data_ptr<float>()), RunStatus::kOk);
    p.g = std::max(p.g, std::abs(double(slow.g()) - s.g[i].item<double>()));
    if (s.sign_probs.defined()) {
      for (int k = 0; k < 3; ++k) {
        p.sign_p =
            std::max(p.sign_p, std::abs(double(slow.sign_probabilities()[k]) - s.sign_probs[i][k].item<double>()));
      }
    }
    for (int k = 0; k < 6 * c.action_chunk; ++k) {
      p.commands = std::max(p.commands, std::abs(double(fast.commands()[k]) - f.commands[i][k].item<double>()));
    }
    int best = 0;
    for (int o = 0; o < kNumOptions; ++o) {
      p.option_p =
          std::max(p.option_p, std::abs(double(fast.option_probabilities()[o]) - option_p[i][o].item<double>()));
      if (fast.option_logits()[o] > fast.option_logits()[best]) best = o;
    }
    p.argmax_same += best == f.option_logits[i].argmax().item<int64_t>();
  }
  return p;
}

struct Case {
  trainer::Variant variant;
  double width;
};
class ExportParity : public ::testing::TestWithParam<Case> {};

TEST_P(ExportParity, NativeFp32MatchesLibtorch) {
  test_support::TempDir dir("policy-parity");
  const fs::path ckpt = WriteCheckpoint(dir.path() / "run", TrainerConfig(GetParam().variant, GetParam().width), 7);
  policy_export::ExportModelOptions options;
  options.checkpoint = ckpt;
  options.out_dir = dir.path() / "export";
  const auto summary = policy_export::ExportModel(options);
  ASSERT_TRUE(fs::is_regular_file(dir.path() / "export" / "model.srm"));
  EXPECT_EQ(summary.bytes, fs::file_size(dir.path() / "export" / "model.srm"));
  const Parity p = Compare(ckpt, summary.file, 48);
  EXPECT_LE(p.sign_p, 1e-4);
  EXPECT_LE(p.commands, 1e-4);
  EXPECT_LE(p.g, 1e-4);
  EXPECT_LE(p.option_p, 1e-4);
  EXPECT_EQ(p.argmax_same, p.n);
  char figures[160];
  std::snprintf(figures, sizeof figures, "sign_p %.3g, g %.3g, option_p %.3g, commands %.3g", p.sign_p, p.g, p.option_p,
                p.commands);
  RecordProperty("max_abs_delta", figures);
}

INSTANTIATE_TEST_SUITE_P(Variants, ExportParity,
                         ::testing::Values(Case{trainer::Variant::kFull, 1.0}, Case{trainer::Variant::kFull, 0.25},
                                           Case{trainer::Variant::kNoGate, 0.5},
                                           Case{trainer::Variant::kNoSignHead, 0.5},
                                           Case{trainer::Variant::kRegression, 0.5},
                                           Case{trainer::Variant::kPresence, 0.5}));

TEST(Export, RunDirResolvesThroughLastAndRefusesAnExistingOut) {
  test_support::TempDir dir("policy-export");
  WriteCheckpoint(dir.path() / "run", TrainerConfig(trainer::Variant::kFull, 0.25), 3);
  fs::create_directory_symlink("000010", dir.path() / "run" / "checkpoints" / "last");
  policy_export::ExportModelOptions options;
  options.checkpoint = dir.path() / "run";
  options.out_dir = dir.path() / "export";
  EXPECT_NO_THROW(policy_export::ExportModel(options));
  EXPECT_ANY_THROW(policy_export::ExportModel(options));  // --out exists, no --overwrite
  options.overwrite = true;
  EXPECT_NO_THROW(policy_export::ExportModel(options));
}

TEST(Export, NotACheckpointIsAnInputError) {
  test_support::TempDir dir("policy-export-bad");
  policy_export::ExportModelOptions options;
  options.checkpoint = dir.path();
  options.out_dir = dir.path() / "export";
  EXPECT_THROW(policy_export::ExportModel(options), InputError);
  EXPECT_FALSE(fs::exists(dir.path() / "export"));
}

// The commands end to end: export, bench (its JSON validates), harvest.
TEST(PolicyCli, ExportBenchAndHarvestRunTheExportedModel) {
  test_support::TempDir dir("policy-cli");
  trainer::ModelConfig config = TrainerConfig(trainer::Variant::kFull, 0.25);
  config.image_height = config.image_width = 32;
  config.vocab_size = 64;
  const fs::path ckpt = WriteCheckpoint(dir.path() / "run", config, 5);
  const std::string out = (dir.path() / "exported").string();
  auto run = [](std::vector<std::string> args) {
    args.insert(args.begin(), SEEREACH_BIN);
    return test_support::RunProcess(args, "");
  };
  auto r = run({"export", "model", ckpt.string(), "--format", "native", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const std::string model = out + "/model.srm";
  ASSERT_TRUE(fs::is_regular_file(model));
  r = run({"export", "model", ckpt.string(), "--format", "onnx", "--int8", "--out", out + "2"});
  EXPECT_EQ(r.exit_code, 2) << r.stderr_text;  // int8 is a native-file format
  EXPECT_FALSE(fs::exists(out + "2"));

  const std::string json = (dir.path() / "bench.json").string();
  r = run({"policy", "bench", model, "--load", "--load-threads", "1", "--slow-iterations", "3", "--fast-iterations",
           "5", "--host-peak-gflops", "30", "--json", json});
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const Json j = ReadJsonFile(json);
  EXPECT_TRUE(ValidateJsonSchema(j, "policy_bench.schema.json", json).empty());
  EXPECT_EQ(j["idle"]["slow"]["runs"], 3);
  EXPECT_EQ(j["loaded"]["fast"]["runs"], 5);
  EXPECT_TRUE(j.contains("orin_nx_estimate"));
  // Side by side: the same file twice and its ONNX graphs through OpenCV DNN.
  r = run({"export", "model", ckpt.string(), "--format", "onnx", "--out", out + "-onnx"});
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const std::string json2 = (dir.path() / "bench2.json").string();
  r = run({"policy", "bench", model, "--compare", model, "--onnx", out + "-onnx", "--slow-iterations", "2",
           "--fast-iterations", "3", "--json", json2});
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_NE(r.stdout_text.find("side by side"), std::string::npos) << r.stdout_text;
  const Json j2 = ReadJsonFile(json2);
  EXPECT_TRUE(ValidateJsonSchema(j2, "policy_bench.schema.json", json2).empty()) << j2.dump();
  ASSERT_EQ(j2["compare"].size(), 3u);
  EXPECT_EQ(j2["compare"][2]["label"], "OpenCV DNN (ONNX)");
  EXPECT_EQ(j2["compare"][2]["idle"]["fast"]["runs"], 3);
  // A damaged graph is an input error naming the file.
  const fs::path damaged = dir.path() / "damaged-onnx";
  fs::copy(out + "-onnx", damaged);
  std::ofstream(damaged / "slow.onnx", std::ios::binary | std::ios::trunc) << "not a protobuf";
  r = run({"policy", "bench", model, "--onnx", damaged.string(), "--slow-iterations", "1", "--fast-iterations", "1"});
  EXPECT_EQ(r.exit_code, 1) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find((damaged / "slow.onnx").string() + ": not a readable ONNX model"), std::string::npos)
      << r.stderr_text;

  r = run({"harvest", "--policy", model, "--image-size", "32", "--episodes", "2", "--svg", "0", "--out",
           (dir.path() / "harvest").string()});
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const std::string episodes = ReadFileBytes(dir.path() / "harvest" / "episodes.jsonl");
  EXPECT_NE(episodes.find("model:model.srm"), std::string::npos) << episodes.substr(0, 300);
  // The default 96 x 96 camera does not fit a 32 x 32 model: an input error naming the file.
  r = run({"harvest", "--policy", model, "--episodes", "1", "--out", (dir.path() / "h2").string()});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.stderr_text.find(model), std::string::npos) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("the model takes 32x32 images; --image-size is 96"), std::string::npos) << r.stderr_text;
  EXPECT_FALSE(fs::exists(dir.path() / "h2"));
}

}  // namespace
}  // namespace seereach::policy
