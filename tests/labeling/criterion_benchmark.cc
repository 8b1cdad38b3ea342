// Throughput of the criterion on belief-like inputs: random camera, target
// and leaf centres and radii, precomputed so only the criterion is timed.

#include <vector>

#include <benchmark/benchmark.h>

#include "core/rng.h"
#include "labeling/criterion.h"

namespace seereach {
namespace {

struct Sample {
  Eigen::Vector3d camera, target, leaf;
  double r_B, r_L;
};

std::vector<Sample> MakeSamples(int n) {
  Rng rng(1);
  std::vector<Sample> samples(n);
  for (Sample& s : samples) {
    // One draw per statement, in GCC's order (core/rng.h).
    s.camera.z() = rng.Uniform(-1, 0);
    s.camera.y() = rng.Uniform(-1, 1);
    s.camera.x() = rng.Uniform(-1, 1);
    s.target.z() = rng.Uniform(0.5, 1.5);
    s.target.y() = rng.Uniform(-0.2, 0.2);
    s.target.x() = rng.Uniform(-0.2, 0.2);
    Eigen::Vector3d offset;
    offset.z() = -rng.Uniform(0, 0.6);
    offset.y() = rng.Normal(0, 0.1);
    offset.x() = rng.Normal(0, 0.1);
    s.leaf = s.target + offset;
    s.r_B = rng.Uniform(0.02, 0.15);
    s.r_L = rng.Uniform(0.03, 0.12);
  }
  return samples;
}

void BM_GeometryAndSign(benchmark::State& state) {
  const std::vector<Sample> samples = MakeSamples(4096);
  size_t i = 0;
  for (auto _ : state) {
    const Sample& s = samples[i++ & 4095];
    const SignResult r = EvaluateLeaf(ComputeLeafGeometry(s.camera, s.target, s.leaf), s.r_B, s.r_L);
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_GeometryAndSign);

void BM_SignFromScalars(benchmark::State& state) {
  const std::vector<Sample> samples = MakeSamples(4096);
  std::vector<LeafGeometry> geometries;
  for (const Sample& s : samples) geometries.push_back(ComputeLeafGeometry(s.camera, s.target, s.leaf));
  size_t i = 0;
  for (auto _ : state) {
    const size_t k = i++ & 4095;
    const LeafGeometry& g = geometries[k];
    const SignResult r = EvaluateApproach(g.d_m, g.L_m, g.delta_L_m, samples[k].r_B, samples[k].r_L);
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_SignFromScalars);

}  // namespace
}  // namespace seereach

BENCHMARK_MAIN();
