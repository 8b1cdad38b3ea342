// Triangulate-stage benchmark: triangulation + bundle adjustment
// + covariances of a 100-bunch, 800-view session on 2 threads, with the
// covariances from the Schur path and from ceres::Covariance (the path it
// replaced), side by side. Counters: wall-clock triangulation, adjustment
// (BA + covariance) and total seconds, plus the BA solver and covariance
// seconds summed over the connected components.
//
// Sessions: the synthetic generator's (core/synthetic.h: 100
// bunches, 800 views at 0.5-0.9 m, pixel noise 1 px and pose noise drawn
// from the recorded 2 mm / 0.2 degree covariance); and, with
// --session=DIR, a session on disk such as the simulator's
// (`seereach sim --bunches 100 --views-per-bunch 8 --seed 1 --out DIR`).
// Run with --benchmark_repetitions to get medians; see docs/BENCHMARKS.md.

#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>
#include <Eigen/Geometry>

#include "core/rng.h"
#include "core/session.h"
#include "core/synthetic.h"
#include "reconstruction/triangulate.h"

namespace seereach {
namespace {

constexpr int kThreads = 2;
constexpr uint64_t kSeed = 20261212;

Eigen::Quaterniond ExpRotation(const Eigen::Vector3d& w) {
  const double a = w.norm();
  return a > 0 ? Eigen::Quaterniond(Eigen::AngleAxisd(a, w / a)) : Eigen::Quaterniond::Identity();
}

// The synthetic session with 1 px detection noise and pose noise drawn
// from each view's recorded covariance (its diagonal), so that the
// adjustment has work to do.
Session MakeNoisySynthetic() {
  SyntheticSessionOptions o;
  o.num_bunches = 100;
  o.num_views = 800;
  o.with_depth = false;
  o.seed = 1;
  Session session = MakeSyntheticSession(o).session;
  Rng rng(kSeed, 0);
  for (View& v : session.views) {
    const Matrix6d& cov = *v.pose_covariance;
    Eigen::Vector3d dtheta, dc;
    for (int k = 0; k < 3; ++k) dtheta(k) = std::sqrt(cov(k, k)) * rng.Normal();
    for (int k = 0; k < 3; ++k) dc(k) = std::sqrt(cov(3 + k, 3 + k)) * rng.Normal();
    v.world_from_cam.rotation = (ExpRotation(dtheta) * v.world_from_cam.rotation).normalized();
    v.world_from_cam.translation += dc;
  }
  for (KeypointAnnotation& an : session.annotations->annotations) {
    for (Keypoint& kp : an.keypoints) {
      if (kp.visibility != 2) continue;
      kp.x += rng.Normal();
      kp.y += rng.Normal();
    }
  }
  return session;
}

void Run(benchmark::State& state, const Session& session, CovarianceAlgorithm algorithm) {
  TriangulateOptions options;
  options.show_progress = false;
  options.num_threads = kThreads;
  options.covariance.algorithm = algorithm;
  TriangulateSummary summary;
  double triangulation = 0, adjustment = 0, ba = 0, covariance = 0, total = 0;
  for (auto _ : state) {
    const Reconstruction r = ReconstructSession(session, options, &summary);
    benchmark::DoNotOptimize(r.tracks.data());
    triangulation += summary.triangulation_time_s;
    adjustment += summary.adjustment_time_s;
    ba += summary.bundle_adjustment.time_s;
    covariance += summary.covariance_time_s;
    total += summary.total_time_s;
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["triangulation_s"] = triangulation / n;
  state.counters["adjustment_s"] = adjustment / n;
  state.counters["ba_solver_s"] = ba / n;
  state.counters["covariance_s"] = covariance / n;
  state.counters["total_s"] = total / n;
  state.counters["points"] = summary.num_triangulated;
  state.counters["free_poses"] = summary.bundle_adjustment.num_free_poses;
  state.counters["observations"] = summary.bundle_adjustment.num_observations;
  state.counters["components"] = summary.bundle_adjustment.num_problems;
  state.SetLabel(summary.covariance_method);
}

void Register(const std::string& name, const Session* session) {
  for (const CovarianceAlgorithm algorithm : {CovarianceAlgorithm::kSchur, CovarianceAlgorithm::kCeres}) {
    benchmark::RegisterBenchmark((name + "/" + CovarianceAlgorithmName(algorithm)).c_str(),
                                 [session, algorithm](benchmark::State& state) { Run(state, *session, algorithm); })
        ->Unit(benchmark::kSecond)
        ->Iterations(1)
        ->UseRealTime();
  }
}

}  // namespace
}  // namespace seereach

int main(int argc, char** argv) {
  std::string session_dir;
  std::vector<char*> args;
  for (int i = 0; i < argc; ++i) {
    if (std::strncmp(argv[i], "--session=", 10) == 0) session_dir = argv[i] + 10;
    else args.push_back(argv[i]);
  }
  int count = static_cast<int>(args.size());
  benchmark::Initialize(&count, args.data());
  if (benchmark::ReportUnrecognizedArguments(count, args.data())) return 1;
  const seereach::Session synthetic = seereach::MakeNoisySynthetic();
  seereach::Register("BM_TriangulateSynthetic100x800", &synthetic);
  seereach::Session loaded;
  if (!session_dir.empty()) {
    loaded = seereach::LoadSession(session_dir);
    seereach::Register("BM_TriangulateSession", &loaded);
  }
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
