#pragma once
// Training datasets: expert episodes of the harvest simulator with sign
// targets from the simulator's truth, in HDF5 laid out like robomimic's
// files (docs/dataset-format.md).
//
// A dataset is built from a configuration (cultivars x scene seeds x
// bunches x episodes per bunch, a start sampling strategy, splits) and is a
// deterministic function of it: the same configuration gives the same bytes
// for any thread count. HDF5 stays inside this library's .cc files.

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/json.h"
#include "sim/harvest.h"

namespace seereach::dataset {

inline constexpr int kDatasetFormatVersion = 1;
inline constexpr int kProprioSize = 14;
inline constexpr int kCommandSize =
    6;  // base (forward, lateral, yaw rate) + arm (extension rate, wrist yaw, wrist pitch rates)
inline constexpr int kInstructionLength = 16;
// Regime codes of a slow tick (docs/dataset-format.md "Sign targets").
enum class ViewRegime : uint8_t { kNone = 0, kLateral = 1, kNearAxis = 2 };
const char* ViewRegimeName(ViewRegime regime);
const std::vector<std::string>& ProprioNames();

enum class StartStrategy { kBoundary, kUniform };

struct DatasetConfig {
  std::string name = "dataset";
  uint64_t seed = 0;
  std::vector<std::string> cultivars = {"medium_leaf"};
  std::vector<uint64_t> scene_seeds;
  int bunches_per_scene = 4;
  int episodes_per_bunch = 2;
  StartStrategy strategy = StartStrategy::kBoundary;
  double boundary_fraction = 0.6;  // F: share of episodes started inside (1 +- eps) d*
  double band_eps = 0.1;           // eps
  std::string sign_source = "truth";
  int action_chunk = 5;  // fast ticks of commands per slow tick
  // At a fast tick where the expert switches options, the probability that
  // the simulator runs the previous tick's action once more. The dataset
  // still records the expert's choice, so the demonstrations also visit the
  // states one tick past each switch, where a policy that imitates them
  // lands when it switches late (and learns to switch from there).
  double expert_switch_delay_probability = 0.0;
  // Rollout episodes (DAgger-style): in a share `rollout_fraction` of the
  // episodes an exported model (`rollout_policy`, a .srm file) drives the
  // robot while the file records what the expert, planning again at every
  // slow tick from where the model took it, would have done. The others
  // are the expert's own episodes, as without rollouts.
  double rollout_fraction = 0.0;
  std::string rollout_policy;                 // as written in the configuration
  std::filesystem::path rollout_policy_file;  // resolved against the configuration's folder
  std::string rollout_policy_sha256;          // of the model file; part of the configuration hash
  // Splits by bunch: fractions of train / valid / test, scene seeds assigned
  // to a split outright, and a cultivar held out whole.
  double train_fraction = 0.8;
  double valid_fraction = 0.1;
  double test_fraction = 0.1;
  std::map<std::string, std::vector<uint64_t>> assign;  // split -> scene seeds
  std::string held_out_cultivar;
  int gzip_level = 4;
  int frames_per_chunk = 8;
  sim::HarvestOptions harvest;
  Json document;  // the configuration as read (hashed into the file)

  bool IsValid(std::string* error) const;
  Json ToJson() const;  // the effective configuration, every key
};

// Reads DATASET.yaml; throws UsageError naming the key and its line for
// unknown keys, wrong types and meaningless values (a bunch in two splits).
DatasetConfig LoadDatasetConfig(const std::filesystem::path& file);
DatasetConfig DatasetConfigFromJson(const Json& document, const std::string& file,
                                    const std::map<std::string, int>& lines);
// Resolves `rollout.policy` against `base_dir` (the configuration's folder)
// and records the model file's SHA-256, refusing a pinned one that differs;
// nothing without rollouts. LoadDatasetConfig calls it; callers of
// DatasetConfigFromJson on a configuration file call it themselves. Throws
// UsageError starting with `where`.
void ResolveRolloutPolicy(const std::filesystem::path& base_dir, const std::string& where, DatasetConfig* config);

// One episode as stored.
struct DemoRecord {
  int64_t episode_id = 0;  // 1-based: demo_<episode_id>
  std::string cultivar;
  uint64_t scene_seed = 0;
  int target_bunch = 0;
  int32_t target_bunch_instance_id = 0;
  uint64_t episode_seed = 0;
  std::string start_kind;  // "boundary" or "uniform"
  std::string split;
  std::string instruction;
  std::string result;
  bool success = false;
  double cycle_time_s = 0.0;
  std::array<double, 3> start_camera_centre_m = {0, 0, 0};
  double start_extension_m = 0.0;
  double start_heading_offset_rad = 0.0;
  int width = 0, height = 0;
  // Per slow tick (T).
  std::vector<double> slow_t_s;
  std::vector<int32_t> slow_fast_index;     // the fast tick at which the observation was taken
  std::vector<uint8_t> rgb;                 // T x H x W x 3
  std::vector<uint16_t> depth_mm;           // T x H x W
  std::vector<float> proprio;               // T x kProprioSize
  std::vector<int32_t> instruction_tokens;  // T x kInstructionLength, <pad> = 0
  std::vector<float> actions;               // T x chunk x kCommandSize
  std::vector<uint8_t> action_mask;         // T x chunk: 1 where the fast tick exists
  std::vector<int8_t> option;               // T: the expert's option at the slow tick
  std::vector<int8_t> option_chunk;         // T x chunk (-1 past the end)
  std::vector<float> sign_target;           // T x 3: helps, hurts, ambiguous
  std::vector<float> gate_target;           // T: E[s]
  std::vector<int8_t> s_phys;               // T
  std::vector<float> d_m, d_star_m;         // T (d_star NaN where no lateral leaf)
  std::vector<uint8_t> in_band, regime;     // T
  std::vector<float> visible_fraction;      // T
  // Per fast tick (N).
  std::vector<double> fast_t_s;
  std::vector<float> fast_proprio;       // N x kProprioSize
  std::vector<double> fast_command;      // N x kCommandSize, exact (replay)
  std::vector<int8_t> fast_option;       // N
  std::vector<int32_t> fast_slow_index;  // N
  // Rollout episodes only: what the simulator ran (the model's option and
  // commands), beside the expert's labels above.
  bool rollout = false;
  std::vector<int8_t> executed_option;   // N
  std::vector<double> executed_command;  // N x kCommandSize

  int num_slow() const { return static_cast<int>(slow_t_s.size()); }
  int num_fast() const { return static_cast<int>(fast_t_s.size()); }
};

// The planned episodes of a configuration (before simulation).
struct EpisodePlan {
  int cultivar_index = 0;
  int scene_index = 0;  // into scene_seeds
  sim::EpisodeSpec spec;
  bool boundary = false;
  bool boundary_fallback = false;  // no in-band start found: started uniform
  std::string split;
  bool rollout = false;  // the rollout model drives, the replanning expert labels
};

// d* of the line of sight from `camera` to `target` (the smallest d* of the
// lateral leaves ahead of the camera), the regime, and whether d is in band.
struct ViewTruth {
  double d_m = 0.0;
  std::optional<double> d_star_m;
  bool in_band = false;
  ViewRegime regime = ViewRegime::kNone;
};
ViewTruth ClassifyView(const sim::VineyardScene& scene, const Eigen::Vector3d& camera_world,
                       const Eigen::Vector3d& target_world, double target_radius_m, double band_eps);

// Split of a bunch (cultivar, scene seed, bunch id) under the configuration.
std::string BunchSplit(const DatasetConfig& config, const std::string& cultivar, uint64_t scene_seed, int bunch);

// A build simulates one scene (cultivar x scene seed) at a time into a part
// file in the work directory, then assembles the parts into the dataset
// file in scene order. Parts are written atomically, so an interrupted
// build continues with `resume`, and shards (scenes i with i % count ==
// index) can build the parts of one work directory in separate processes
// (a Slurm array); the assembled file is the same bytes either way.
struct DatasetBuildOptions {
  DatasetConfig config;
  std::filesystem::path config_file;
  std::filesystem::path out_file;
  std::filesystem::path work_dir;  // empty: <out_file>.parts beside the output
  int num_threads = 1;
  bool resume = false;  // reuse the parts of an interrupted build of the same configuration
  int shard_index = 0;  // build only this shard's parts and do not assemble (shard_count > 1)
  int shard_count = 1;
  bool keep_parts = false;  // keep the work directory after assembling
  bool IsValid(std::string* error) const;
  std::filesystem::path EffectiveWorkDir() const;
};

// "I/N" (0 <= I < N) or "slurm" (SLURM_ARRAY_TASK_ID of SLURM_ARRAY_TASK_COUNT
// tasks, ids from SLURM_ARRAY_TASK_MIN); throws UsageError otherwise.
std::pair<int, int> ParseShardSpec(const std::string& spec);

struct DatasetBuildSummary {
  int episodes = 0;
  int64_t slow_ticks = 0, fast_ticks = 0;
  int boundary_starts = 0, boundary_fallbacks = 0;
  int rollout_episodes = 0, rollout_successes = 0;  // episodes the rollout model drove, and its harvests
  double start_in_band_share = 0.0;                 // episodes whose first slow tick is in band
  double sample_in_band_share = 0.0;                // slow ticks in band
  std::map<std::string, int> demos_per_split;
  uintmax_t file_bytes = 0;
  double total_time_s = 0.0;
  std::filesystem::path out_file;
  int parts_built = 0, parts_reused = 0;
  bool assembled = false;  // false for a shard: its parts are in the work directory
  std::string ToText() const;
};

// Builds the parts that are missing (all of them, or the shard's), then,
// unless sharded, assembles options.out_file atomically (temporary file in
// the same directory, renamed at the end) and removes the work directory.
// Throws UsageError for bad options or a work directory left by another
// build without `resume`, InputError for an unwritable output or a part of
// another configuration.
DatasetBuildSummary BuildDataset(const DatasetBuildOptions& options);
// Assembles the dataset from a work directory whose parts are all present
// (after every shard has run); throws InputError naming the missing ones.
DatasetBuildSummary MergeDatasetParts(const DatasetBuildOptions& options);

// ---- Reading ---------------------------------------------------------------

struct DatasetInfo {
  std::filesystem::path file;
  Json meta;                                              // /meta attribute "info" (schemas/dataset_meta.schema.json)
  std::map<std::string, std::vector<std::string>> masks;  // split -> demo names
  int demos = 0;
  int64_t slow_ticks = 0, fast_ticks = 0;
  std::array<int64_t, 3> sign_counts = {0, 0, 0};  // argmax of the soft target: helps, hurts, ambiguous
  int64_t in_band = 0;
  int rollout_demos = 0, rollout_successes = 0;  // demos the rollout model drove, and its harvests
  uintmax_t file_bytes = 0;
  std::string ToText() const;
};

// Opens a dataset file; throws InputError naming the file for a missing,
// truncated or foreign HDF5 file or a layout of another version.
DatasetInfo ReadDatasetInfo(const std::filesystem::path& file);
// One demo by episode id (demo_<id>); throws InputError when absent.
DemoRecord ReadDemo(const std::filesystem::path& file, int64_t episode_id);

// PNG frames (rgb, depth) of one demo and an index.html with its sign
// targets and actions over time, into out_dir (atomically).
void ShowDemo(const std::filesystem::path& file, int64_t episode_id, const std::filesystem::path& out_dir);

// Re-simulates a stored demo from its start with its recorded commands and
// renders the observation of slow tick `slow_index` directly.
sim::Observation ReplayObservation(const std::filesystem::path& file, int64_t episode_id, int slow_index);

}  // namespace seereach::dataset
