// The fp32 runtime against the naive double-precision reference of the
// model contract, on random weights, for every variant and a few widths and
// image sizes.

#include <cmath>
#include <cstring>

#include <gtest/gtest.h>

#include "policy/runtime.h"
#include "tests/policy/reference_model.h"
#include "tests/support/temp_dir.h"

namespace seereach::policy {
namespace {

struct Case {
  Variant variant;
  double width;
  int h, w;
};

class RuntimeVsReference : public ::testing::TestWithParam<Case> {};

double MaxAbsDiff(const float* a, const std::vector<double>& b) {
  double m = 0;
  for (size_t i = 0; i < b.size(); ++i) m = std::max(m, std::abs(double(a[i]) - b[i]));
  return m;
}

void CheckAgainstReference(const Case& p);

TEST_P(RuntimeVsReference, SlowAndFastMatchTheContract) { CheckAgainstReference(GetParam()); }

// The same through the narrower kernels a CPU without AVX-512 (AVX2 + FMA)
// or without AVX2 (the portable Eigen path) runs; the test above took the
// widest this CPU has.
TEST_P(RuntimeVsReference, Avx2PathMatchesTheContractToo) {
  if (CpuKernels() < KernelIsa::kAvx2) GTEST_SKIP() << "this CPU has no AVX2 + FMA";
  LimitKernels(KernelIsa::kAvx2);
  CheckAgainstReference(GetParam());
  LimitKernels(KernelIsa::kAvx512);
}

TEST_P(RuntimeVsReference, PortablePathMatchesTheContractToo) {
  LimitKernels(KernelIsa::kPortable);
  CheckAgainstReference(GetParam());
  LimitKernels(KernelIsa::kAvx512);
}

void CheckAgainstReference(const Case& p) {
  const ModelConfig config = test::SmallConfig(p.variant, p.width, p.h, p.w);
  const auto tensors = test::RandomTensors(config, 11);
  test_support::TempDir dir("policy-runtime");
  const auto path = dir.path() / "m.srm";
  WriteModelFile(path, config, tensors);
  auto model = PolicyModel::Load(path);
  SlowBranch slow(model);
  FastBranch fast(model);
  const test::ReferenceModel ref(config, tensors);
  for (uint64_t seed = 1; seed <= 3; ++seed) {
    const auto in =
        test::MakeInputs(config, seed, static_cast<int>(seed * 3) % 7);  // seed 3 -> 2 words, 2 -> 6, 1 -> 3
    ASSERT_EQ(slow.Run(in.rgbd.data(), in.instruction.data(), in.proprio.data()), RunStatus::kOk);
    test::Reference r;
    ref.Slow(in.rgbd.data(), in.instruction.data(), in.proprio.data(), &r);
    EXPECT_LT(MaxAbsDiff(slow.tokens().data(), r.tokens), 1e-4);
    EXPECT_LT(MaxAbsDiff(slow.z().data(), r.z), 1e-4);
    EXPECT_LT(MaxAbsDiff(slow.intent_logits().data(), r.intent), 1e-4);
    ASSERT_EQ(slow.sign_logits().size(), r.sign_logits.size());
    EXPECT_LT(MaxAbsDiff(slow.sign_logits().data(), r.sign_logits), 1e-4);
    EXPECT_NEAR(slow.g(), r.g, 1e-5);
    if (p.variant == Variant::kFull || p.variant == Variant::kNoGate) {
      const auto prob = test::ReferenceModel::Softmax(r.sign_logits);
      for (int i = 0; i < 3; ++i) EXPECT_NEAR(slow.sign_probabilities()[i], prob[i], 1e-5);
    }
    // The fast part on fresh proprioception, with the slow g and with an override.
    const auto in2 = test::MakeInputs(config, seed + 100);
    for (double g : {double(slow.g()), 0.0, -0.7}) {
      ASSERT_EQ(fast.Run(slow.features(), static_cast<float>(g), in2.proprio.data()), RunStatus::kOk);
      ref.Fast(in2.proprio.data(), g, &r);
      EXPECT_LT(MaxAbsDiff(fast.option_logits().data(), r.option_logits), 1e-4);
      EXPECT_LT(MaxAbsDiff(fast.commands().data(), r.commands), 1e-4);
      const auto p_ref = test::ReferenceModel::Softmax(r.option_logits);
      double sum = 0;
      for (int o = 0; o < kNumOptions; ++o) {
        EXPECT_NEAR(fast.option_probabilities()[o], p_ref[o], 1e-5);
        sum += fast.option_probabilities()[o];
      }
      EXPECT_NEAR(sum, 1.0, 1e-5);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Variants, RuntimeVsReference,
                         ::testing::Values(Case{Variant::kFull, 0.5, 32, 48}, Case{Variant::kFull, 1.0, 96, 96},
                                           Case{Variant::kFull, 0.25, 16, 16}, Case{Variant::kNoGate, 0.5, 32, 32},
                                           Case{Variant::kNoSignHead, 0.5, 48, 32},
                                           Case{Variant::kRegression, 0.5, 32, 32},
                                           Case{Variant::kPresence, 2.0, 32, 32}));

TEST(Runtime, GateShiftsOptionLogitsByGTimesW) {
  // option_logits(g) - option_logits(0) = g * gate.w, exactly the contract's gate.
  const ModelConfig config = test::SmallConfig();
  const auto tensors = test::RandomTensors(config, 5);
  auto model = std::make_shared<const PolicyModel>(ModelFile::Open([&] {
    static test_support::TempDir dir("policy-gate");
    WriteModelFile(dir.path() / "m.srm", config, tensors);
    return dir.path() / "m.srm";
  }()));
  SlowBranch slow(model);
  FastBranch fast(model);
  const auto in = test::MakeInputs(config, 3);
  ASSERT_EQ(slow.Run(in.rgbd.data(), in.instruction.data(), in.proprio.data()), RunStatus::kOk);
  ASSERT_EQ(fast.Run(slow.features(), 0.0f, in.proprio.data()), RunStatus::kOk);
  const auto at0 = fast.option_logits();
  ASSERT_EQ(fast.Run(slow.features(), 0.8f, in.proprio.data()), RunStatus::kOk);
  const float* gate = model->file().tensor("gate.w").f32();
  for (int o = 0; o < kNumOptions; ++o) EXPECT_NEAR(fast.option_logits()[o] - at0[o], 0.8f * gate[o], 1e-5);
}

TEST(Runtime, NonFiniteAndOutOfRangeInputsAreFlaggedNotRun) {
  const ModelConfig config = test::SmallConfig();
  test_support::TempDir dir("policy-nan");
  WriteModelFile(dir.path() / "m.srm", config, test::RandomTensors(config, 5));
  auto model = PolicyModel::Load(dir.path() / "m.srm");
  SlowBranch slow(model);
  FastBranch fast(model);
  auto in = test::MakeInputs(config, 3);
  ASSERT_EQ(slow.Run(in.rgbd.data(), in.instruction.data(), in.proprio.data()), RunStatus::kOk);
  const std::vector<float> z_before = slow.z();
  auto bad = in;
  bad.rgbd[17] = std::nanf("");
  EXPECT_EQ(slow.Run(bad.rgbd.data(), bad.instruction.data(), bad.proprio.data()), RunStatus::kNonFiniteInput);
  EXPECT_EQ(slow.z(), z_before);
  bad = in;
  bad.proprio[4] = INFINITY;
  EXPECT_EQ(slow.Run(bad.rgbd.data(), bad.instruction.data(), bad.proprio.data()), RunStatus::kNonFiniteInput);
  EXPECT_EQ(fast.Run(slow.features(), 0.0f, bad.proprio.data()), RunStatus::kNonFiniteInput);
  EXPECT_EQ(fast.Run(slow.features(), std::nanf(""), in.proprio.data()), RunStatus::kNonFiniteInput);
  bad = in;
  bad.instruction[2] = config.vocab_size;
  EXPECT_EQ(slow.Run(bad.rgbd.data(), bad.instruction.data(), bad.proprio.data()), RunStatus::kBadToken);
  bad.instruction[2] = -1;
  EXPECT_EQ(slow.Run(bad.rgbd.data(), bad.instruction.data(), bad.proprio.data()), RunStatus::kBadToken);
}

TEST(Runtime, FillRgbdScalesAndClampsDepth) {
  const int h = 2, w = 3;
  const std::vector<uint8_t> rgb = {0, 255, 51, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15};
  const std::vector<uint16_t> depth = {0, 1000, 2000, 3000, 500, 65535};
  std::vector<float> out(4 * h * w);
  FillRgbd(rgb.data(), depth.data(), h, w, out.data());
  EXPECT_FLOAT_EQ(out[0], 0.0f);                 // R of pixel 0
  EXPECT_FLOAT_EQ(out[6 + 0], 1.0f);             // G of pixel 0
  EXPECT_FLOAT_EQ(out[12 + 0], 51.0f / 255.0f);  // B of pixel 0
  const float d_expect[6] = {0.0f, 0.5f, 1.0f, 1.0f, 0.25f, 1.0f};
  for (int i = 0; i < 6; ++i) EXPECT_FLOAT_EQ(out[18 + i], d_expect[i]);
}

TEST(Runtime, FlopsOfTheDefaultModel) {
  // Closed form for w = 1 at 96 x 96: c = 16, D = 64, T = 36, K = 4.
  ModelConfig c = test::SmallConfig(Variant::kFull, 1.0, 96, 96);
  const double conv = 2.0 * 9 * (16 * 4 * 48 * 48 + 32 * 16 * 24 * 24 + 64 * 32 * 12 * 12 + 64 * 64 * 6 * 6);
  const double rest = 2.0 * (36 * 64 * 64 + 64 * 64 + 14 * 64 + 64 * 64 + 3 * 64 * 64 + 64 * 8 + 64 * 64 + 64 * 3);
  EXPECT_DOUBLE_EQ(CountFlops(c).slow, conv + rest);
}

}  // namespace
}  // namespace seereach::policy
