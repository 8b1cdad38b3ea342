#pragma once
// `seereach train`: the configuration (TRAIN.yaml), the training loop with
// checkpoints and resume, data-parallel ranks, and the throughput bench.
// libtorch-free header; docs/trainer.md describes every key and file.

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "core/json.h"
#include "trainer/model_config.h"

namespace seereach::trainer {

struct TrainConfig {
  Json document;  // the effective configuration (every key), recorded in the run
  std::filesystem::path dataset;
  // Datasets whose splits join `dataset`'s (DAgger's aggregation of
  // rounds); the model then records AggregateDatasetHash of all of them.
  std::vector<std::filesystem::path> extra_datasets;
  std::string train_split = "train";
  std::string valid_split = "valid";
  uint64_t seed = 1;
  int threads = 2;
  Variant variant = Variant::kFull;
  double width = 1.0;
  double lambda_sign = 1.0;
  double lambda_gate = 0.5;
  double lambda_cmd = 1.0;
  // alpha of the sign classes' weights in L_sign (losses.h SignClassWeights):
  // 0 = unweighted, 1 = inverse train-split frequency.
  double sign_class_balance = 0.0;
  // Which ticks supervise the fast part (option and command chunk):
  // "every_fast_tick" runs it on each of the K fast ticks after a slow tick,
  // on that tick's proprioception, as the runtime does; "slow_tick" only on
  // the slow tick itself (docs/trainer.md "Which ticks supervise").
  std::string action_ticks = "every_fast_tick";
  double lr = 1e-3;
  double weight_decay = 1e-4;
  double beta1 = 0.9, beta2 = 0.999;
  double grad_clip = 1.0;           // max global L2 norm; 0 = off
  std::string schedule = "cosine";  // cosine | step | constant
  int warmup_steps = 0;
  double min_lr_fraction = 0.05;  // cosine: lr falls to this share of lr
  int step_size = 1000;           // step: lr *= gamma every step_size steps
  double gamma = 0.5;
  int64_t steps = 300;
  int batch_size = 32;
  int eval_every = 50;
  int checkpoint_every = 100;
  int log_every = 10;
  int early_stopping_patience = 0;  // evaluations without a better valid loss; 0 = off
  double color_jitter = 0.0;        // max relative brightness/contrast change per channel; 0 = off
  double depth_noise_mm = 0.0;      // sigma of added depth noise on valid readings; 0 = off

  bool IsValid(std::string* error) const;
  Json ToJson() const;
};

// Reads TRAIN.yaml (schemas/train_config.schema.json); errors name the key
// and its line; `dataset` is resolved against the file's directory.
TrainConfig LoadTrainConfig(const std::filesystem::path& file);
TrainConfig TrainConfigFromJson(const Json& document, const std::string& file, const std::filesystem::path& base_dir,
                                const std::map<std::string, int>& lines);

// Data-parallel placement: ranks from flags or Slurm (SLURM_PROCID,
// SLURM_NTASKS); rank 0 hosts the TCPStore.
struct DistributedOptions {
  int rank = 0;
  int world_size = 1;
  std::string master_addr = "127.0.0.1";
  int master_port = 29531;
  bool IsValid(std::string* error) const;
};
// Fills rank/world_size from SLURM_PROCID/SLURM_NTASKS when they are set
// and `options` still says a single process.
DistributedOptions DistributedFromEnvironment(DistributedOptions options);

struct TrainOptions {
  TrainConfig config;
  std::filesystem::path config_file;
  std::filesystem::path out_dir;
  bool resume = false;
  DistributedOptions distributed;
};

struct TrainSummary {
  int64_t start_step = 0;
  int64_t steps = 0;
  int64_t train_samples = 0, valid_samples = 0;
  double first_train_loss = 0.0, last_train_loss = 0.0;
  Json last_eval;                          // the last validation metrics
  double valid_majority_share = 0.0;       // share of the most frequent sign class in valid
  std::vector<double> sign_class_weights;  // helps, hurts, ambiguous; empty when unweighted
  double samples_per_s = 0.0;
  bool stopped_early = false;
  std::filesystem::path last_checkpoint;
  std::string ToText() const;
};

// Sizes libtorch's thread pools and OpenBLAS's; call once at process start, before any
// tensor work (set_num_interop_threads aborts afterwards).
void InitTorchThreads(int threads);

// Trains (or resumes) into out_dir: checkpoints/, metrics.csv, metrics.jsonl,
// curve.svg, train_config.json. Throws InputError / UsageError on bad input;
// nothing already in out_dir is overwritten by a refused run.
TrainSummary Train(const TrainOptions& options);

struct BenchRow {
  double width = 0.0;
  double samples_per_s = 0.0;  // median over repeats
  double step_ms = 0.0;
  int64_t slow_params = 0, fast_params = 0;
  int64_t slow_macs = 0, fast_macs = 0;
};
struct BenchOptions {
  std::vector<double> widths{0.25, 0.5, 1.0, 2.0};
  int image_size = 96;
  int batch_size = 32;
  int steps = 10;
  int repeats = 3;
  int action_chunk = 5;
};
// Training steps (forward, backward, AdamW) on random inputs of the
// configured size, per width.
std::vector<BenchRow> RunTrainBench(const BenchOptions& options);

}  // namespace seereach::trainer
