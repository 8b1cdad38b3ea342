// Depth-fusion benchmark: FuseDepth (back-projection, voxel grids, outlier
// removal, leaf and bunch fits with their covariances, the occupancy map) of
// a session on disk, one thread by default, so the time per view is the
// per-core cost. Counters: milliseconds per view of the whole call and of
// its phases, and the point counts.
//
//   seereach sim --bunches 30 --seed 202 --out S
//   bench_depth_fusion --session=S [--threads=N] [--octomap-stride=N] [--corridor-margin=M|inf]
//                      [--no-octomap]
//
// See docs/BENCHMARKS.md ("Depth fusion").

#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>

#include "core/session.h"
#include "reconstruction/depth_fusion.h"

namespace seereach {
namespace {

void Run(benchmark::State& state, const Session& session, const DepthFusionOptions& options) {
  DepthFusionSummary sum;
  double total = 0, back_projection = 0, fits = 0, octomap = 0;
  for (auto _ : state) {
    const DepthFusionResult r = FuseDepth(session, options);
    benchmark::DoNotOptimize(r.leaves.data());
    sum = r.summary;
    total += sum.total_time_s;
    back_projection += sum.back_projection_time_s;
    fits += sum.fitting_time_s;
    octomap += sum.octomap_time_s;
  }
  const double per_view_ms = 1e3 / (static_cast<double>(state.iterations()) * std::max(1, sum.num_views_used));
  state.counters["ms_per_view"] = total * per_view_ms;
  state.counters["back_projection_ms_per_view"] = back_projection * per_view_ms;
  state.counters["fits_ms_per_view"] = fits * per_view_ms;
  state.counters["octomap_ms_per_view"] = octomap * per_view_ms;
  state.counters["views"] = sum.num_views_used;
  state.counters["points_back_projected"] = static_cast<double>(sum.num_points_back_projected);
  state.counters["points_after_voxel"] = static_cast<double>(sum.num_points_after_voxel);
  state.counters["leaves"] = sum.num_leaves;
  state.counters["bunches"] = sum.num_bunches;
}

}  // namespace
}  // namespace seereach

int main(int argc, char** argv) {
  std::string session_dir;
  seereach::DepthFusionOptions options;
  std::vector<char*> args;
  for (int i = 0; i < argc; ++i) {
    const std::string a = argv[i];
    if (a.rfind("--session=", 0) == 0) {
      session_dir = a.substr(10);
    } else if (a.rfind("--threads=", 0) == 0) {
      options.num_threads = std::stoi(a.substr(10));
    } else if (a.rfind("--octomap-stride=", 0) == 0) {
      options.octomap_pixel_stride = std::stoi(a.substr(17));
    } else if (a.rfind("--corridor-margin=", 0) == 0) {
      options.octomap_corridor_margin_m = std::stod(a.substr(18));  // "inf": the whole range
    } else if (a == "--no-octomap") {
      options.build_octomap = false;
    } else {
      args.push_back(argv[i]);
    }
  }
  int count = static_cast<int>(args.size());
  benchmark::Initialize(&count, args.data());
  if (benchmark::ReportUnrecognizedArguments(count, args.data())) return 1;
  if (session_dir.empty()) {
    std::fprintf(stderr, "bench_depth_fusion: --session=DIR is required (a session with depth and masks)\n");
    return 2;
  }
  const seereach::Session session = seereach::LoadSession(session_dir);
  benchmark::RegisterBenchmark("BM_FuseDepth", [&](benchmark::State& state) { seereach::Run(state, session, options); })
      ->Unit(benchmark::kSecond)
      ->Iterations(1)
      ->UseRealTime();
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
