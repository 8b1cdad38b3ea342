#pragma once
// Reads one split of a training dataset (docs/dataset-format.md) into
// memory with libhdf5, checking the layout version and the shapes against
// /meta. libtorch-free: batches are assembled from these arrays by the
// trainer's loader.

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/json.h"

namespace seereach::trainer {

// Every slow-tick sample of a split, concatenated demo after demo (in the
// mask's order), row-major as in the file.
struct SplitData {
  std::string split;
  int64_t size = 0;  // samples
  int height = 0, width = 0, action_chunk = 0;
  std::vector<uint8_t> rgb;             // size x H x W x 3
  std::vector<uint16_t> depth_mm;       // size x H x W
  std::vector<float> proprio;           // size x 14
  std::vector<int32_t> instruction;     // size x 16
  std::vector<float> actions;           // size x 6K
  std::vector<uint8_t> action_mask;     // size x K
  std::vector<int8_t> option;           // size
  std::vector<float> sign_target;       // size x 3
  std::vector<float> gate_target;       // size
  std::vector<uint8_t> in_band;         // size
  std::vector<float> visible_fraction;  // size
  std::vector<int32_t> episode_id;      // size: the demo_N each sample came from
  std::vector<int32_t> tick;            // size: its slow tick within the demo
  // The K fast ticks that act on this slow tick's features (fast/slow_index
  // equal to it), as the runtime's fast branch sees them: tick k of sample
  // i is row i*K + k. A tick past the episode's end (or one that uses
  // another slow tick's features) has option -1, zero proprioception and an
  // all-zero mask.
  std::vector<float> fast_proprio;        // size x K x 14
  std::vector<int8_t> fast_option;        // size x K, -1 = no such tick
  std::vector<float> fast_actions;        // size x K x 6K: the commands of the K fast ticks from that tick on
  std::vector<uint8_t> fast_action_mask;  // size x K x K

  // The files the samples come from and, once several are joined
  // (AppendSplit), each sample's index into them.
  std::vector<std::string> files;
  std::vector<uint8_t> file_index;  // size, or empty with one file

  // "demo_12 slow tick 3" ("B.h5 demo_12 slow tick 3" when several files
  // are joined), for messages naming a sample.
  std::string SampleName(int64_t i) const;
};

struct DatasetHeader {
  Json meta;  // /meta info, checked against its schema
  std::string config_hash;
  int vocab_size = 0;
  int action_chunk = 0;
  int height = 0, width = 0;
};

// Throws InputError naming the file: not a dataset, another layout version.
DatasetHeader ReadDatasetHeader(const std::filesystem::path& file);
// Throws InputError naming the file and the split or dataset: a missing or
// empty split, shapes that disagree with /meta, option ids out of range.
SplitData ReadSplit(const std::filesystem::path& file, const DatasetHeader& header, const std::string& split);

// Whether a dataset can join another's training (TrainConfig's
// extra_datasets): the same observation size, action chunk and instruction
// vocabulary. Throws InputError naming `extra_file` and what differs.
void CheckJoinable(const DatasetHeader& primary, const std::filesystem::path& primary_file, const DatasetHeader& extra,
                   const std::filesystem::path& extra_file);
// Appends `more`'s samples to `into` (same split, joinable datasets).
void AppendSplit(const SplitData& more, SplitData* into);
// What a model trained on several datasets records as its dataset_hash:
// the one hash itself, else SHA-256 of "aggregate:" and the hashes in order
// joined by '+'.
std::string AggregateDatasetHash(const std::vector<std::string>& config_hashes);

}  // namespace seereach::trainer
