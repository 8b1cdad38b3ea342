#include "policy/model_file.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <set>

#include <nlohmann/json.hpp>

namespace seereach::policy {

static_assert(std::endian::native == std::endian::little, "the model file is little-endian; so is this reader");

size_t DTypeSize(DType dtype) { return dtype == DType::kInt8 ? 1 : 4; }

int64_t TensorView::elements() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

namespace {

using Json = nlohmann::json;

template <typename T>
T Load(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}
template <typename T>
void Store(std::string* out, size_t at, T v) {
  std::memcpy(out->data() + at, &v, sizeof(T));
}

std::string ShapeText(const std::vector<int64_t>& shape) {
  std::string s = "[";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + "]";
}

size_t AlignUp(size_t x) { return (x + kTensorAlignment - 1) / kTensorAlignment * kTensorAlignment; }

// What the contract allows for `config`: name -> (shape, dtypes allowed).
struct Expected {
  std::vector<int64_t> shape;
  bool allow_int8 = false;
};

// Checks the tensor set against the contract: every required tensor present
// with its shape, int8 weights carry their scales, nothing else. Returns
// whether the set is quantized.
bool CheckAgainstContract(const ModelConfig& config,
                          const std::map<std::string, std::pair<DType, std::vector<int64_t>>>& have,
                          const std::string& file) {
  std::map<std::string, Expected> expected;
  for (const TensorSpec& spec : ContractTensors(config)) expected[spec.name] = {spec.shape, spec.quantizable};
  std::set<std::string> extra_allowed;
  bool any_int8 = false;
  for (const auto& [name, spec] : expected) {
    auto it = have.find(name);
    if (it == have.end()) throw ModelError(file, "tensor " + name, "missing (required by the model config)");
    const auto& [dtype, shape] = it->second;
    if (shape != spec.shape) {
      throw ModelError(file, "tensor " + name,
                       "has shape " + ShapeText(shape) + ", the model config needs " + ShapeText(spec.shape));
    }
    if (dtype == DType::kInt8) {
      if (!spec.allow_int8)
        throw ModelError(file, "tensor " + name, "must be float32 (only weight matrices may be int8)");
      any_int8 = true;
      const std::string layer = name.substr(0, name.size() - std::strlen(".weight"));
      const std::string scale = name + kWeightScaleSuffix, input_scale = layer + kInputScaleSuffix;
      auto s = have.find(scale);
      if (s == have.end() || s->second.first != DType::kFloat32 ||
          s->second.second != std::vector<int64_t>{spec.shape[0]}) {
        throw ModelError(
            file, "tensor " + scale,
            "missing or not float32 [" + std::to_string(spec.shape[0]) + "] (int8 weight " + name + " needs it)");
      }
      auto a = have.find(input_scale);
      if (a == have.end() || a->second.first != DType::kFloat32 || a->second.second != std::vector<int64_t>{1}) {
        throw ModelError(file, "tensor " + input_scale,
                         "missing or not float32 [1] (int8 weight " + name + " needs it)");
      }
      extra_allowed.insert(scale);
      extra_allowed.insert(input_scale);
    }
  }
  for (const auto& [name, info] : have) {
    if (!expected.count(name) && !extra_allowed.count(name)) {
      throw ModelError(file, "tensor " + name,
                       "is not part of the model for variant " + std::string(VariantName(config.variant)));
    }
  }
  return any_int8;
}

}  // namespace

std::string ModelFileBytes(const ModelConfig& config, const std::vector<TensorToWrite>& tensors,
                           const std::string& quantization_json) {
  std::map<std::string, std::pair<DType, std::vector<int64_t>>> have;
  for (const TensorToWrite& t : tensors) {
    if (t.name.empty() || t.name.size() >= kTensorNameSize) {
      throw ModelError("(writer)", "tensor " + t.name,
                       "name must have 1.." + std::to_string(kTensorNameSize - 1) + " characters");
    }
    if (t.shape.empty() || t.shape.size() > static_cast<size_t>(kMaxTensorRank)) {
      throw ModelError("(writer)", "tensor " + t.name, "rank must be 1..4");
    }
    int64_t n = 1;
    for (int64_t d : t.shape) n *= d;
    const size_t stored = t.dtype == DType::kInt8 ? t.int8_values.size() : t.values.size();
    if (static_cast<int64_t>(stored) != n) {
      throw ModelError("(writer)", "tensor " + t.name,
                       "has " + std::to_string(stored) + " values for shape " + ShapeText(t.shape));
    }
    if (!have.emplace(t.name, std::make_pair(t.dtype, t.shape)).second) {
      throw ModelError("(writer)", "tensor " + t.name, "appears twice");
    }
  }
  const bool quantized = CheckAgainstContract(config, have, "(writer)");
  if (quantized == quantization_json.empty()) {
    throw ModelError("(writer)", "quantization", "an int8 file needs its quantization record, an fp32 file has none");
  }
  for (const TensorToWrite& t : tensors) {
    if (t.dtype == DType::kInt8 &&
        std::find(t.int8_values.begin(), t.int8_values.end(), int8_t{-128}) != t.int8_values.end()) {
      throw ModelError("(writer)", "tensor " + t.name, "int8 values must lie in [-127, 127] (symmetric)");
    }
  }

  Json section;
  section["model"] = Json::parse(ModelConfigToJsonText(config));
  if (!quantization_json.empty()) section["quantization"] = Json::parse(quantization_json);
  const std::string config_text = section.dump(2) + "\n";

  // Tensors in name order so the bytes do not depend on the caller's order.
  std::vector<const TensorToWrite*> order;
  for (const TensorToWrite& t : tensors) order.push_back(&t);
  std::sort(order.begin(), order.end(), [](auto* a, auto* b) { return a->name < b->name; });

  const size_t config_offset = kModelFileHeaderSize;
  const size_t table_offset = AlignUp(config_offset + config_text.size());
  const size_t data_offset = AlignUp(table_offset + order.size() * kTensorEntrySize);
  std::vector<size_t> offsets;
  size_t at = data_offset;
  for (const TensorToWrite* t : order) {
    offsets.push_back(at);
    const size_t nbytes = t->dtype == DType::kInt8 ? t->int8_values.size() : t->values.size() * 4;
    at = AlignUp(at + nbytes);
  }
  const size_t file_size = at;

  std::string out(file_size, '\0');
  std::memcpy(out.data(), kModelFileMagic, 8);
  Store<uint32_t>(&out, 8, quantized ? kModelFileVersion : kModelFileVersionFp32);
  Store<uint32_t>(&out, 12, kModelFileHeaderSize);
  Store<uint64_t>(&out, 16, file_size);
  Store<uint64_t>(&out, 24, config_offset);
  Store<uint64_t>(&out, 32, config_text.size());
  Store<uint64_t>(&out, 40, table_offset);
  Store<uint32_t>(&out, 48, static_cast<uint32_t>(order.size()));
  Store<uint32_t>(&out, 52, kTensorEntrySize);
  Store<uint64_t>(&out, 56, data_offset);
  std::memcpy(out.data() + config_offset, config_text.data(), config_text.size());
  for (size_t i = 0; i < order.size(); ++i) {
    const TensorToWrite& t = *order[i];
    const size_t e = table_offset + i * kTensorEntrySize;
    std::memcpy(out.data() + e, t.name.data(), t.name.size());
    Store<uint32_t>(&out, e + 80, static_cast<uint32_t>(t.dtype));
    Store<uint32_t>(&out, e + 84, static_cast<uint32_t>(t.shape.size()));
    for (size_t d = 0; d < t.shape.size(); ++d) Store<int64_t>(&out, e + 88 + 8 * d, t.shape[d]);
    Store<uint64_t>(&out, e + 120, offsets[i]);
    if (t.dtype == DType::kInt8) {
      std::memcpy(out.data() + offsets[i], t.int8_values.data(), t.int8_values.size());
    } else {
      std::memcpy(out.data() + offsets[i], t.values.data(), t.values.size() * 4);
    }
  }
  return out;
}

void WriteModelFile(const std::filesystem::path& path, const ModelConfig& config,
                    const std::vector<TensorToWrite>& tensors, const std::string& quantization_json) {
  const std::string bytes = ModelFileBytes(config, tensors, quantization_json);
  if (path.has_parent_path()) std::filesystem::create_directories(path.parent_path());
  const std::filesystem::path tmp = path.string() + ".tmp-" + std::to_string(::getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error("cannot create " + tmp.string() + ": " + std::strerror(errno));
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n <= 0) {
      const int err = errno;
      ::close(fd);
      std::filesystem::remove(tmp);
      throw std::runtime_error("cannot write " + tmp.string() + ": " + std::strerror(err));
    }
    done += static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    std::filesystem::remove(tmp);
    throw std::runtime_error("cannot flush " + tmp.string());
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp);
    throw std::runtime_error("cannot rename " + tmp.string() + " to " + path.string() + ": " + ec.message());
  }
}

ModelFile ModelFile::Open(const std::filesystem::path& path) {
  const std::string name = path.string();
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw ModelError(name, "", std::string("cannot open: ") + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    throw ModelError(name, "", "not a regular file");
  }
  const size_t size = static_cast<size_t>(st.st_size);
  if (size < kModelFileHeaderSize) {
    ::close(fd);
    throw ModelError(name, "header",
                     "file has " + std::to_string(size) + " bytes, shorter than the " +
                         std::to_string(kModelFileHeaderSize) + "-byte header (truncated or not a model file)");
  }
  void* map = ::mmap(nullptr, size, PROT_READ, MAP_PRIVATE, fd, 0);
  ::close(fd);
  if (map == MAP_FAILED) throw ModelError(name, "", std::string("cannot map: ") + std::strerror(errno));
  ModelFile file;
  file.name_ = name;
  file.mapping_ = map;
  file.data_ = static_cast<const uint8_t*>(map);
  file.size_ = size;
  file.Parse();  // on a throw, ~ModelFile unmaps
  return file;
}

ModelFile ModelFile::FromBytes(const void* data, size_t size, const std::string& name_for_messages) {
  ModelFile file;
  file.name_ = name_for_messages;
  file.data_ = static_cast<const uint8_t*>(data);
  file.size_ = size;
  file.Parse();
  return file;
}

ModelFile::ModelFile(ModelFile&& o) noexcept { *this = std::move(o); }

ModelFile& ModelFile::operator=(ModelFile&& o) noexcept {
  if (this != &o) {
    Release();
    name_ = std::move(o.name_);
    data_ = o.data_;
    size_ = o.size_;
    mapping_ = o.mapping_;
    config_ = std::move(o.config_);
    quantization_json_ = std::move(o.quantization_json_);
    quantized_ = o.quantized_;
    tensors_ = std::move(o.tensors_);
    o.data_ = nullptr;
    o.size_ = 0;
    o.mapping_ = nullptr;
  }
  return *this;
}

ModelFile::~ModelFile() { Release(); }

void ModelFile::Release() {
  if (mapping_) ::munmap(mapping_, size_);
  mapping_ = nullptr;
  data_ = nullptr;
  size_ = 0;
}

const TensorView& ModelFile::tensor(const std::string& name) const {
  auto it = tensors_.find(name);
  if (it == tensors_.end()) throw ModelError(name_, "tensor " + name, "missing");
  return it->second;
}

void ModelFile::Parse() {
  const std::string& f = name_;
  if (size_ < kModelFileHeaderSize) {
    throw ModelError(f, "header",
                     "file has " + std::to_string(size_) +
                         " bytes, shorter than the 64-byte header (truncated or not a model file)");
  }
  if (std::memcmp(data_, kModelFileMagic, 8) != 0) {
    throw ModelError(f, "header/magic", "not a seereach model file (the first 8 bytes are not \"SRMODEL\\0\")");
  }
  const uint32_t version = Load<uint32_t>(data_ + 8);
  if (version == 0) throw ModelError(f, "header/version", "is 0 (invalid)");
  if (version > kModelFileVersion) {
    throw ModelError(f, "header/version",
                     "is " + std::to_string(version) + ", newer than this runtime reads (" +
                         std::to_string(kModelFileVersion) + "); update seereach");
  }
  if (Load<uint32_t>(data_ + 12) != kModelFileHeaderSize) throw ModelError(f, "header/header_size", "must be 64");
  const uint64_t file_size = Load<uint64_t>(data_ + 16);
  if (file_size != size_) {
    throw ModelError(f, "header/file_size",
                     "says " + std::to_string(file_size) + " bytes, the file has " + std::to_string(size_) +
                         (size_ < file_size ? " (truncated)" : " (trailing bytes)"));
  }
  const uint64_t config_offset = Load<uint64_t>(data_ + 24), config_size = Load<uint64_t>(data_ + 32);
  const uint64_t table_offset = Load<uint64_t>(data_ + 40);
  const uint32_t count = Load<uint32_t>(data_ + 48), entry_size = Load<uint32_t>(data_ + 52);
  const uint64_t data_offset = Load<uint64_t>(data_ + 56);
  if (entry_size != kTensorEntrySize) throw ModelError(f, "header/table_entry_size", "must be 128");
  if (config_offset != kModelFileHeaderSize || config_size > size_ - config_offset) {
    throw ModelError(f, "header/config", "config section lies outside the file");
  }
  if (table_offset < config_offset + config_size || table_offset % kTensorAlignment != 0 || table_offset > size_ ||
      count > (size_ - table_offset) / kTensorEntrySize) {
    throw ModelError(f, "header/table", "tensor table lies outside the file or overlaps the config");
  }
  if (data_offset < table_offset + uint64_t{count} * kTensorEntrySize || data_offset > size_ ||
      data_offset % kTensorAlignment != 0) {
    throw ModelError(f, "header/data_offset", "data section misplaced");
  }

  const std::string section_text(reinterpret_cast<const char*>(data_ + config_offset), config_size);
  Json section;
  try {
    section = Json::parse(section_text);
  } catch (const Json::exception& e) {
    throw ModelError(f, "config", std::string("not valid JSON: ") + e.what());
  }
  if (!section.is_object() || !section.contains("model") || !section["model"].is_object()) {
    throw ModelError(f, "config/model", "missing (the config section must be {\"model\": {...}})");
  }
  for (auto it = section.begin(); it != section.end(); ++it) {
    if (it.key() != "model" && it.key() != "quantization") throw ModelError(f, "config/" + it.key(), "unknown key");
  }
  try {
    config_ = ModelConfigFromJsonText(section["model"].dump(), f);
  } catch (const ModelError& e) {
    throw ModelError(f, "config/model" + e.field(), e.message());
  }
  if (section.contains("quantization")) {
    if (!section["quantization"].is_object()) throw ModelError(f, "config/quantization", "must be an object");
    quantization_json_ = section["quantization"].dump();
  }

  std::map<std::string, std::pair<DType, std::vector<int64_t>>> have;
  std::vector<std::pair<uint64_t, uint64_t>> ranges;
  for (uint32_t i = 0; i < count; ++i) {
    const uint8_t* e = data_ + table_offset + uint64_t{i} * kTensorEntrySize;
    const std::string where = "table/" + std::to_string(i);
    const void* nul = std::memchr(e, 0, kTensorNameSize);
    if (!nul || nul == e) throw ModelError(f, where + "/name", "empty or not NUL-terminated");
    const std::string name(reinterpret_cast<const char*>(e), static_cast<const uint8_t*>(nul) - e);
    for (unsigned char ch : name) {
      if (ch < 0x21 || ch > 0x7e) throw ModelError(f, where + "/name", "non-printable character in tensor name");
    }
    const std::string tw = "tensor " + name;
    const uint32_t dtype = Load<uint32_t>(e + 80), rank = Load<uint32_t>(e + 84);
    if (dtype != static_cast<uint32_t>(DType::kFloat32) && dtype != static_cast<uint32_t>(DType::kInt8)) {
      throw ModelError(f, tw + "/dtype", "unknown dtype code " + std::to_string(dtype));
    }
    if (rank < 1 || rank > static_cast<uint32_t>(kMaxTensorRank)) throw ModelError(f, tw + "/rank", "must be 1..4");
    std::vector<int64_t> shape;
    uint64_t elements = 1;
    for (uint32_t d = 0; d < rank; ++d) {
      const int64_t dim = Load<int64_t>(e + 88 + 8 * d);
      if (dim < 1 || dim > (int64_t{1} << 32)) throw ModelError(f, tw + "/shape", "dimension out of range");
      shape.push_back(dim);
      elements *= static_cast<uint64_t>(dim);
      if (elements > size_) throw ModelError(f, tw + "/shape", "larger than the file");
    }
    const uint64_t nbytes = elements * DTypeSize(static_cast<DType>(dtype));
    const uint64_t offset = Load<uint64_t>(e + 120);
    if (offset % kTensorAlignment != 0) throw ModelError(f, tw + "/offset", "not 64-byte aligned");
    if (offset < data_offset || offset > size_ || nbytes > size_ - offset) {
      throw ModelError(f, tw + "/offset", "tensor data lies outside the file (truncated?)");
    }
    if (!have.emplace(name, std::make_pair(static_cast<DType>(dtype), shape)).second) {
      throw ModelError(f, tw, "appears twice in the table");
    }
    ranges.emplace_back(offset, offset + nbytes);
    TensorView view;
    view.dtype = static_cast<DType>(dtype);
    view.shape = shape;
    view.data = data_ + offset;
    view.nbytes = nbytes;
    tensors_.emplace(name, view);
  }
  std::sort(ranges.begin(), ranges.end());
  for (size_t i = 1; i < ranges.size(); ++i) {
    if (ranges[i].first < ranges[i - 1].second) throw ModelError(f, "table", "two tensors overlap");
  }
  quantized_ = CheckAgainstContract(config_, have, f);
  if (quantized_ && version < 2)
    throw ModelError(f, "header/version", "is 1, but the file has int8 tensors (version 2 and later)");
  if (!quantized_ && !quantization_json_.empty())
    throw ModelError(f, "config/quantization", "present in a file without int8 tensors");
  // Scales must be positive and finite or the kernels would divide by zero.
  for (const auto& [name, view] : tensors_) {
    const bool is_scale = name.ends_with(kWeightScaleSuffix) || name.ends_with(kInputScaleSuffix);
    if (view.dtype == DType::kInt8) {
      const int8_t* q = view.i8();
      for (int64_t i = 0; i < view.elements(); ++i) {
        if (q[i] == -128)
          throw ModelError(f, "tensor " + name,
                           "value " + std::to_string(i) + " is -128, outside the symmetric int8 range");
      }
      continue;
    }
    for (int64_t i = 0; i < view.elements(); ++i) {
      const float v = Load<float>(static_cast<const uint8_t*>(view.data) + 4 * i);
      if (!std::isfinite(v)) throw ModelError(f, "tensor " + name, "value " + std::to_string(i) + " is not finite");
      if (is_scale && !(v > 0)) throw ModelError(f, "tensor " + name, "scale " + std::to_string(i) + " must be > 0");
    }
  }
}

}  // namespace seereach::policy
