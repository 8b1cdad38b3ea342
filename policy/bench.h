#pragma once
// Latency of the runtime's two branches at batch 1 (`seereach policy
// bench`): percentiles over repeated runs on one thread each, optionally
// while a bounded competing CPU load runs, the rates they allow, FLOPs per
// branch and a labelled estimate for a Jetson Orin NX core from stated peak
// figures. Figures, not assertions: docs/BENCHMARKS.md reports them.

#include <atomic>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "policy/runtime.h"

namespace seereach::policy {

struct BenchOptions {
  int slow_iterations = 200;
  int fast_iterations = 2000;
  int warmup = 5;
  // Competing load: this many threads spinning on arithmetic for the whole
  // measurement, stopped when it ends (0 = idle only).
  int load_threads = 0;
  // Peak fp32 GFLOP/s of one core here and of one Orin NX core, for the estimate.
  double host_core_peak_gflops = 0.0;   // 0: not estimated
  double orin_core_peak_gflops = 32.0;  // Cortex-A78AE, 2 GHz x 2 x 128-bit FMA pipes
  bool IsValid(std::string* error) const;
};

struct LatencyStats {
  double p50_ms = 0, p99_ms = 0, max_ms = 0, mean_ms = 0;
  int runs = 0;
};
LatencyStats Summarize(std::vector<double> samples_ms);

struct BranchBench {
  LatencyStats slow, fast;
  double slow_rate_hz = 0, fast_rate_hz = 0;  // 1 / p99
};

struct BenchReport {
  std::string model;
  bool quantized = false;  // an int8 file
  std::string kernels;     // KernelIsaName(ActiveKernels()) while measured
  ModelConfig config;
  BranchFlops flops;
  BranchBench idle;
  BranchBench loaded;  // runs == 0 when no load was asked for
  int load_threads = 0;
  double orin_slow_p50_ms = 0, orin_fast_p50_ms = 0;  // estimates (0 when not asked)
  std::string ToText() const;
  std::string ToJson() const;
};

// The bench's inputs for a model (fixed seed): an image, a five-word
// instruction, proprioception around the mean.
struct BenchInputs {
  std::vector<float> rgbd, proprio;
  std::vector<int32_t> instruction;
};
BenchInputs MakeBenchInputs(const ModelConfig& config);

// Times batch-1 calls: options.warmup untimed, then slow_iterations calls of
// `slow` and fast_iterations of `fast`, each on its own clock reading.
BranchBench TimeBranches(const std::function<void()>& slow, const std::function<void()>& fast,
                         const BenchOptions& options);

// Busy threads (arithmetic spin) competing for the cores until destroyed:
// the bench's --load, bounded by the object's lifetime.
class CompetingLoad {
 public:
  explicit CompetingLoad(int threads);
  ~CompetingLoad();
  CompetingLoad(const CompetingLoad&) = delete;
  CompetingLoad& operator=(const CompetingLoad&) = delete;

 private:
  std::atomic<bool> stop_{false};
  std::vector<std::thread> threads_;
};

BranchBench MeasureBranches(const std::shared_ptr<const PolicyModel>& model, const BenchOptions& options);
BenchReport BenchModel(const std::filesystem::path& model_file, const BenchOptions& options);

// One line of a side-by-side table: a runtime on one model, idle and
// (when measured) loaded.
struct BenchRow {
  std::string label;  // "native fp32", "native int8", "OpenCV DNN", ...
  std::string model;
  BranchBench idle, loaded;
};
BenchRow RowOf(const BenchReport& report);
// The rows as a table of p50 / p99 per branch, idle and loaded, and each
// row's p50 relative to the first.
std::string SideBySideText(const std::vector<BenchRow>& rows);
// {"label", "model", "idle", "loaded"?} per row (policy_bench.schema.json "compare").
std::string RowsJson(const std::vector<BenchRow>& rows);

}  // namespace seereach::policy
