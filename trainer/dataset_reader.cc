// The trainer's HDF5 reader (libhdf5 C API): one split into memory, every
// shape checked against /meta so that a file of another layout is refused
// before training starts.

#include "trainer/dataset_reader.h"

#include <cmath>
#include <cstring>

#include <fmt/format.h>
#include <hdf5.h>

#include "core/sha256.h"
#include "dataset/dataset.h"
#include "dataset/dataset_io.h"
#include "dataset/hdf5_handle.h"

namespace fs = std::filesystem;

namespace seereach::trainer {
namespace {

using dataset::Hdf5Handle;
[[noreturn]] void Fail(const std::string& file, const std::string& item, const std::string& what) {
  throw InputError(Issue{file, item, "", what});
}

// Appends dataset `path` of group `demo` to `out`, checking its shape is
// rows x row_shape.
template <typename T>
void Append(hid_t demo, const std::string& demo_name, const std::string& path, int64_t rows,
            const std::vector<hsize_t>& row_shape, const std::string& file, std::vector<T>* out) {
  const std::string where = demo_name + "/" + path;
  if (H5Lexists(demo, path.substr(0, path.find('/')).c_str(), H5P_DEFAULT) <= 0 ||
      H5Lexists(demo, path.c_str(), H5P_DEFAULT) <= 0) {
    Fail(file, where, "missing");
  }
  Hdf5Handle set(H5Dopen2(demo, path.c_str(), H5P_DEFAULT), H5Dclose);
  if (set.get() < 0) Fail(file, where, "cannot open");
  Hdf5Handle space(H5Dget_space(set.get()), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  std::vector<hsize_t> dims(std::max(rank, 0));
  H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
  std::vector<hsize_t> expected{static_cast<hsize_t>(rows)};
  expected.insert(expected.end(), row_shape.begin(), row_shape.end());
  if (dims != expected) {
    Fail(file, where, fmt::format("shape {} where the layout says {}", fmt::join(dims, "x"), fmt::join(expected, "x")));
  }
  size_t count = 1;
  for (hsize_t d : dims) count *= d;
  const size_t offset = out->size();
  out->resize(offset + count);
  if (count > 0 &&
      H5Dread(set.get(), dataset::Hdf5NativeType<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, out->data() + offset) < 0) {
    Fail(file, where, "cannot read (truncated or corrupt file)");
  }
}

std::vector<std::string> ReadMask(hid_t f, const std::string& split, const std::string& file) {
  const std::string path = "mask/" + split;
  if (H5Lexists(f, "mask", H5P_DEFAULT) <= 0 || H5Lexists(f, path.c_str(), H5P_DEFAULT) <= 0) {
    Fail(file, "/" + path, "the dataset has no split '" + split + "'");
  }
  Hdf5Handle set(H5Dopen2(f, path.c_str(), H5P_DEFAULT), H5Dclose);
  Hdf5Handle type(H5Dget_type(set.get()), H5Tclose);
  if (H5Tget_class(type.get()) != H5T_STRING || H5Tis_variable_str(type.get()) > 0) {
    Fail(file, "/" + path, "not a list of fixed-length demo names");
  }
  const size_t width = H5Tget_size(type.get());
  Hdf5Handle space(H5Dget_space(set.get()), H5Sclose);
  hsize_t n = 0;
  H5Sget_simple_extent_dims(space.get(), &n, nullptr);
  std::vector<char> buffer(n * width);
  if (n > 0 && H5Dread(set.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()) < 0) {
    Fail(file, "/" + path, "cannot read");
  }
  std::vector<std::string> names;
  for (hsize_t i = 0; i < n; ++i) names.emplace_back(&buffer[i * width], strnlen(&buffer[i * width], width));
  return names;
}

// The fast ticks of one demo regrouped per slow tick (SplitData's fast_*).
void AppendFastTicks(hid_t demo, const std::string& demo_name, int64_t rows, int64_t fast_rows, int k,
                     const std::string& file, SplitData* s) {
  std::vector<int32_t> fast_index, slow_index;
  std::vector<int8_t> option_chunk;
  std::vector<float> proprio, command;
  Append<int32_t>(demo, demo_name, "slow/fast_index", rows, {}, file, &fast_index);
  Append<int32_t>(demo, demo_name, "fast/slow_index", fast_rows, {}, file, &slow_index);
  Append<int8_t>(demo, demo_name, "option_chunk", rows, {static_cast<hsize_t>(k)}, file, &option_chunk);
  Append<float>(demo, demo_name, "fast/proprio", fast_rows, {14}, file, &proprio);
  Append<float>(demo, demo_name, "fast/command", fast_rows, {6}, file, &command);
  for (int64_t t = 0; t < rows; ++t) {
    if (fast_index[t] < 0 || fast_index[t] >= fast_rows) {
      Fail(file, fmt::format("{}/slow/fast_index", demo_name),
           fmt::format("slow tick {}: fast tick {} outside 0..{}", t, fast_index[t], fast_rows - 1));
    }
    if (slow_index[fast_index[t]] != t) {
      Fail(file, fmt::format("{}/fast/slow_index", demo_name),
           fmt::format("fast tick {} (slow tick {}'s own) acts on slow tick {}", fast_index[t], t,
                       slow_index[fast_index[t]]));
    }
    for (int j = 0; j < k; ++j) {
      const int64_t f = fast_index[t] + j;
      const bool valid = f < fast_rows && slow_index[f] == t;
      s->fast_option.push_back(valid ? option_chunk[t * k + j] : int8_t{-1});
      for (int c = 0; c < 14; ++c) s->fast_proprio.push_back(valid ? proprio[f * 14 + c] : 0.0f);
      for (int i = 0; i < k; ++i) {
        const bool step = valid && f + i < fast_rows;
        s->fast_action_mask.push_back(step ? 1 : 0);
        for (int c = 0; c < 6; ++c) s->fast_actions.push_back(step ? command[(f + i) * 6 + c] : 0.0f);
      }
    }
  }
}

}  // namespace

std::string SplitData::SampleName(int64_t i) const {
  const std::string name = fmt::format("demo_{} slow tick {}", episode_id.at(i), tick.at(i));
  if (file_index.empty()) return name;
  return fs::path(files.at(file_index.at(i))).filename().string() + " " + name;
}

void CheckJoinable(const DatasetHeader& primary, const fs::path& primary_file, const DatasetHeader& extra,
                   const fs::path& extra_file) {
  auto fail = [&](const std::string& what) {
    Fail(extra_file.string(), "/meta", "cannot join the training on " + primary_file.string() + ": " + what);
  };
  if (extra.width != primary.width || extra.height != primary.height) {
    fail(
        fmt::format("its observations are {}x{}, not {}x{}", extra.width, extra.height, primary.width, primary.height));
  }
  if (extra.action_chunk != primary.action_chunk) {
    fail(fmt::format("its action chunk is {}, not {}", extra.action_chunk, primary.action_chunk));
  }
  if (extra.meta.at("vocabulary") != primary.meta.at("vocabulary")) fail("its instruction vocabulary differs");
}

void AppendSplit(const SplitData& more, SplitData* into) {
  if (into->file_index.empty()) into->file_index.assign(static_cast<size_t>(into->size), 0);
  const auto first_file = static_cast<uint8_t>(into->files.size());
  into->files.insert(into->files.end(), more.files.begin(), more.files.end());
  for (int64_t i = 0; i < more.size; ++i) {
    into->file_index.push_back(static_cast<uint8_t>(first_file + (more.file_index.empty() ? 0 : more.file_index[i])));
  }
  auto append = [](auto& a, const auto& b) { a.insert(a.end(), b.begin(), b.end()); };
  append(into->rgb, more.rgb);
  append(into->depth_mm, more.depth_mm);
  append(into->proprio, more.proprio);
  append(into->instruction, more.instruction);
  append(into->actions, more.actions);
  append(into->action_mask, more.action_mask);
  append(into->option, more.option);
  append(into->sign_target, more.sign_target);
  append(into->gate_target, more.gate_target);
  append(into->in_band, more.in_band);
  append(into->visible_fraction, more.visible_fraction);
  append(into->episode_id, more.episode_id);
  append(into->tick, more.tick);
  append(into->fast_proprio, more.fast_proprio);
  append(into->fast_option, more.fast_option);
  append(into->fast_actions, more.fast_actions);
  append(into->fast_action_mask, more.fast_action_mask);
  into->size += more.size;
}

std::string AggregateDatasetHash(const std::vector<std::string>& config_hashes) {
  if (config_hashes.size() == 1) return config_hashes.front();
  std::string joined = "aggregate:";
  for (size_t i = 0; i < config_hashes.size(); ++i) joined += (i ? "+" : "") + config_hashes[i];
  return Sha256OfBytes(joined);
}

DatasetHeader ReadDatasetHeader(const fs::path& file) {
  DatasetHeader h;
  h.meta = dataset::ReadDatasetMeta(file);  // format, layout version, schema
  h.config_hash = h.meta.at("config_hash").get<std::string>();
  h.vocab_size = static_cast<int>(h.meta.at("vocabulary").size());
  const Json& config = h.meta.at("config");
  h.action_chunk = config.at("action_chunk").get<int>();
  h.width = config.at("observation").at("width").get<int>();
  h.height = config.at("observation").at("height").get<int>();
  if (h.vocab_size < 1) Fail(file.string(), "/meta", "empty vocabulary");
  return h;
}

SplitData ReadSplit(const fs::path& path, const DatasetHeader& header, const std::string& split) {
  const std::string file = path.string();
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  Hdf5Handle f(H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (f.get() < 0) Fail(file, "", "cannot open the HDF5 file");
  const std::vector<std::string> demos = ReadMask(f.get(), split, file);
  if (demos.empty()) Fail(file, "/mask/" + split, "split '" + split + "' has no demos");
  SplitData s;
  s.split = split;
  s.files = {file};
  s.height = header.height;
  s.width = header.width;
  s.action_chunk = header.action_chunk;
  const hsize_t h = header.height, w = header.width, k = header.action_chunk;
  for (const std::string& demo_name : demos) {
    const std::string group_path = "data/" + demo_name;
    if (H5Lexists(f.get(), group_path.c_str(), H5P_DEFAULT) <= 0) {
      Fail(file, "/mask/" + split, "names '" + demo_name + "', which is not in /data");
    }
    Hdf5Handle g(H5Gopen2(f.get(), group_path.c_str(), H5P_DEFAULT), H5Gclose);
    int64_t rows = 0, fast_rows = 0;
    int32_t episode_id = 0;
    {
      Hdf5Handle a(H5Aopen(g.get(), "num_samples", H5P_DEFAULT), H5Aclose);
      if (a.get() < 0 || H5Aread(a.get(), H5T_NATIVE_INT64, &rows) < 0)
        Fail(file, demo_name, "no num_samples attribute");
      Hdf5Handle b(H5Aopen(g.get(), "episode_id", H5P_DEFAULT), H5Aclose);
      if (b.get() < 0 || H5Aread(b.get(), H5T_NATIVE_INT32, &episode_id) < 0) {
        Fail(file, demo_name, "no episode_id attribute");
      }
      Hdf5Handle c(H5Aopen(g.get(), "num_fast_ticks", H5P_DEFAULT), H5Aclose);
      if (c.get() < 0 || H5Aread(c.get(), H5T_NATIVE_INT64, &fast_rows) < 0) {
        Fail(file, demo_name, "no num_fast_ticks attribute");
      }
    }
    Append<uint8_t>(g.get(), demo_name, "obs/rgb", rows, {h, w, 3}, file, &s.rgb);
    Append<uint16_t>(g.get(), demo_name, "obs/depth_mm", rows, {h, w}, file, &s.depth_mm);
    Append<float>(g.get(), demo_name, "obs/proprio", rows, {14}, file, &s.proprio);
    Append<int32_t>(g.get(), demo_name, "obs/instruction_tokens", rows, {16}, file, &s.instruction);
    Append<float>(g.get(), demo_name, "actions", rows, {6 * k}, file, &s.actions);
    Append<uint8_t>(g.get(), demo_name, "action_mask", rows, {k}, file, &s.action_mask);
    Append<int8_t>(g.get(), demo_name, "option", rows, {}, file, &s.option);
    Append<float>(g.get(), demo_name, "sign/target", rows, {3}, file, &s.sign_target);
    Append<float>(g.get(), demo_name, "sign/gate_target", rows, {}, file, &s.gate_target);
    Append<uint8_t>(g.get(), demo_name, "sign/in_band", rows, {}, file, &s.in_band);
    Append<float>(g.get(), demo_name, "sign/visible_fraction", rows, {}, file, &s.visible_fraction);
    AppendFastTicks(g.get(), demo_name, rows, fast_rows, static_cast<int>(k), file, &s);
    for (int64_t t = 0; t < rows; ++t) {
      s.episode_id.push_back(episode_id);
      s.tick.push_back(static_cast<int32_t>(t));
    }
    s.size += rows;
  }
  if (s.size == 0) Fail(file, "/mask/" + split, "split '" + split + "' has no samples");
  for (int64_t i = 0; i < s.size; ++i) {
    if (s.option[i] < 0 || s.option[i] >= 8) {
      Fail(file, s.SampleName(i), fmt::format("option {} outside 0..7", s.option[i]));
    }
    for (int64_t j = i * s.action_chunk; j < (i + 1) * s.action_chunk; ++j) {
      if (s.fast_option[j] < -1 || s.fast_option[j] >= 8) {
        Fail(file, s.SampleName(i), fmt::format("option_chunk {} outside -1..7", s.fast_option[j]));
      }
    }
    for (int j = 0; j < 16; ++j) {
      const int32_t id = s.instruction[i * 16 + j];
      if (id < 0 || id >= header.vocab_size) {
        Fail(file, s.SampleName(i),
             fmt::format("instruction token {} outside the vocabulary of {}", id, header.vocab_size));
      }
    }
  }
  return s;
}

}  // namespace seereach::trainer
