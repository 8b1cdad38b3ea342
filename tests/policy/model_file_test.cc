// The native model file: round trip, layout invariants, and refusal of
// truncated, foreign, newer-version and contract-violating files.

#include <cstring>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "policy/model_file.h"
#include "tests/policy/reference_model.h"
#include "tests/support/temp_dir.h"

namespace seereach::policy {
namespace {

using ::testing::HasSubstr;

std::string Bytes(const ModelConfig& c, uint64_t seed = 1) { return ModelFileBytes(c, test::RandomTensors(c, seed)); }

// The error message of loading `bytes`, or "" if it loads.
std::string LoadError(const std::string& bytes) {
  try {
    ModelFile::FromBytes(bytes.data(), bytes.size(), "m.srm");
  } catch (const ModelError& e) {
    return e.what();
  }
  return "";
}

template <typename T>
void Put(std::string* b, size_t at, T v) {
  std::memcpy(b->data() + at, &v, sizeof(T));
}
template <typename T>
T Get(const std::string& b, size_t at) {
  T v;
  std::memcpy(&v, b.data() + at, sizeof(T));
  return v;
}

TEST(ModelFile, RoundTripKeepsConfigAndEveryTensorBitExact) {
  const ModelConfig c = test::SmallConfig(Variant::kRegression);
  const auto tensors = test::RandomTensors(c, 3);
  test_support::TempDir dir("policy-file");
  WriteModelFile(dir.path() / "m.srm", c, tensors);
  const ModelFile f = ModelFile::Open(dir.path() / "m.srm");
  EXPECT_EQ(f.config().variant, Variant::kRegression);
  EXPECT_EQ(f.config().width, c.width);
  EXPECT_EQ(f.config().image_width, c.image_width);
  EXPECT_EQ(f.config().proprio_std, c.proprio_std);
  EXPECT_EQ(f.config().command_scale, c.command_scale);
  EXPECT_EQ(f.config().dataset_hash, "test-hash");
  EXPECT_FALSE(f.quantized());
  ASSERT_EQ(f.tensors().size(), tensors.size());
  for (const auto& t : tensors) {
    const TensorView& v = f.tensor(t.name);
    EXPECT_EQ(v.shape, t.shape) << t.name;
    EXPECT_EQ(reinterpret_cast<uintptr_t>(v.data) % kTensorAlignment, 0u) << t.name;
    EXPECT_EQ(std::memcmp(v.data, t.values.data(), t.values.size() * 4), 0) << t.name;
  }
  EXPECT_EQ(f.size_bytes() % kTensorAlignment, 0u);
}

TEST(ModelFile, SameInputsSameBytesWhateverTheTensorOrder) {
  const ModelConfig c = test::SmallConfig();
  auto tensors = test::RandomTensors(c, 9);
  const std::string a = ModelFileBytes(c, tensors);
  std::reverse(tensors.begin(), tensors.end());
  EXPECT_EQ(a, ModelFileBytes(c, tensors));
}

TEST(ModelFile, HeaderFieldsAreWhereTheDocsSay) {
  const std::string b = Bytes(test::SmallConfig());
  EXPECT_EQ(std::string(b.data(), 7), "SRMODEL");
  EXPECT_EQ(Get<uint32_t>(b, 8), 1u);
  EXPECT_EQ(Get<uint32_t>(b, 12), 64u);
  EXPECT_EQ(Get<uint64_t>(b, 16), b.size());
  EXPECT_EQ(Get<uint64_t>(b, 24), 64u);
  const std::string config(b.data() + 64, Get<uint64_t>(b, 32));
  EXPECT_THAT(config, HasSubstr("\"seereach.policy_model\""));
  EXPECT_EQ(Get<uint64_t>(b, 40) % 64, 0u);
  EXPECT_EQ(Get<uint32_t>(b, 52), 128u);
  const size_t table = Get<uint64_t>(b, 40);
  // Entries are sorted by name; the first is "arm.cmd.bias".
  EXPECT_EQ(std::string(b.data() + table), "arm.cmd.bias");
  EXPECT_EQ(Get<uint32_t>(b, table + 80), 1u);    // float32
  EXPECT_EQ(Get<uint32_t>(b, table + 84), 1u);    // rank
  EXPECT_EQ(Get<int64_t>(b, table + 88), 3 * 4);  // 3K
}

TEST(ModelFile, TruncatedAnywhereIsRefused) {
  const std::string b = Bytes(test::SmallConfig());
  for (size_t keep : {size_t{0}, size_t{10}, size_t{63}, size_t{64}, size_t{200}, b.size() / 2, b.size() - 1}) {
    const std::string err = LoadError(b.substr(0, keep));
    EXPECT_THAT(err, HasSubstr("m.srm")) << keep;
    EXPECT_THAT(err, ::testing::AnyOf(HasSubstr("truncated"), HasSubstr("shorter"))) << keep;
  }
  EXPECT_EQ(LoadError(b), "");
}

TEST(ModelFile, ForeignAndNewerFilesAreRefused) {
  std::string b = Bytes(test::SmallConfig());
  std::string foreign = b;
  std::memcpy(foreign.data(), "\x89PNG\r\n\x1a\n", 8);
  EXPECT_THAT(LoadError(foreign), HasSubstr("not a seereach model file"));
  std::string newer = b;
  Put<uint32_t>(&newer, 8, 3);
  EXPECT_THAT(LoadError(newer), HasSubstr("header/version: is 3, newer than this runtime reads (2)"));
  std::string trailing = b + std::string(64, '\0');
  EXPECT_THAT(LoadError(trailing), HasSubstr("trailing bytes"));
}

TEST(ModelFile, CorruptTableEntriesAreRefused) {
  const std::string b = Bytes(test::SmallConfig());
  const size_t table = Get<uint64_t>(b, 40);
  {
    std::string x = b;
    Put<uint64_t>(&x, table + 120, Get<uint64_t>(x, table + 120) + 4);  // misaligned
    EXPECT_THAT(LoadError(x), HasSubstr("not 64-byte aligned"));
  }
  {
    std::string x = b;
    Put<uint64_t>(&x, table + 120, b.size() - 64);  // runs past the end
    Put<int64_t>(&x, table + 88, 1000);
    EXPECT_THAT(LoadError(x), HasSubstr("tensor arm.cmd.bias"));
  }
  {
    std::string x = b;
    Put<int64_t>(&x, table + 88, 13);  // wrong shape for the contract
    EXPECT_THAT(LoadError(x), HasSubstr("tensor arm.cmd.bias: has shape [13], the model config needs [12]"));
  }
  {
    std::string x = b;
    Put<uint32_t>(&x, table + 80, 7);
    EXPECT_THAT(LoadError(x), HasSubstr("unknown dtype code 7"));
  }
  {
    std::string x = b;
    Put<uint64_t>(&x, table + 128 + 120, Get<uint64_t>(x, table + 120));  // two tensors on one range
    EXPECT_THAT(LoadError(x), HasSubstr("overlap"));
  }
  {
    std::string x = b;
    x[table] = 'X';  // renamed: the contract's tensor is then missing
    EXPECT_THAT(LoadError(x), ::testing::AnyOf(HasSubstr("missing"), HasSubstr("not part of the model")));
  }
  {
    std::string x = b;
    Put<uint32_t>(&x, 48, 1u << 30);  // more entries than the file holds
    EXPECT_THAT(LoadError(x), HasSubstr("tensor table lies outside the file"));
  }
}

TEST(ModelFile, ConfigMeaningIsValidated) {
  const ModelConfig c = test::SmallConfig();
  const std::string b = Bytes(c);
  auto with_config = [&](const std::string& from, const std::string& to) {
    std::string x = b;
    const size_t size = Get<uint64_t>(x, 32);
    std::string text(x.data() + 64, size);
    const size_t at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    text.replace(at, from.size(), to);
    if (text.size() > size) return LoadError("");  // would not fit: callers pick same-length edits
    text.resize(size, ' ');
    std::memcpy(x.data() + 64, text.data(), size);
    return LoadError(x);
  };
  EXPECT_THAT(with_config("\"image_height\": 32", "\"image_height\": 33"),
              HasSubstr("config/model/image_height: must be divisible by 16"));
  EXPECT_THAT(with_config("\"variant\": \"full\"", "\"variant\": \"fool\""), HasSubstr("config/model/variant"));
  EXPECT_THAT(with_config("\"format_version\": 1", "\"format_version\": 3"),
              HasSubstr("newer than this runtime reads"));
  EXPECT_THAT(with_config("\"vocab_size\": 23", "\"vocab_size\": 24"),
              HasSubstr("tensor enc.instr_embed.weight: has shape [23, 32], the model config needs [24, 32]"));
  EXPECT_THAT(with_config("\"proprio_std\": [", "\"proprio_sdd\": ["),
              HasSubstr("config/model/proprio_sdd: unknown key"));
}

TEST(ModelFile, WriterRefusesTensorsThatBreakTheContract) {
  const ModelConfig c = test::SmallConfig();
  auto tensors = test::RandomTensors(c, 1);
  tensors.pop_back();
  EXPECT_THROW(ModelFileBytes(c, tensors), ModelError);
  tensors = test::RandomTensors(c, 1);
  tensors.push_back({"extra.weight", {2}, DType::kFloat32, {1, 2}, {}});
  EXPECT_THROW(ModelFileBytes(c, tensors), ModelError);
}

TEST(ModelFile, OpenNamesTheFileItCannotRead) {
  try {
    ModelFile::Open("/nonexistent/dir/m.srm");
    FAIL();
  } catch (const ModelError& e) {
    EXPECT_THAT(e.what(), HasSubstr("/nonexistent/dir/m.srm"));
  }
}

TEST(ModelFile, ContractNamesFollowTheVariant) {
  auto names = [](Variant v) {
    std::set<std::string> s;
    for (const auto& t : ContractTensors(test::SmallConfig(v))) s.insert(t.name);
    return s;
  };
  EXPECT_TRUE(names(Variant::kFull).count("sign.fc2.weight"));
  EXPECT_FALSE(names(Variant::kNoSignHead).count("sign.fc1.weight"));
  EXPECT_TRUE(names(Variant::kPresence).count("presence.fc2.bias"));
  EXPECT_TRUE(names(Variant::kNoSignHead).count("gate.w"));
  for (const auto& t : ContractTensors(test::SmallConfig(Variant::kRegression))) {
    if (t.name == "sign.fc2.weight") {
      EXPECT_EQ(t.shape, (std::vector<int64_t>{1, 32}));
    }
  }
}

}  // namespace
}  // namespace seereach::policy
