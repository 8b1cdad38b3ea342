// Belief-stage benchmark: belief samples evaluated per second on
// 2 threads. A sample is one (B, r_B, P, r_L) draw of one candidate leaf
// pushed through the criterion (ComputeLeafGeometry + EvaluateLeaf), with
// its normal draws, the joint-Gaussian transform, the multi-leaf fold and
// the per-leaf bookkeeping; the summaries (selection for quantiles) are
// included too, since they are part of the stage. items_per_second counts
// samples = entries × candidate leaves × K.
//
// Scene: 20 views × 10 bunches (every target in every view), 5 leaves per
// bunch named by may_occlude with full covariances and cross-covariances
// (neighbouring bunches' leaves join by the candidate rule), K = 2048: 200
// entries, 2 788 candidate leaves, 5 709 824 samples per iteration (the
// samples_per_iteration counter). BM_Normal and BM_ZigguratNormal measure
// the normal draws alone (core/rng.h: Marsaglia polar, which the simulator
// uses, and the ziggurat, which the belief uses).

#include <cmath>

#include <benchmark/benchmark.h>

#include "core/rng.h"
#include "labeling/belief.h"

namespace seereach {
namespace {

constexpr int kThreads = 2;
constexpr int kSamples = 2048;

struct Scene {
  Session session;
  Reconstruction recon;
};

Scene MakeScene() {
  Scene s;
  s.session.session_id = "bench";
  Camera c;
  c.id = 1;
  c.width = 640;
  c.height = 480;
  c.fx = c.fy = 500;
  c.cx = 320;
  c.cy = 240;
  s.session.cameras.push_back(c);
  for (int v = 0; v < 20; ++v) {
    View view;
    view.id = v + 1;
    view.camera_id = 1;
    view.image = "images/" + std::to_string(v) + ".png";
    view.world_from_cam.translation = Eigen::Vector3d(0.01 * (v - 10), 0.005 * (v % 3), -0.02 * v);
    s.session.views.push_back(view);
  }
  s.recon.session_id = "bench";
  Rng rng(3);
  int64_t leaf_id = 1000;
  for (int b = 0; b < 10; ++b) {
    BunchGeometry bunch;
    bunch.instance_id = b + 1;
    bunch.cut_point = Eigen::Vector3d(0.06 * (b - 5), 0.02 * (b % 2), 0.8);
    bunch.centre = bunch.cut_point + Eigen::Vector3d(0, 0.06, 0);
    bunch.radius_m = 0.05;
    bunch.cut_point_covariance = Eigen::Matrix3d::Identity() * 9e-6;
    bunch.centre_covariance = bunch.cut_point_covariance;
    s.recon.bunches.push_back(bunch);
    for (int l = 0; l < 5; ++l) {
      LeafDisk leaf;
      leaf.instance_id = leaf_id++;
      // One draw per statement, in the order GCC gives the expression they
      // replace (core/rng.h).
      const double below = rng.Uniform(0.05, 0.5);
      const double offset_y = rng.Uniform(-0.06, 0.06);
      const double offset_x = rng.Uniform(-0.06, 0.06);
      leaf.centre = bunch.cut_point + Eigen::Vector3d(offset_x, offset_y, -below);
      leaf.radius_m = rng.Uniform(0.03, 0.06);
      Matrix7d cov = Matrix7d::Identity() * 1e-5;
      cov(6, 6) = 4e-6;
      leaf.covariance = cov;
      LeafOcclusion occlusion;
      occlusion.bunch_instance_id = bunch.instance_id;
      occlusion.cross_covariance_cut_point = Eigen::Matrix3d::Identity() * 4e-6;
      occlusion.cross_covariance_centre = Eigen::Matrix3d::Identity() * 4e-6;
      leaf.may_occlude.push_back(occlusion);
      s.recon.leaves.push_back(leaf);
    }
  }
  return s;
}

void BM_BeliefSamples(benchmark::State& state) {
  const Scene scene = MakeScene();
  BeliefOptions options;
  options.num_samples = kSamples;
  options.num_threads = static_cast<int>(state.range(0));
  // The disk criterion, which docs/BENCHMARKS.md measures; the default
  // depth-outline model needs leaf outlines from depth, which this scene's
  // reconstruction has not.
  options.occluder_model = OccluderModel::kDisk;
  TargetSpec target;
  target.radius_source = "option";
  target.fixed_radius_m = 0.012;
  int64_t samples = 0;
  for (auto _ : state) {
    const Belief belief = ComputeBelief(scene.session, scene.recon, target, options);
    for (const BeliefEntry& e : belief.entries) samples += static_cast<int64_t>(e.leaves.size()) * e.count_total;
    benchmark::DoNotOptimize(belief.entries.data());
  }
  state.SetItemsProcessed(samples);
  state.counters["samples_per_iteration"] = static_cast<double>(samples) / static_cast<double>(state.iterations());
}
BENCHMARK(BM_BeliefSamples)->Arg(1)->Arg(kThreads)->UseRealTime()->Unit(benchmark::kMillisecond);

void BM_Normal(benchmark::State& state) {
  Rng rng(1);
  double sum = 0;
  for (auto _ : state) sum += rng.Normal();
  benchmark::DoNotOptimize(sum);
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_Normal);

void BM_ZigguratNormal(benchmark::State& state) {
  Rng rng(1);
  double sum = 0;
  for (auto _ : state) sum += rng.ZigguratNormal();
  benchmark::DoNotOptimize(sum);
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_ZigguratNormal);

}  // namespace
}  // namespace seereach

BENCHMARK_MAIN();
