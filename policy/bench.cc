#include "policy/bench.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <thread>

#include <nlohmann/json.hpp>

namespace seereach::policy {

bool BenchOptions::IsValid(std::string* error) const {
  if (slow_iterations < 1 || fast_iterations < 1 || warmup < 0) {
    *error = "iterations must be >= 1 and warmup >= 0";
    return false;
  }
  if (load_threads < 0 || load_threads > 256) {
    *error = "load threads must be in [0, 256]";
    return false;
  }
  if (host_core_peak_gflops < 0 || !(orin_core_peak_gflops > 0)) {
    *error = "peak figures must be positive";
    return false;
  }
  return true;
}

LatencyStats Summarize(std::vector<double> ms) {
  LatencyStats s;
  if (ms.empty()) return s;
  std::sort(ms.begin(), ms.end());
  auto at = [&](double q) { return ms[std::min(ms.size() - 1, static_cast<size_t>(std::ceil(q * ms.size())) - 1)]; };
  s.p50_ms = at(0.5);
  s.p99_ms = at(0.99);
  s.max_ms = ms.back();
  double sum = 0;
  for (double v : ms) sum += v;
  s.mean_ms = sum / ms.size();
  s.runs = static_cast<int>(ms.size());
  return s;
}

namespace {

double NowMs() {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace

CompetingLoad::CompetingLoad(int threads) {
  for (int i = 0; i < threads; ++i) {
    threads_.emplace_back([this, i] {
      volatile double x = 1.0 + i;
      while (!stop_.load(std::memory_order_relaxed)) {
        for (int k = 0; k < 10000; ++k) x = x * 1.0000001 + 1e-9;
      }
    });
  }
}

CompetingLoad::~CompetingLoad() {
  stop_ = true;
  for (auto& t : threads_) t.join();
}

BenchInputs MakeBenchInputs(const ModelConfig& c) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  BenchInputs in;
  in.rgbd.resize(4 * static_cast<size_t>(c.image_height) * c.image_width);
  in.proprio.resize(kProprioSize);
  for (auto& v : in.rgbd) v = u(rng);
  for (int i = 0; i < kProprioSize; ++i) in.proprio[i] = c.proprio_mean[i] + c.proprio_std[i] * (u(rng) - 0.5f);
  in.instruction.assign(kInstructionLength, 0);
  for (int i = 0; i < 5 && c.vocab_size > 1; ++i)
    in.instruction[i] = 1 + static_cast<int32_t>(rng() % (c.vocab_size - 1));
  return in;
}

BranchBench TimeBranches(const std::function<void()>& slow, const std::function<void()>& fast,
                         const BenchOptions& options) {
  std::vector<double> slow_ms, fast_ms;
  for (int i = 0; i < options.warmup; ++i) slow();
  for (int i = 0; i < options.slow_iterations; ++i) {
    const double t0 = NowMs();
    slow();
    slow_ms.push_back(NowMs() - t0);
  }
  for (int i = 0; i < options.warmup; ++i) fast();
  for (int i = 0; i < options.fast_iterations; ++i) {
    const double t0 = NowMs();
    fast();
    fast_ms.push_back(NowMs() - t0);
  }
  BranchBench b;
  b.slow = Summarize(slow_ms);
  b.fast = Summarize(fast_ms);
  b.slow_rate_hz = b.slow.p99_ms > 0 ? 1000.0 / b.slow.p99_ms : 0;
  b.fast_rate_hz = b.fast.p99_ms > 0 ? 1000.0 / b.fast.p99_ms : 0;
  return b;
}

BranchBench MeasureBranches(const std::shared_ptr<const PolicyModel>& model, const BenchOptions& options) {
  BenchInputs in = MakeBenchInputs(model->config());
  SlowBranch slow(model);
  FastBranch fast(model);
  const RunStatus first = slow.Run(in.rgbd.data(), in.instruction.data(), in.proprio.data());
  if (first != RunStatus::kOk || fast.Run(slow.features(), slow.g(), in.proprio.data()) != RunStatus::kOk) {
    throw ModelError(model->file().path(), "",
                     std::string("the model does not run on bench inputs: ") + RunStatusName(first));
  }
  return TimeBranches([&] { slow.Run(in.rgbd.data(), in.instruction.data(), in.proprio.data()); },
                      [&] {
                        in.proprio[0] += 0.01f;  // fresh proprioception each tick
                        fast.Run(slow.features(), slow.g(), in.proprio.data());
                      },
                      options);
}

BenchReport BenchModel(const std::filesystem::path& model_file, const BenchOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument("bench: " + error);
  auto model = PolicyModel::Load(model_file);
  BenchReport r;
  r.model = model_file.string();
  r.quantized = model->quantized();
  r.kernels = KernelIsaName(ActiveKernels());
  r.config = model->config();
  r.flops = CountFlops(r.config);
  r.idle = MeasureBranches(model, options);
  r.load_threads = options.load_threads;
  if (options.load_threads > 0) {
    CompetingLoad load(options.load_threads);
    r.loaded = MeasureBranches(model, options);
  }
  if (options.host_core_peak_gflops > 0) {
    const double ratio = options.host_core_peak_gflops / options.orin_core_peak_gflops;
    r.orin_slow_p50_ms = r.idle.slow.p50_ms * ratio;
    r.orin_fast_p50_ms = r.idle.fast.p50_ms * ratio;
  }
  return r;
}

namespace {
std::string Line(const char* what, const LatencyStats& s, double rate) {
  char buf[200];
  std::snprintf(buf, sizeof buf, "  %-5s p50 %8.3f ms  p99 %8.3f ms  max %8.3f ms  (%d runs; %.1f Hz at p99)\n", what,
                s.p50_ms, s.p99_ms, s.max_ms, s.runs, rate);
  return buf;
}
nlohmann::json StatsJson(const LatencyStats& s) {
  return {{"p50_ms", s.p50_ms}, {"p99_ms", s.p99_ms}, {"max_ms", s.max_ms}, {"mean_ms", s.mean_ms}, {"runs", s.runs}};
}
}  // namespace

std::string BenchReport::ToText() const {
  char head[400];
  std::snprintf(head, sizeof head,
                "%s: %s, variant %s, width %g, %dx%d, D %d, T %d; %.2f MFLOP slow, %.3f MFLOP fast (contract "
                "graph); %s kernels\n",
                model.c_str(), quantized ? "int8" : "fp32", VariantName(config.variant), config.width,
                config.image_width, config.image_height, config.feature_dim(), config.tokens(), flops.slow * 1e-6,
                flops.fast * 1e-6, kernels.c_str());
  std::string out = head;
  out += "idle (batch 1, one thread per branch):\n";
  out += Line("slow", idle.slow, idle.slow_rate_hz) + Line("fast", idle.fast, idle.fast_rate_hz);
  if (loaded.slow.runs > 0) {
    out += "with " + std::to_string(load_threads) + " competing busy threads:\n";
    out += Line("slow", loaded.slow, loaded.slow_rate_hz) + Line("fast", loaded.fast, loaded.fast_rate_hz);
  }
  if (orin_slow_p50_ms > 0) {
    char est[200];
    std::snprintf(
        est, sizeof est,
        "Orin NX ESTIMATE (scaled by stated peak per-core GFLOP/s, not measured): slow p50 %.3f ms, fast p50 %.3f ms\n",
        orin_slow_p50_ms, orin_fast_p50_ms);
    out += est;
  }
  return out;
}

std::string BenchReport::ToJson() const {
  nlohmann::json j;
  j["model"] = model;
  j["precision"] = quantized ? "int8" : "fp32";
  j["kernels"] = kernels;
  j["variant"] = VariantName(config.variant);
  j["width"] = config.width;
  j["flops"] = {{"slow", flops.slow}, {"fast", flops.fast}};
  j["idle"] = {{"slow", StatsJson(idle.slow)}, {"fast", StatsJson(idle.fast)}};
  if (loaded.slow.runs > 0) {
    j["loaded"] = {{"slow", StatsJson(loaded.slow)}, {"fast", StatsJson(loaded.fast)}, {"threads", load_threads}};
  }
  if (orin_slow_p50_ms > 0)
    j["orin_nx_estimate"] = {{"slow_p50_ms", orin_slow_p50_ms}, {"fast_p50_ms", orin_fast_p50_ms}};
  return j.dump(2) + "\n";
}

BenchRow RowOf(const BenchReport& report) {
  return {std::string("native ") + (report.quantized ? "int8" : "fp32"), report.model, report.idle, report.loaded};
}

std::string SideBySideText(const std::vector<BenchRow>& rows) {
  if (rows.empty()) return "";
  std::string out = "side by side (batch 1, one thread per branch; ms):\n";
  char buf[400];
  std::snprintf(buf, sizeof buf, "  %-24s %10s %10s %10s %10s   %s\n", "", "slow p50", "slow p99", "fast p50",
                "fast p99", "p50 vs first row (slow, fast)");
  out += buf;
  auto block = [&](const char* what, bool loaded) {
    const BranchBench& first = loaded ? rows[0].loaded : rows[0].idle;
    if (first.slow.runs == 0) return;
    out += std::string("  ") + what + ":\n";
    for (const BenchRow& r : rows) {
      const BranchBench& b = loaded ? r.loaded : r.idle;
      if (b.slow.runs == 0) continue;
      std::snprintf(buf, sizeof buf, "  %-24s %10.3f %10.3f %10.4f %10.4f   x%.2f, x%.2f\n", r.label.c_str(),
                    b.slow.p50_ms, b.slow.p99_ms, b.fast.p50_ms, b.fast.p99_ms, b.slow.p50_ms / first.slow.p50_ms,
                    b.fast.p50_ms / first.fast.p50_ms);
      out += buf;
    }
  };
  block("idle", false);
  block("under the competing load", true);
  return out;
}

std::string RowsJson(const std::vector<BenchRow>& rows) {
  nlohmann::json a = nlohmann::json::array();
  for (const BenchRow& r : rows) {
    nlohmann::json j{{"label", r.label},
                     {"model", r.model},
                     {"idle", {{"slow", StatsJson(r.idle.slow)}, {"fast", StatsJson(r.idle.fast)}}}};
    if (r.loaded.slow.runs > 0) j["loaded"] = {{"slow", StatsJson(r.loaded.slow)}, {"fast", StatsJson(r.loaded.fast)}};
    a.push_back(j);
  }
  return a.dump();
}

}  // namespace seereach::policy
