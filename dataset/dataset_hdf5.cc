// The dataset file in HDF5 (libhdf5 C API): the writer and the readers
// (docs/dataset-format.md). Every object is created with time tracking off,
// so a file is a function of its contents.

#include <hdf5.h>

#include <algorithm>
#include <cstring>

#include <fmt/format.h>

#include "core/error.h"
#include "dataset/dataset.h"
#include "dataset/dataset_io.h"
#include "dataset/hdf5_handle.h"

namespace fs = std::filesystem;

namespace seereach::dataset {
namespace {

[[noreturn]] void Fail(const std::string& file, const std::string& what) {
  throw InputError(Issue{file, "", "", what});
}

void Check(herr_t status, const std::string& file, const std::string& what) {
  if (status < 0) Fail(file, what);
}

hid_t Check(hid_t id, const std::string& file, const std::string& what) {
  if (id < 0) Fail(file, what);
  return id;
}

// HDF5 prints its error stack to stderr by default; the messages here say
// what failed instead.
void SilenceHdf5() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }

// The little-endian file types, so the bytes do not depend on the machine.
template <typename T>
hid_t FileType() {
  if constexpr (std::is_same_v<T, uint8_t>) {
    return H5T_STD_U8LE;
  } else if constexpr (std::is_same_v<T, int8_t>) {
    return H5T_STD_I8LE;
  } else if constexpr (std::is_same_v<T, uint16_t>) {
    return H5T_STD_U16LE;
  } else if constexpr (std::is_same_v<T, int32_t>) {
    return H5T_STD_I32LE;
  } else if constexpr (std::is_same_v<T, float>) {
    return H5T_IEEE_F32LE;
  } else {
    static_assert(std::is_same_v<T, double>, "no HDF5 file type for T");
    return H5T_IEEE_F64LE;
  }
}

Hdf5Handle MakeGroup(hid_t parent, const std::string& name, const std::string& file) {
  Hdf5Handle gcpl(H5Pcreate(H5P_GROUP_CREATE), H5Pclose);
  Check(H5Pset_obj_track_times(gcpl.get(), 0), file, "group properties");
  return Hdf5Handle(Check(H5Gcreate2(parent, name.c_str(), H5P_DEFAULT, gcpl.get(), H5P_DEFAULT), file,
                          "cannot create group " + name),
                    H5Gclose);
}

void WriteStringAttr(hid_t loc, const char* name, const std::string& value, const std::string& file) {
  Hdf5Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), H5T_VARIABLE);
  H5Tset_cset(type.get(), H5T_CSET_UTF8);
  Hdf5Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Hdf5Handle attr(Check(H5Acreate2(loc, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT), file,
                        std::string("cannot create attribute ") + name),
                  H5Aclose);
  const char* data = value.c_str();
  Check(H5Awrite(attr.get(), type.get(), &data), file, std::string("cannot write attribute ") + name);
}

template <typename T>
void WriteScalarAttr(hid_t loc, const char* name, T value, const std::string& file) {
  Hdf5Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Hdf5Handle attr(Check(H5Acreate2(loc, name, FileType<T>(), space.get(), H5P_DEFAULT, H5P_DEFAULT), file,
                        std::string("cannot create attribute ") + name),
                  H5Aclose);
  Check(H5Awrite(attr.get(), Hdf5NativeType<T>(), &value), file, std::string("cannot write attribute ") + name);
}

void WriteInt64Attr(hid_t loc, const char* name, int64_t value, const std::string& file) {
  Hdf5Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Hdf5Handle attr(Check(H5Acreate2(loc, name, H5T_STD_I64LE, space.get(), H5P_DEFAULT, H5P_DEFAULT), file, name),
                  H5Aclose);
  Check(H5Awrite(attr.get(), H5T_NATIVE_INT64, &value), file, name);
}

void WriteDoubleArrayAttr(hid_t loc, const char* name, const double* values, hsize_t n, const std::string& file) {
  Hdf5Handle space(H5Screate_simple(1, &n, nullptr), H5Sclose);
  Hdf5Handle attr(Check(H5Acreate2(loc, name, H5T_IEEE_F64LE, space.get(), H5P_DEFAULT, H5P_DEFAULT), file, name),
                  H5Aclose);
  Check(H5Awrite(attr.get(), H5T_NATIVE_DOUBLE, values), file, name);
}

// A dataset of shape {rows} + inner; images are chunked `frames` rows at a
// time with shuffle + gzip.
template <typename T>
void WriteArray(hid_t loc, const char* name, const std::vector<T>& data, std::vector<hsize_t> dims, bool compress,
                int frames, int gzip_level, const std::string& file) {
  Hdf5Handle space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose);
  Hdf5Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  Check(H5Pset_obj_track_times(dcpl.get(), 0), file, "dataset properties");
  if (compress && dims[0] > 0) {
    std::vector<hsize_t> chunk = dims;
    chunk[0] = std::min<hsize_t>(dims[0], static_cast<hsize_t>(frames));
    Check(H5Pset_chunk(dcpl.get(), static_cast<int>(chunk.size()), chunk.data()), file, "chunking");
    // Level 0: chunked, stored as is (no deflate pass that would store anyway).
    if (gzip_level > 0) {
      Check(H5Pset_shuffle(dcpl.get()), file, "shuffle filter");
      Check(H5Pset_deflate(dcpl.get(), static_cast<unsigned>(gzip_level)), file, "gzip filter");
    }
  }
  Hdf5Handle set(Check(H5Dcreate2(loc, name, FileType<T>(), space.get(), H5P_DEFAULT, dcpl.get(), H5P_DEFAULT), file,
                       std::string("cannot create dataset ") + name),
                 H5Dclose);
  if (!data.empty()) {
    Check(H5Dwrite(set.get(), Hdf5NativeType<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()), file,
          std::string("cannot write dataset ") + name);
  }
}

// robomimic's masks: fixed-length byte strings (h5py dtype "S<n>").
void WriteNames(hid_t loc, const std::string& name, const std::vector<std::string>& names, const std::string& file) {
  size_t width = 1;
  for (const std::string& n : names) width = std::max(width, n.size());
  std::vector<char> buffer(std::max<size_t>(names.size(), 1) * width, '\0');
  for (size_t i = 0; i < names.size(); ++i) std::memcpy(&buffer[i * width], names[i].data(), names[i].size());
  Hdf5Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), width);
  H5Tset_strpad(type.get(), H5T_STR_NULLPAD);
  const hsize_t n = names.size();
  Hdf5Handle space(H5Screate_simple(1, &n, nullptr), H5Sclose);
  Hdf5Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  H5Pset_obj_track_times(dcpl.get(), 0);
  Hdf5Handle set(Check(H5Dcreate2(loc, name.c_str(), type.get(), space.get(), H5P_DEFAULT, dcpl.get(), H5P_DEFAULT),
                       file, "cannot create mask " + name),
                 H5Dclose);
  if (n > 0) Check(H5Dwrite(set.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()), file, "mask " + name);
}

// ---- Reading helpers ------------------------------------------------------

bool Exists(hid_t loc, const std::string& path) {
  // Each component must exist before the next is asked about.
  size_t pos = 0;
  while (true) {
    const size_t next = path.find('/', pos);
    const std::string prefix = path.substr(0, next);
    if (H5Lexists(loc, prefix.c_str(), H5P_DEFAULT) <= 0) return false;
    if (next == std::string::npos) return true;
    pos = next + 1;
  }
}

template <typename T>
std::vector<T> ReadArray(hid_t loc, const std::string& path, const std::string& file,
                         std::vector<hsize_t>* dims_out = nullptr) {
  if (!Exists(loc, path)) Fail(file, "no dataset '" + path + "': not the seereach dataset layout");
  Hdf5Handle set(Check(H5Dopen2(loc, path.c_str(), H5P_DEFAULT), file, "cannot open dataset " + path), H5Dclose);
  Hdf5Handle space(H5Dget_space(set.get()), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  std::vector<hsize_t> dims(std::max(rank, 0));
  H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
  hsize_t n = 1;
  for (hsize_t d : dims) n *= d;
  std::vector<T> data(n);
  if (n > 0) {
    Check(H5Dread(set.get(), Hdf5NativeType<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()), file,
          "cannot read dataset " + path + " (truncated or corrupt file)");
  }
  if (dims_out) *dims_out = dims;
  return data;
}

std::string ReadStringAttr(hid_t loc, const char* obj, const char* name, const std::string& file) {
  if (H5Aexists_by_name(loc, obj, name, H5P_DEFAULT) <= 0) {
    Fail(file, fmt::format("no attribute '{}' on '{}': not the seereach dataset layout", name, obj));
  }
  Hdf5Handle attr(Check(H5Aopen_by_name(loc, obj, name, H5P_DEFAULT, H5P_DEFAULT), file, name), H5Aclose);
  Hdf5Handle ftype(H5Aget_type(attr.get()), H5Tclose);
  if (H5Tget_class(ftype.get()) != H5T_STRING || H5Tis_variable_str(ftype.get()) <= 0) {
    Fail(file, fmt::format("attribute '{}' of '{}' is not a string", name, obj));
  }
  Hdf5Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), H5T_VARIABLE);
  H5Tset_cset(type.get(), H5T_CSET_UTF8);
  char* data = nullptr;
  Check(H5Aread(attr.get(), type.get(), &data), file, std::string("cannot read attribute ") + name);
  std::string value = data ? data : "";
  Hdf5Handle space(H5Aget_space(attr.get()), H5Sclose);
  H5Dvlen_reclaim(type.get(), space.get(), H5P_DEFAULT, &data);
  return value;
}

template <typename T>
T ReadScalarAttr(hid_t loc, const char* obj, const char* name, const std::string& file) {
  if (H5Aexists_by_name(loc, obj, name, H5P_DEFAULT) <= 0)
    Fail(file, fmt::format("no attribute '{}' on '{}'", name, obj));
  Hdf5Handle attr(Check(H5Aopen_by_name(loc, obj, name, H5P_DEFAULT, H5P_DEFAULT), file, name), H5Aclose);
  T value{};
  Check(H5Aread(attr.get(), Hdf5NativeType<T>(), &value), file, name);
  return value;
}

int64_t ReadInt64Attr(hid_t loc, const char* obj, const char* name, const std::string& file) {
  if (H5Aexists_by_name(loc, obj, name, H5P_DEFAULT) <= 0)
    Fail(file, fmt::format("no attribute '{}' on '{}'", name, obj));
  Hdf5Handle attr(Check(H5Aopen_by_name(loc, obj, name, H5P_DEFAULT, H5P_DEFAULT), file, name), H5Aclose);
  int64_t value = 0;
  Check(H5Aread(attr.get(), H5T_NATIVE_INT64, &value), file, name);
  return value;
}

std::vector<std::string> ReadNames(hid_t loc, const std::string& path, const std::string& file) {
  Hdf5Handle set(Check(H5Dopen2(loc, path.c_str(), H5P_DEFAULT), file, "cannot open " + path), H5Dclose);
  Hdf5Handle type(H5Dget_type(set.get()), H5Tclose);
  if (H5Tget_class(type.get()) != H5T_STRING || H5Tis_variable_str(type.get()) > 0) {
    Fail(file, path + " is not a list of fixed-length names");
  }
  const size_t width = H5Tget_size(type.get());
  Hdf5Handle space(H5Dget_space(set.get()), H5Sclose);
  hsize_t n = 0;
  H5Sget_simple_extent_dims(space.get(), &n, nullptr);
  std::vector<char> buffer(n * width);
  if (n > 0) Check(H5Dread(set.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()), file, path);
  std::vector<std::string> names;
  for (hsize_t i = 0; i < n; ++i) {
    const char* s = &buffer[i * width];
    names.emplace_back(s, strnlen(s, width));
  }
  return names;
}

// Opens a dataset file read-only with the checks every reader needs.
Hdf5Handle OpenDataset(const fs::path& path, Json* meta) {
  SilenceHdf5();
  const std::string file = path.string();
  if (!fs::is_regular_file(path)) Fail(file, "no such file");
  if (H5Fis_hdf5(file.c_str()) <= 0) Fail(file, "not an HDF5 file (or its first bytes are damaged)");
  Hdf5Handle f(H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!f.valid()) Fail(file, "cannot open the HDF5 file: truncated or corrupt");
  if (!Exists(f.get(), "meta") || !Exists(f.get(), "data") || !Exists(f.get(), "mask")) {
    Fail(file, "an HDF5 file without the groups /data, /mask and /meta: not a seereach dataset");
  }
  const std::string text = ReadStringAttr(f.get(), "meta", "info", file);
  Json j;
  try {
    j = Json::parse(text);
  } catch (const std::exception& e) {
    Fail(file, std::string("/meta attribute info is not JSON: ") + e.what());
  }
  if (!j.is_object() || j.value("format", "") != "seereach.dataset") Fail(file, "/meta: not a seereach dataset");
  if (j.value("format_version", 0) != kDatasetFormatVersion) {
    Fail(file, fmt::format("/meta: dataset layout version {}, this program reads version {}",
                           j.value("format_version", 0), kDatasetFormatVersion));
  }
  const std::vector<Issue> issues = ValidateJsonSchema(j, "dataset_meta.schema.json", file + " /meta info");
  if (!issues.empty()) throw InputError(issues);
  *meta = std::move(j);
  return f;
}

}  // namespace

// ---- Writer ------------------------------------------------------------------

struct DatasetWriter::Impl {
  std::string file;
  WriterSettings settings;
  Hdf5Handle f;
  Hdf5Handle data;
  int64_t total = 0;
};

DatasetWriter::DatasetWriter(const fs::path& path, const WriterSettings& settings) : impl_(std::make_unique<Impl>()) {
  SilenceHdf5();
  impl_->file = path.string();
  impl_->settings = settings;
  Hdf5Handle fcpl(H5Pcreate(H5P_FILE_CREATE), H5Pclose);
  H5Pset_obj_track_times(fcpl.get(), 0);
  Hdf5Handle fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  impl_->f = Hdf5Handle(H5Fcreate(impl_->file.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()), H5Fclose);
  if (!impl_->f.valid()) Fail(impl_->file, "cannot create the output file (is the directory writable?)");
  impl_->data = MakeGroup(impl_->f.get(), "data", impl_->file);
  WriteStringAttr(impl_->data.get(), "env_args", settings.env_args.dump(), impl_->file);
}

DatasetWriter::~DatasetWriter() = default;

void DatasetWriter::WriteDemo(const DemoRecord& d) {
  const std::string& file = impl_->file;
  const WriterSettings& s = impl_->settings;
  const hsize_t t = d.num_slow(), n = d.num_fast(), h = d.height, w = d.width, k = s.action_chunk;
  Hdf5Handle g = MakeGroup(impl_->data.get(), fmt::format("demo_{}", d.episode_id), file);
  const hid_t id = g.get();
  WriteInt64Attr(id, "num_samples", static_cast<int64_t>(t), file);
  WriteInt64Attr(id, "num_fast_ticks", static_cast<int64_t>(n), file);
  WriteInt64Attr(id, "episode_id", d.episode_id, file);
  WriteStringAttr(id, "cultivar", d.cultivar, file);
  WriteInt64Attr(id, "scene_seed", static_cast<int64_t>(d.scene_seed), file);
  WriteInt64Attr(id, "target_bunch", d.target_bunch, file);
  WriteInt64Attr(id, "target_bunch_instance_id", d.target_bunch_instance_id, file);
  WriteStringAttr(id, "bunch_key", fmt::format("{}/{}/{}", d.cultivar, d.scene_seed, d.target_bunch), file);
  WriteInt64Attr(id, "episode_seed", static_cast<int64_t>(d.episode_seed), file);
  WriteStringAttr(id, "start_kind", d.start_kind, file);
  WriteStringAttr(id, "split", d.split, file);
  WriteStringAttr(id, "instruction", d.instruction, file);
  WriteStringAttr(id, "result", d.result, file);
  WriteScalarAttr<uint8_t>(id, "success", d.success ? 1 : 0, file);
  WriteScalarAttr<double>(id, "cycle_time_s", d.cycle_time_s, file);
  WriteDoubleArrayAttr(id, "start_camera_centre_m", d.start_camera_centre_m.data(), 3, file);
  WriteScalarAttr<double>(id, "start_extension_m", d.start_extension_m, file);
  WriteScalarAttr<double>(id, "start_heading_offset_rad", d.start_heading_offset_rad, file);

  const int fr = s.frames_per_chunk, gz = s.gzip_level;
  {
    Hdf5Handle obs = MakeGroup(id, "obs", file);
    WriteArray(obs.get(), "rgb", d.rgb, {t, h, w, 3}, true, fr, gz, file);
    WriteArray(obs.get(), "depth_mm", d.depth_mm, {t, h, w}, true, fr, gz, file);
    WriteArray(obs.get(), "proprio", d.proprio, {t, kProprioSize}, false, fr, gz, file);
    WriteArray(obs.get(), "instruction_tokens", d.instruction_tokens, {t, kInstructionLength}, false, fr, gz, file);
  }
  WriteArray(id, "actions", d.actions, {t, k * kCommandSize}, false, fr, gz, file);
  WriteArray(id, "action_mask", d.action_mask, {t, k}, false, fr, gz, file);
  WriteArray(id, "option", d.option, {t}, false, fr, gz, file);
  WriteArray(id, "option_chunk", d.option_chunk, {t, k}, false, fr, gz, file);
  std::vector<uint8_t> dones(t, 0);
  if (t > 0) dones.back() = 1;
  WriteArray(id, "dones", dones, {t}, false, fr, gz, file);
  {
    Hdf5Handle sign = MakeGroup(id, "sign", file);
    WriteArray(sign.get(), "target", d.sign_target, {t, 3}, false, fr, gz, file);
    WriteArray(sign.get(), "gate_target", d.gate_target, {t}, false, fr, gz, file);
    WriteArray(sign.get(), "s_phys", d.s_phys, {t}, false, fr, gz, file);
    WriteArray(sign.get(), "d_m", d.d_m, {t}, false, fr, gz, file);
    WriteArray(sign.get(), "d_star_m", d.d_star_m, {t}, false, fr, gz, file);
    WriteArray(sign.get(), "in_band", d.in_band, {t}, false, fr, gz, file);
    WriteArray(sign.get(), "regime", d.regime, {t}, false, fr, gz, file);
    WriteArray(sign.get(), "visible_fraction", d.visible_fraction, {t}, false, fr, gz, file);
  }
  {
    Hdf5Handle slow = MakeGroup(id, "slow", file);
    WriteArray(slow.get(), "t_s", d.slow_t_s, {t}, false, fr, gz, file);
    WriteArray(slow.get(), "fast_index", d.slow_fast_index, {t}, false, fr, gz, file);
  }
  {
    Hdf5Handle fast = MakeGroup(id, "fast", file);
    WriteArray(fast.get(), "t_s", d.fast_t_s, {n}, false, fr, gz, file);
    WriteArray(fast.get(), "proprio", d.fast_proprio, {n, kProprioSize}, false, fr, gz, file);
    WriteArray(fast.get(), "command", d.fast_command, {n, kCommandSize}, false, fr, gz, file);
    WriteArray(fast.get(), "option", d.fast_option, {n}, false, fr, gz, file);
    WriteArray(fast.get(), "slow_index", d.fast_slow_index, {n}, false, fr, gz, file);
    // Only in rollout episodes, so files without rollouts keep their bytes.
    if (d.rollout) {
      WriteArray(fast.get(), "executed_option", d.executed_option, {n}, false, fr, gz, file);
      WriteArray(fast.get(), "executed_command", d.executed_command, {n, kCommandSize}, false, fr, gz, file);
    }
  }
  if (d.rollout) WriteScalarAttr<uint8_t>(id, "rollout", 1, file);
  impl_->total += static_cast<int64_t>(t);
}

void DatasetWriter::Finish(const std::map<std::string, std::vector<std::string>>& masks, const Json& meta) {
  const std::string& file = impl_->file;
  WriteInt64Attr(impl_->data.get(), "total", impl_->total, file);
  {
    Hdf5Handle mask = MakeGroup(impl_->f.get(), "mask", file);
    for (const auto& [split, names] : masks) WriteNames(mask.get(), split, names, file);
  }
  {
    Hdf5Handle m = MakeGroup(impl_->f.get(), "meta", file);
    WriteStringAttr(m.get(), "info", meta.dump(2), file);
  }
  impl_->data.Reset();
  Check(H5Fflush(impl_->f.get(), H5F_SCOPE_GLOBAL), file, "cannot flush the output file");
  impl_->f.Reset();
}

void DatasetWriter::FinishPart(const Json& info) {
  const std::string& file = impl_->file;
  WriteInt64Attr(impl_->data.get(), "total", impl_->total, file);
  {
    Hdf5Handle m = MakeGroup(impl_->f.get(), "part", file);
    WriteStringAttr(m.get(), "info", info.dump(2), file);
  }
  impl_->data.Reset();
  Check(H5Fflush(impl_->f.get(), H5F_SCOPE_GLOBAL), file, "cannot flush the part file");
  impl_->f.Reset();
}

// ---- Readers -------------------------------------------------------------------

std::string DatasetInfo::ToText() const {
  std::string out =
      fmt::format("{}: seereach dataset '{}', {} demos, {} slow ticks, {} fast ticks, {:.2f} MB\n", file.string(),
                  meta.value("name", ""), demos, slow_ticks, fast_ticks, static_cast<double>(file_bytes) / 1e6);
  out += "splits:";
  for (const auto& [k, v] : masks) out += fmt::format(" {} {}", k, v.size());
  const int64_t total = std::max<int64_t>(slow_ticks, 1);
  out += fmt::format("\nsign targets (argmax): helps {} ({:.1f} %), hurts {} ({:.1f} %), ambiguous {} ({:.1f} %)\n",
                     sign_counts[0], 100.0 * sign_counts[0] / total, sign_counts[1], 100.0 * sign_counts[1] / total,
                     sign_counts[2], 100.0 * sign_counts[2] / total);
  const Json& s = meta.at("sampling");
  out += fmt::format("sampling: {} (F = {}, eps = {}); in band: {:.1f} % of samples, {:.1f} % of starts\n",
                     s.value("strategy", ""), s.value("boundary_fraction", 0.0), s.value("band_eps", 0.0),
                     100.0 * in_band / total, 100.0 * s.value("start_in_band_share", 0.0));
  if (rollout_demos > 0) {
    const Json& r = meta.at("config").at("rollout");
    out += fmt::format("rollouts: {} demos driven by the model {} (SHA-256 {}), which harvested {} ({:.1f} %)\n",
                       rollout_demos, r.value("policy", ""), r.value("policy_sha256", "").substr(0, 12),
                       rollout_successes, 100.0 * rollout_successes / rollout_demos);
  }
  out += fmt::format("config hash {}, {}", meta.value("config_hash", ""), meta.value("program_version", ""));
  return out;
}

DatasetInfo ReadDatasetInfo(const fs::path& path) {
  DatasetInfo info;
  info.file = path;
  Hdf5Handle f = OpenDataset(path, &info.meta);
  const std::string file = path.string();
  Hdf5Handle mask(Check(H5Gopen2(f.get(), "mask", H5P_DEFAULT), file, "/mask"), H5Gclose);
  H5G_info_t gi;
  Check(H5Gget_info(mask.get(), &gi), file, "/mask");
  for (hsize_t i = 0; i < gi.nlinks; ++i) {
    char name[256];
    H5Lget_name_by_idx(mask.get(), ".", H5_INDEX_NAME, H5_ITER_INC, i, name, sizeof(name), H5P_DEFAULT);
    info.masks[name] = ReadNames(mask.get(), name, file);
  }
  Hdf5Handle data(Check(H5Gopen2(f.get(), "data", H5P_DEFAULT), file, "/data"), H5Gclose);
  Check(H5Gget_info(data.get(), &gi), file, "/data");
  info.demos = static_cast<int>(gi.nlinks);
  for (hsize_t i = 0; i < gi.nlinks; ++i) {
    char name[256];
    H5Lget_name_by_idx(data.get(), ".", H5_INDEX_NAME, H5_ITER_INC, i, name, sizeof(name), H5P_DEFAULT);
    const std::string demo = name;
    const std::vector<float> target = ReadArray<float>(data.get(), demo + "/sign/target", file);
    const std::vector<uint8_t> band = ReadArray<uint8_t>(data.get(), demo + "/sign/in_band", file);
    info.slow_ticks += static_cast<int64_t>(band.size());
    info.fast_ticks += ReadInt64Attr(data.get(), name, "num_fast_ticks", file);
    for (uint8_t b : band) info.in_band += b;
    if (H5Aexists_by_name(data.get(), name, "rollout", H5P_DEFAULT) > 0) {
      const bool rollout = ReadScalarAttr<uint8_t>(data.get(), name, "rollout", file) != 0;
      info.rollout_demos += rollout;
      info.rollout_successes += rollout && ReadScalarAttr<uint8_t>(data.get(), name, "success", file) != 0;
    }
    for (size_t j = 0; j + 2 < target.size(); j += 3) {
      info.sign_counts[std::max_element(target.begin() + j, target.begin() + j + 3) - (target.begin() + j)]++;
    }
  }
  info.file_bytes = fs::file_size(path);
  return info;
}

namespace {

// One /data/demo_<id> group of a dataset or part file.
DemoRecord ReadDemoGroup(hid_t f, const std::string& file, int64_t episode_id) {
  const std::string g = fmt::format("data/demo_{}", episode_id);
  if (!Exists(f, g)) Fail(file, fmt::format("no demo {} (demo_{}) in the file", episode_id, episode_id));
  Hdf5Handle demo(Check(H5Gopen2(f, g.c_str(), H5P_DEFAULT), file, g), H5Gclose);
  const hid_t id = demo.get();
  DemoRecord d;
  d.episode_id = episode_id;
  d.cultivar = ReadStringAttr(id, ".", "cultivar", file);
  d.scene_seed = static_cast<uint64_t>(ReadInt64Attr(id, ".", "scene_seed", file));
  d.target_bunch = static_cast<int>(ReadInt64Attr(id, ".", "target_bunch", file));
  d.target_bunch_instance_id = static_cast<int32_t>(ReadInt64Attr(id, ".", "target_bunch_instance_id", file));
  d.episode_seed = static_cast<uint64_t>(ReadInt64Attr(id, ".", "episode_seed", file));
  d.start_kind = ReadStringAttr(id, ".", "start_kind", file);
  d.split = ReadStringAttr(id, ".", "split", file);
  d.instruction = ReadStringAttr(id, ".", "instruction", file);
  d.result = ReadStringAttr(id, ".", "result", file);
  d.success = ReadScalarAttr<uint8_t>(id, ".", "success", file) != 0;
  d.cycle_time_s = ReadScalarAttr<double>(id, ".", "cycle_time_s", file);
  {
    Hdf5Handle attr(Check(H5Aopen_by_name(id, ".", "start_camera_centre_m", H5P_DEFAULT, H5P_DEFAULT), file, "start"),
                    H5Aclose);
    Check(H5Aread(attr.get(), H5T_NATIVE_DOUBLE, d.start_camera_centre_m.data()), file, "start_camera_centre_m");
  }
  d.start_extension_m = ReadScalarAttr<double>(id, ".", "start_extension_m", file);
  d.start_heading_offset_rad = ReadScalarAttr<double>(id, ".", "start_heading_offset_rad", file);
  std::vector<hsize_t> dims;
  d.rgb = ReadArray<uint8_t>(id, "obs/rgb", file, &dims);
  if (dims.size() != 4 || dims[3] != 3) Fail(file, g + "/obs/rgb: expected T x H x W x 3");
  d.height = static_cast<int>(dims[1]);
  d.width = static_cast<int>(dims[2]);
  d.depth_mm = ReadArray<uint16_t>(id, "obs/depth_mm", file);
  d.proprio = ReadArray<float>(id, "obs/proprio", file);
  d.instruction_tokens = ReadArray<int32_t>(id, "obs/instruction_tokens", file);
  d.actions = ReadArray<float>(id, "actions", file);
  d.action_mask = ReadArray<uint8_t>(id, "action_mask", file);
  d.option = ReadArray<int8_t>(id, "option", file);
  d.option_chunk = ReadArray<int8_t>(id, "option_chunk", file);
  d.sign_target = ReadArray<float>(id, "sign/target", file);
  d.gate_target = ReadArray<float>(id, "sign/gate_target", file);
  d.s_phys = ReadArray<int8_t>(id, "sign/s_phys", file);
  d.d_m = ReadArray<float>(id, "sign/d_m", file);
  d.d_star_m = ReadArray<float>(id, "sign/d_star_m", file);
  d.in_band = ReadArray<uint8_t>(id, "sign/in_band", file);
  d.regime = ReadArray<uint8_t>(id, "sign/regime", file);
  d.visible_fraction = ReadArray<float>(id, "sign/visible_fraction", file);
  d.slow_t_s = ReadArray<double>(id, "slow/t_s", file);
  d.slow_fast_index = ReadArray<int32_t>(id, "slow/fast_index", file);
  d.fast_t_s = ReadArray<double>(id, "fast/t_s", file);
  d.fast_proprio = ReadArray<float>(id, "fast/proprio", file);
  d.fast_command = ReadArray<double>(id, "fast/command", file);
  d.fast_option = ReadArray<int8_t>(id, "fast/option", file);
  d.fast_slow_index = ReadArray<int32_t>(id, "fast/slow_index", file);
  d.rollout =
      H5Aexists_by_name(id, ".", "rollout", H5P_DEFAULT) > 0 && ReadScalarAttr<uint8_t>(id, ".", "rollout", file) != 0;
  if (d.rollout) {
    d.executed_option = ReadArray<int8_t>(id, "fast/executed_option", file);
    d.executed_command = ReadArray<double>(id, "fast/executed_command", file);
    const size_t n = d.fast_t_s.size();
    if (d.executed_option.size() != n || d.executed_command.size() != n * kCommandSize) {
      Fail(file,
           fmt::format("{}/fast/executed_option, executed_command: {} and {} values for {} fast ticks (expected {} "
                       "and {})",
                       g, d.executed_option.size(), d.executed_command.size(), n, n, n * kCommandSize));
    }
    for (size_t i = 0; i < n; ++i) {
      if (d.executed_option[i] < 0 || d.executed_option[i] >= sim::kNumHarvestOptions) {
        Fail(file, fmt::format("{}/fast/executed_option[{}]: option {} is not one of the {} options", g, i,
                               d.executed_option[i], sim::kNumHarvestOptions));
      }
    }
  }
  return d;
}

// Opens a part file read-only and checks its /part info.
Hdf5Handle OpenPart(const fs::path& path, Json* info) {
  SilenceHdf5();
  const std::string file = path.string();
  if (!fs::is_regular_file(path)) Fail(file, "no such part file");
  if (H5Fis_hdf5(file.c_str()) <= 0) Fail(file, "not an HDF5 file (or its first bytes are damaged)");
  Hdf5Handle f(H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!f.valid()) Fail(file, "cannot open the HDF5 file: truncated or corrupt");
  if (!Exists(f.get(), "part") || !Exists(f.get(), "data")) Fail(file, "not a seereach dataset part (no /part, /data)");
  Json j;
  try {
    j = Json::parse(ReadStringAttr(f.get(), "part", "info", file));
  } catch (const Json::parse_error& e) {
    Fail(file, std::string("/part attribute info is not JSON: ") + e.what());
  }
  const std::vector<Issue> issues = ValidateJsonSchema(j, "dataset_part.schema.json", file + " /part info");
  if (!issues.empty()) throw InputError(issues);
  *info = std::move(j);
  return f;
}

}  // namespace

DemoRecord ReadDemo(const fs::path& path, int64_t episode_id) {
  Json meta;
  Hdf5Handle f = OpenDataset(path, &meta);
  return ReadDemoGroup(f.get(), path.string(), episode_id);
}

Json ReadPartInfo(const fs::path& path) {
  Json info;
  OpenPart(path, &info);
  return info;
}

std::vector<DemoRecord> ReadPartDemos(const fs::path& path, Json* info) {
  Hdf5Handle f = OpenPart(path, info);
  std::vector<DemoRecord> demos;
  for (const Json& id : info->at("episode_ids"))
    demos.push_back(ReadDemoGroup(f.get(), path.string(), id.get<int64_t>()));
  return demos;
}

Json ReadDatasetMeta(const fs::path& path) {
  Json meta;
  OpenDataset(path, &meta);
  return meta;
}

}  // namespace seereach::dataset
