#pragma once
// What the stages of `seereach experiment` leave for the report: one
// evaluation cell's episodes (schemas/experiment_cell.schema.json), one
// exported model's bench and offline sign accuracy, one dataset's split
// sizes. The report (experiment/report.h) reads only these.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "core/json.h"
#include "experiment/config.h"

namespace seereach::experiment {

struct EpisodeRecord {
  int index = 0;  // position in the suite: the same episode for every policy
  int64_t episode_id = 0;
  uint64_t scene_seed = 0;
  int bunch = 0;
  double d_m = 0.0;
  std::optional<double> d_star_m;
  bool in_band = false;
  int s_phys = 0;
  std::string result;
  bool success = false, undamaged = true, blind_cut = false, skip = false;
  double berry_loss = 0.0, cycle_time_s = 0.0;
  int options = 0;
  // The model's sign at the first slow tick (+1, -1, 0) and over every slow
  // tick, against s_phys; absent for policies without a sign output.
  std::optional<int> start_sign;
  int sign_ticks = 0, sign_correct = 0;
  std::string trajectory;  // relative to the cell folder; empty when none
};

struct CellResult {
  std::string key;
  std::filesystem::path dir;  // the cell's stage folder, relative to DIR
  std::string policy, type, family, variant, suite, cultivar, dataset;
  double width = 0.0;  // 0 for policies that are not trained
  uint64_t seed = 0;
  double gate_scale = 1.0;
  bool sweep = false;                                   // a cell of the slow-latency sweep
  double slow_latency_ms = 0.0, fast_latency_ms = 0.0;  // charged
  double seconds = 0.0;
  std::vector<EpisodeRecord> episodes;
  Json ToJson() const;
  static CellResult FromJson(const Json& j);
};

struct ModelResult {
  std::string policy, family, variant, dataset;
  double width = 0.0;
  uint64_t seed = 0;
  std::string export_key;
  Json bench;  // schemas/policy_bench.schema.json
  // Offline sign accuracy on the split dataset's test frames, per demo:
  // frames and correct ones, in band and outside.
  std::vector<double> in_n, in_correct, out_n, out_correct;
  std::vector<double> in_zero, out_zero;  // frames with s_phys = 0: what a constant "ambiguous" gets right
  Json train;                             // the training summary
  double train_seconds = 0.0;
};

struct DatasetResult {
  std::string name, key, base;
  int scene_count = 0;
  int train_demos = 0, valid_demos = 0, test_demos = 0;
  double build_seconds = 0.0;
};

struct RunFacts {
  std::string config_file;
  std::string config_hash;
  double seconds_this_run = 0.0;
};

}  // namespace seereach::experiment
