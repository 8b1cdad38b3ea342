// `seereach policy bench MODEL [--compare MODEL2]... [--load]`: latency of
// the edge runtime's two branches at batch 1, several models (fp32 / int8)
// side by side in one run (policy/bench.h, docs/policy.md).

#include <cstdio>
#include <thread>

#include "core/atomic_file.h"
#include "core/json.h"
#include "pipeline/commands.h"
#include "policy/bench.h"
#include "policy_export/opencv_dnn_policy.h"

namespace seereach::cli {
namespace {

struct PolicyBenchCommandOptions {
  std::string model, json_out;
  std::vector<std::string> compare;
  std::string onnx_dir;
  bool load = false;
  std::string kernels = "auto";
  policy::BenchOptions bench;
};

}  // namespace

void SetupPolicyCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  CLI::App* sub = app.add_subcommand("policy", "tools for exported policy models (latency)");
  sub->require_subcommand(1);
  auto opts = std::make_shared<PolicyBenchCommandOptions>();
  CLI::App* bench = sub->add_subcommand(
      "bench", "p50/p99/max latency of the slow and fast branch at batch 1, idle and under a competing load");
  bench->add_option("model", opts->model, "native model file (seereach export model)")->required();
  bench->add_option("--compare", opts->compare,
                    "also bench these model files (e.g. the int8 export of the same checkpoint) and print a "
                    "side-by-side table");
  bench->add_option("--onnx", opts->onnx_dir,
                    "also time DIR/slow.onnx + fast.onnx (export model --format onnx of the same checkpoint) "
                    "through OpenCV DNN, one thread, same inputs, side by side");
  bench->add_flag("--load", opts->load, "also measure while busy threads (one per core) compete for the CPU");
  bench->add_option("--load-threads", opts->bench.load_threads,
                    "competing threads with --load (default: one per core)");
  bench->add_option("--slow-iterations", opts->bench.slow_iterations, "timed slow runs")->capture_default_str();
  bench->add_option("--fast-iterations", opts->bench.fast_iterations, "timed fast runs")->capture_default_str();
  bench
      ->add_option("--host-peak-gflops", opts->bench.host_core_peak_gflops,
                   "peak fp32 GFLOP/s of one core here, to print an Orin NX estimate (0: none)")
      ->capture_default_str();
  bench
      ->add_option("--orin-peak-gflops", opts->bench.orin_core_peak_gflops,
                   "peak fp32 GFLOP/s of one Orin NX core for the estimate")
      ->capture_default_str();
  bench
      ->add_option("--kernels", opts->kernels,
                   "widest instruction set the kernels may use (auto: the widest this CPU has; the header says which "
                   "ran)")
      ->check(CLI::IsMember({"auto", "avx512", "avx2", "portable"}))
      ->capture_default_str();
  bench->add_option("--json", opts->json_out, "also write the figures as JSON to this file");
  AddGlobalOptions(bench, globals, /*with_seed=*/false);
  sub->footer([bench]() { return "\n" + bench->help(); });

  *run = [opts]() {
    policy::BenchOptions b = opts->bench;
    if (!opts->load) {
      b.load_threads = 0;
    } else if (b.load_threads == 0) {
      b.load_threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    }
    std::string error;
    if (!b.IsValid(&error)) throw UsageError("policy bench: " + error);
    policy::LimitKernels(opts->kernels == "portable" ? policy::KernelIsa::kPortable
                         : opts->kernels == "avx2"   ? policy::KernelIsa::kAvx2
                                                     : policy::KernelIsa::kAvx512);
    policy::BenchReport report;
    std::vector<policy::BenchRow> rows;
    try {
      report = policy::BenchModel(opts->model, b);
      std::printf("%s", report.ToText().c_str());
      rows.push_back(policy::RowOf(report));
      for (const std::string& other : opts->compare) {
        const policy::BenchReport r = policy::BenchModel(other, b);
        std::printf("%s", r.ToText().c_str());
        rows.push_back(policy::RowOf(r));
      }
      if (!opts->onnx_dir.empty()) rows.push_back(policy_export::BenchOpenCvDnn(opts->onnx_dir, report.config, b));
    } catch (const policy::ModelError& e) {
      throw InputError(Issue{e.file(), "model", e.field(), e.message()});
    } catch (const std::runtime_error& e) {
      if (opts->onnx_dir.empty()) throw;
      throw InputError(Issue{opts->onnx_dir, "ONNX graphs", "", e.what()});
    }
    if (rows.size() > 1) std::printf("%s", policy::SideBySideText(rows).c_str());
    if (!opts->json_out.empty()) {
      Json j = Json::parse(report.ToJson());
      if (rows.size() > 1) j["compare"] = Json::parse(policy::RowsJson(rows));
      RequireJsonSchema(j, "policy_bench.schema.json", opts->json_out);
      WriteJsonFile(opts->json_out, j);
    }
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
