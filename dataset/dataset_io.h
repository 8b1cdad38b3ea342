#pragma once
// The HDF5 side of the dataset library, behind plain C++ types so that the
// HDF5 headers stay inside dataset_hdf5.cc (docs/dataset-format.md).

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/json.h"
#include "dataset/dataset.h"

namespace seereach::dataset {

struct WriterSettings {
  int action_chunk = 5;
  int gzip_level = 4;
  int frames_per_chunk = 8;
  Json env_args;  // /data attribute env_args (robomimic), JSON text
};

// Writes one dataset file: demos in order, then the masks and the meta
// group. Nothing in the file carries a time stamp, so the same demos give
// the same bytes.
class DatasetWriter {
 public:
  // Throws InputError naming `path` when it cannot be created.
  DatasetWriter(const std::filesystem::path& path, const WriterSettings& settings);
  ~DatasetWriter();
  DatasetWriter(const DatasetWriter&) = delete;
  DatasetWriter& operator=(const DatasetWriter&) = delete;
  void WriteDemo(const DemoRecord& demo);
  // masks: split -> demo names; meta: /meta attribute "info".
  void Finish(const std::map<std::string, std::vector<std::string>>& masks, const Json& meta);
  // A part file instead (one scene's demos of a resumable or sharded build):
  // /data as above and /part attribute "info" (schemas/dataset_part.schema.json).
  void FinishPart(const Json& info);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The /meta attribute "info" of a dataset file, checked (ReadDatasetInfo's checks).
Json ReadDatasetMeta(const std::filesystem::path& path);

// A part file's /part info, checked; and its demos in episode order.
// Throw InputError naming the file for a missing, truncated or foreign file.
Json ReadPartInfo(const std::filesystem::path& path);
std::vector<DemoRecord> ReadPartDemos(const std::filesystem::path& path, Json* info);

}  // namespace seereach::dataset
