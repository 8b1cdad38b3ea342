// The int8 path without libtorch: the quantizer against its closed form,
// the int8 kernels against the double-precision reference run as simulated
// quantization (dequantized weights, inputs rounded to their grid), and the
// version-2 file layout.

#include <cmath>
#include <cstring>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "policy/quantize.h"
#include "policy/runtime.h"
#include "tests/policy/reference_model.h"
#include "tests/support/temp_dir.h"

namespace seereach::policy {
namespace {

using ::testing::HasSubstr;

double MaxAbsDiff(const float* a, const std::vector<double>& b) {
  double m = 0;
  for (size_t i = 0; i < b.size(); ++i) m = std::max(m, std::abs(double(a[i]) - b[i]));
  return m;
}

// An int8 model of `config`: random fp32 weights, calibrated on random inputs.
struct Int8Model {
  std::vector<TensorToWrite> fp32, int8;
};
Int8Model MakeInt8Model(const ModelConfig& config, uint64_t seed, const std::filesystem::path& dir) {
  Int8Model m;
  m.fp32 = test::RandomTensors(config, seed);
  WriteModelFile(dir / "fp32.srm", config, m.fp32);
  auto model = PolicyModel::Load(dir / "fp32.srm");
  const ActivationRanges ranges = CalibrateRanges(model, 6, [&](int i, CalibrationSample* s) {
    const auto in = test::MakeInputs(config, 500 + i, 2 + i);
    s->rgbd = in.rgbd;
    s->instruction = in.instruction;
    s->proprio = in.proprio;
  });
  m.int8 = QuantizeTensors(config, m.fp32, *model, ranges);
  return m;
}

TEST(Int8, QuantizerIsSymmetricPerOutputChannel) {
  const ModelConfig config = test::SmallConfig(Variant::kNoSignHead, 0.25, 16, 16);
  test_support::TempDir dir("policy-int8-quant");
  Int8Model m = MakeInt8Model(config, 4, dir.path());
  std::map<std::string, const TensorToWrite*> by_name;
  for (const auto& t : m.int8) by_name[t.name] = &t;
  // intent.weight: 8 rows of D; row r's scale is max |row| / 127 and every
  // value is round(w / scale), so the row's largest |w| maps to +-127.
  const TensorToWrite* fp = nullptr;
  for (const auto& t : m.fp32) {
    if (t.name == "intent.weight") fp = &t;
  }
  ASSERT_NE(fp, nullptr);
  const TensorToWrite& q = *by_name.at("intent.weight");
  const TensorToWrite& scale = *by_name.at("intent.weight.scale");
  ASSERT_EQ(q.dtype, DType::kInt8);
  const int64_t rows = fp->shape[0], k = fp->shape[1];
  for (int64_t r = 0; r < rows; ++r) {
    double m_abs = 0;
    int peak = 0;
    for (int64_t i = 0; i < k; ++i) m_abs = std::max(m_abs, std::abs(double(fp->values[r * k + i])));
    EXPECT_FLOAT_EQ(scale.values[r], static_cast<float>(m_abs / 127.0));
    for (int64_t i = 0; i < k; ++i) {
      const double want = std::round(fp->values[r * k + i] / scale.values[r]);
      EXPECT_EQ(q.int8_values[r * k + i], static_cast<int8_t>(want));
      peak = std::max(peak, std::abs(int{q.int8_values[r * k + i]}));
    }
    EXPECT_EQ(peak, 127);
  }
  // The conv0 input is the rgbd image in [0, 1]: its scale is the largest
  // value the calibration saw, / 127.
  EXPECT_GT(by_name.at("enc.conv0.input_scale")->values[0], 0.99f / 127);
  EXPECT_LE(by_name.at("enc.conv0.input_scale")->values[0], 1.0f / 127);
  // Biases, the embedding and the gate stay fp32.
  EXPECT_EQ(by_name.at("intent.bias")->dtype, DType::kFloat32);
  EXPECT_EQ(by_name.at("enc.instr_embed.weight")->dtype, DType::kFloat32);
  EXPECT_EQ(by_name.at("gate.w")->dtype, DType::kFloat32);
}

struct Case {
  Variant variant;
  double width;
  int h, w;
};
class Int8VsReference : public ::testing::TestWithParam<Case> {};

void CheckInt8AgainstReference(const Case& p);

TEST_P(Int8VsReference, KernelsMatchSimulatedQuantization) { CheckInt8AgainstReference(GetParam()); }

// The int16 AVX2 kernels a CPU without AVX-512 VNNI runs (the test above
// took the VNNI convolutions where this CPU has them).
TEST_P(Int8VsReference, Avx2KernelsMatchToo) {
  if (CpuKernels() < KernelIsa::kAvx2) GTEST_SKIP() << "this CPU has no AVX2 + FMA";
  LimitKernels(KernelIsa::kAvx2);
  CheckInt8AgainstReference(GetParam());
  LimitKernels(KernelIsa::kAvx512);
}

// The SSE2 (or scalar) kernels a CPU without AVX2 runs.
TEST_P(Int8VsReference, PortableKernelsMatchToo) {
  LimitKernels(KernelIsa::kPortable);
  CheckInt8AgainstReference(GetParam());
  LimitKernels(KernelIsa::kAvx512);
}

// Integer sums are exact in any order: the VNNI convolutions must give the
// int16 kernels' outputs bit for bit.
TEST_P(Int8VsReference, VnniConvolutionsGiveTheInt16KernelsBits) {
  if (!CpuHasInt8DotProduct()) GTEST_SKIP() << "this CPU has no AVX-512 VNNI";
  const ModelConfig config = test::SmallConfig(GetParam().variant, GetParam().width, GetParam().h, GetParam().w);
  test_support::TempDir dir("policy-int8-vnni");
  const Int8Model m = MakeInt8Model(config, 23, dir.path());
  WriteModelFile(dir.path() / "int8.srm", config, m.int8, R"({"scheme": "test"})");
  auto model = PolicyModel::Load(dir.path() / "int8.srm");
  SlowBranch vnni(model), int16(model);
  FastBranch fast_vnni(model), fast_int16(model);
  for (uint64_t seed = 1; seed <= 3; ++seed) {
    const auto in = test::MakeInputs(config, seed, 3);
    ASSERT_EQ(vnni.Run(in.rgbd.data(), in.instruction.data(), in.proprio.data()), RunStatus::kOk);
    LimitKernels(KernelIsa::kAvx2);
    ASSERT_EQ(int16.Run(in.rgbd.data(), in.instruction.data(), in.proprio.data()), RunStatus::kOk);
    LimitKernels(KernelIsa::kAvx512);
    EXPECT_EQ(vnni.tokens(), int16.tokens());
    EXPECT_EQ(vnni.z(), int16.z());
    EXPECT_EQ(vnni.sign_logits(), int16.sign_logits());
    ASSERT_EQ(fast_vnni.Run(vnni.features(), vnni.g(), in.proprio.data()), RunStatus::kOk);
    ASSERT_EQ(fast_int16.Run(int16.features(), int16.g(), in.proprio.data()), RunStatus::kOk);
    EXPECT_EQ(fast_vnni.commands(), fast_int16.commands());
  }
}

void CheckInt8AgainstReference(const Case& p) {
  const ModelConfig config = test::SmallConfig(p.variant, p.width, p.h, p.w);
  test_support::TempDir dir("policy-int8");
  const Int8Model m = MakeInt8Model(config, 21, dir.path());
  WriteModelFile(dir.path() / "int8.srm", config, m.int8, R"({"scheme": "test"})");
  auto model = PolicyModel::Load(dir.path() / "int8.srm");
  auto fp32 = PolicyModel::Load(dir.path() / "fp32.srm");
  ASSERT_TRUE(model->quantized());
  // The reference: dequantized weights, input scales per layer.
  std::map<std::string, const TensorToWrite*> by_name;
  for (const auto& t : m.int8) by_name[t.name] = &t;
  std::vector<TensorToWrite> dequantized;
  std::map<std::string, double> input_scales;
  for (const auto& t : m.int8) {
    if (t.name.ends_with(kWeightScaleSuffix)) continue;
    if (t.name.ends_with(kInputScaleSuffix)) {
      input_scales[t.name.substr(0, t.name.size() - std::strlen(kInputScaleSuffix))] = t.values[0];
      continue;
    }
    TensorToWrite d = t;
    if (t.dtype == DType::kInt8) {
      const auto& s = by_name.at(t.name + kWeightScaleSuffix)->values;
      const size_t k = t.int8_values.size() / s.size();
      d.dtype = DType::kFloat32;
      d.values.resize(t.int8_values.size());
      for (size_t i = 0; i < d.values.size(); ++i) d.values[i] = s[i / k] * t.int8_values[i];
      d.int8_values.clear();
    }
    dequantized.push_back(std::move(d));
  }
  const test::ReferenceModel ref(config, dequantized, input_scales);
  SlowBranch slow(model), slow32(fp32);
  FastBranch fast(model), fast32(fp32);
  double quantization_effect = 0;
  for (uint64_t seed = 1; seed <= 3; ++seed) {
    const auto in = test::MakeInputs(config, seed, 3);
    ASSERT_EQ(slow.Run(in.rgbd.data(), in.instruction.data(), in.proprio.data()), RunStatus::kOk);
    ASSERT_EQ(slow32.Run(in.rgbd.data(), in.instruction.data(), in.proprio.data()), RunStatus::kOk);
    test::Reference r;
    ref.Slow(in.rgbd.data(), in.instruction.data(), in.proprio.data(), &r);
    // Float rounding of the inputs can move a value across a rounding
    // boundary of the next layer's grid: one step of that grid, not more.
    EXPECT_LT(MaxAbsDiff(slow.tokens().data(), r.tokens), 2e-3);
    EXPECT_LT(MaxAbsDiff(slow.z().data(), r.z), 2e-3);
    EXPECT_LT(MaxAbsDiff(slow.intent_logits().data(), r.intent), 2e-3);
    EXPECT_LT(MaxAbsDiff(slow.sign_logits().data(), r.sign_logits), 2e-3);
    EXPECT_NEAR(slow.g(), r.g, 2e-3);
    const auto in2 = test::MakeInputs(config, seed + 100);
    ASSERT_EQ(fast.Run(slow.features(), slow.g(), in2.proprio.data()), RunStatus::kOk);
    ASSERT_EQ(fast32.Run(slow32.features(), slow32.g(), in2.proprio.data()), RunStatus::kOk);
    ref.Fast(in2.proprio.data(), slow.g(), &r);
    EXPECT_LT(MaxAbsDiff(fast.option_logits().data(), r.option_logits), 2e-3);
    EXPECT_LT(MaxAbsDiff(fast.commands().data(), r.commands), 2e-3);
    for (size_t i = 0; i < slow.z().size(); ++i) {
      quantization_effect = std::max(quantization_effect, double(std::abs(slow.z()[i] - slow32.z()[i])));
    }
  }
  // The int8 model is not the fp32 one run again: quantization moves z.
  EXPECT_GT(quantization_effect, 1e-4);
}

INSTANTIATE_TEST_SUITE_P(Variants, Int8VsReference,
                         ::testing::Values(Case{Variant::kFull, 0.5, 32, 48}, Case{Variant::kFull, 1.0, 48, 48},
                                           Case{Variant::kNoGate, 0.25, 16, 16},
                                           Case{Variant::kNoSignHead, 0.5, 32, 32},
                                           Case{Variant::kRegression, 0.5, 32, 32},
                                           Case{Variant::kPresence, 0.5, 32, 32},
                                           // 5, 10 and 20 channels: groups of 4 with a padded tail.
                                           Case{Variant::kFull, 0.3125, 32, 32}));

TEST(Int8, FileIsVersionTwoAndCarriesItsRecord) {
  const ModelConfig config = test::SmallConfig(Variant::kFull, 0.25, 16, 16);
  test_support::TempDir dir("policy-int8-file");
  const Int8Model m = MakeInt8Model(config, 5, dir.path());
  const std::string bytes = ModelFileBytes(config, m.int8, R"({"scheme": "test"})");
  uint32_t version = 0;
  std::memcpy(&version, bytes.data() + 8, 4);
  EXPECT_EQ(version, 2u);
  WriteModelFile(dir.path() / "q.srm", config, m.int8, R"({"scheme": "test"})");
  const ModelFile f = ModelFile::Open(dir.path() / "q.srm");  // mapped: offsets aligned in memory too
  EXPECT_TRUE(f.quantized());
  EXPECT_EQ(f.quantization_json(), R"({"scheme":"test"})");
  EXPECT_EQ(f.tensor("base.fc1.weight").dtype, DType::kInt8);
  EXPECT_EQ(reinterpret_cast<uintptr_t>(f.tensor("base.fc1.weight").data) % kTensorAlignment, 0u);
  // The fp32 file stays version 1, readable by the version-1 runtime.
  const std::string fp32 = ModelFileBytes(config, m.fp32);
  std::memcpy(&version, fp32.data() + 8, 4);
  EXPECT_EQ(version, 1u);
  // A version-1 header over int8 tensors is refused.
  std::string v1 = bytes;
  const uint32_t one = 1;
  std::memcpy(v1.data() + 8, &one, 4);
  try {
    ModelFile::FromBytes(v1.data(), v1.size(), "q.srm");
    ADD_FAILURE() << "loaded";
  } catch (const ModelError& e) {
    EXPECT_THAT(e.what(), HasSubstr("header/version"));
    EXPECT_THAT(e.what(), HasSubstr("int8 tensors"));
  }
  // An int8 file needs its record, an fp32 file has none.
  EXPECT_THROW(ModelFileBytes(config, m.int8), ModelError);
  EXPECT_THROW(ModelFileBytes(config, m.fp32, R"({"scheme": "test"})"), ModelError);
  // -128 is outside the symmetric range.
  std::vector<TensorToWrite> bad = m.int8;
  for (auto& t : bad) {
    if (t.dtype == DType::kInt8) t.int8_values[0] = -128;
  }
  EXPECT_THROW(ModelFileBytes(config, bad, R"({"scheme": "test"})"), ModelError);
}

TEST(Int8, ScalesMustBePositive) {
  const ModelConfig config = test::SmallConfig(Variant::kFull, 0.25, 16, 16);
  test_support::TempDir dir("policy-int8-scale");
  Int8Model m = MakeInt8Model(config, 6, dir.path());
  for (auto& t : m.int8) {
    if (t.name == "enc.fuse.input_scale") t.values[0] = 0.0f;
  }
  const std::string bytes = ModelFileBytes(config, m.int8, R"({"scheme": "test"})");
  try {
    ModelFile::FromBytes(bytes.data(), bytes.size(), "q.srm");
    ADD_FAILURE() << "loaded";
  } catch (const ModelError& e) {
    EXPECT_THAT(e.what(), HasSubstr("tensor enc.fuse.input_scale"));
    EXPECT_THAT(e.what(), HasSubstr("must be > 0"));
  }
}

}  // namespace
}  // namespace seereach::policy
