#pragma once
// The native model file (docs/policy.md "Native model file"): a 64-byte
// header, the model config as JSON, a table of tensors and the tensors
// themselves at 64-byte-aligned offsets, little-endian, memory-mapped at
// load. The loader checks every offset and size against the file before it
// touches a byte, and every name and shape against the contract for the
// embedded config; anything else is a ModelError naming the file and field.

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "policy/model_config.h"

namespace seereach::policy {

inline constexpr char kModelFileMagic[8] = {'S', 'R', 'M', 'O', 'D', 'E', 'L', '\0'};
// Version 1: fp32 tensors only. Version 2 adds int8 weights (dtype 2) with
// their scales and the "quantization" record; fp32 files are still written
// as version 1, so a version-1 reader keeps reading them.
inline constexpr uint32_t kModelFileVersion = 2;
inline constexpr uint32_t kModelFileVersionFp32 = 1;
inline constexpr size_t kModelFileHeaderSize = 64;
inline constexpr size_t kTensorEntrySize = 128;
inline constexpr size_t kTensorNameSize = 80;
inline constexpr size_t kTensorAlignment = 64;
inline constexpr int kMaxTensorRank = 4;

enum class DType : uint32_t { kFloat32 = 1, kInt8 = 2 };
size_t DTypeSize(DType dtype);

// The suffixes of the tensors an int8 file adds for a quantized weight W:
// W + kWeightScaleSuffix (fp32 [out], the per-output-channel scale) and the
// layer's input activation scale (fp32 [1]) under layer + kInputScaleSuffix.
inline constexpr const char* kWeightScaleSuffix = ".scale";
inline constexpr const char* kInputScaleSuffix = ".input_scale";

// A tensor to write: fp32 values, or int8 values (then `values` is empty).
struct TensorToWrite {
  std::string name;
  std::vector<int64_t> shape;
  DType dtype = DType::kFloat32;
  std::vector<float> values;
  std::vector<int8_t> int8_values;
};

// Writes the file atomically (temporary file + rename). Checks the tensors
// against the contract first (the same check the loader does); throws
// ModelError on a mismatch and std::runtime_error on I/O failure.
// `quantization_json` (may be empty) is stored verbatim in the header's
// config section under the key "quantization" of an outer object.
void WriteModelFile(const std::filesystem::path& path, const ModelConfig& config,
                    const std::vector<TensorToWrite>& tensors, const std::string& quantization_json = "");

// Serialises to bytes (what WriteModelFile writes).
std::string ModelFileBytes(const ModelConfig& config, const std::vector<TensorToWrite>& tensors,
                           const std::string& quantization_json = "");

struct TensorView {
  DType dtype = DType::kFloat32;
  std::vector<int64_t> shape;
  const void* data = nullptr;
  size_t nbytes = 0;
  int64_t elements() const;
  const float* f32() const { return static_cast<const float*>(data); }
  const int8_t* i8() const { return static_cast<const int8_t*>(data); }
};

class ModelFile {
 public:
  // Maps and validates `path`; throws ModelError on anything invalid.
  static ModelFile Open(const std::filesystem::path& path);
  // Validates bytes held by the caller (no copy: they must outlive the
  // object). Used by the fuzzer and for in-memory models.
  static ModelFile FromBytes(const void* data, size_t size, const std::string& name_for_messages);

  ModelFile(ModelFile&& other) noexcept;
  ModelFile& operator=(ModelFile&& other) noexcept;
  ModelFile(const ModelFile&) = delete;
  ModelFile& operator=(const ModelFile&) = delete;
  ~ModelFile();

  const ModelConfig& config() const { return config_; }
  const std::string& quantization_json() const { return quantization_json_; }
  bool quantized() const { return quantized_; }
  const std::map<std::string, TensorView>& tensors() const { return tensors_; }
  // The tensor `name`; throws ModelError if absent.
  const TensorView& tensor(const std::string& name) const;
  bool has(const std::string& name) const { return tensors_.count(name) > 0; }
  size_t size_bytes() const { return size_; }
  const std::string& path() const { return name_; }

 private:
  ModelFile() = default;
  void Parse();
  void Release();

  std::string name_;
  const uint8_t* data_ = nullptr;
  size_t size_ = 0;
  void* mapping_ = nullptr;  // non-null when this object owns an mmap
  ModelConfig config_;
  std::string quantization_json_;
  bool quantized_ = false;
  std::map<std::string, TensorView> tensors_;
};

}  // namespace seereach::policy
