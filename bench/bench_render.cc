// Renderer benchmark: one 640x480 RGB-D view of a synthetic canopy of 20
// bunches (80 berries each, icosphere of 80 triangles), 40 leaves (200
// triangles each), rachises and peduncles, two canes, two posts and the
// ground, seen from 1 m. Run with --benchmark_repetitions to get medians.

#include <map>
#include <memory>
#include <numbers>

#include <benchmark/benchmark.h>
#include <Eigen/Geometry>

#include "core/rng.h"
#include "sim/renderer.h"
#include "sim/tools/mesh_shapes.h"
#include "sim/visibility.h"

namespace seereach::sim {
namespace {

constexpr int kNumBunches = 20;
constexpr int kBerriesPerBunch = 80;
constexpr int kNumLeaves = 40;
constexpr uint64_t kSeed = 20261212;

struct BenchScene {
  RenderScene scene;
  Camera camera;
  Pose world_from_cam;
  DiskTarget peduncle_cut_zone;
  int32_t peduncle_instance_id = 0;
};

// Cylinder mesh (z from 0 to 1, radius 1) placed from `a` to `b`.
Eigen::Affine3d CylinderBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double radius_m) {
  return Eigen::Translation3d(a) * Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), b - a) *
         Eigen::Scaling(radius_m, radius_m, (b - a).norm());
}

BenchScene MakeBenchScene() {
  BenchScene out;
  const auto berry = std::make_shared<const TriangleMesh>(MakeIcosphere(1));
  const auto leaf = std::make_shared<const TriangleMesh>(MakeGrapeLeaf(200));
  const auto cylinder = std::make_shared<const TriangleMesh>(MakeCylinder(12));
  const auto post = std::make_shared<const TriangleMesh>(MakePrism(8));
  const auto ground = std::make_shared<const TriangleMesh>(MakeGroundSquare());
  int32_t next_id = 1;
  auto add = [&](std::shared_ptr<const TriangleMesh> mesh, const Eigen::Affine3d& world_from_object, SemanticClass cls,
                 const Eigen::Vector3f& albedo) {
    out.scene.objects.push_back(RenderObject{mesh, world_from_object, next_id++, cls, albedo});
    return out.scene.objects.back().instance_id;
  };

  // The row runs along world x at y = 0; the canopy is 0.9 to 1.4 m high.
  add(ground, Eigen::Translation3d(0, 0, 0) * Eigen::Scaling(30.0, 30.0, 1.0), SemanticClass::kGround,
      Eigen::Vector3f(0.35f, 0.3f, 0.2f));
  for (double z : {1.0, 1.4}) {
    add(cylinder, CylinderBetween(Eigen::Vector3d(-3, 0.03, z), Eigen::Vector3d(3, 0.03, z), 0.008),
        SemanticClass::kCane, Eigen::Vector3f(0.4f, 0.3f, 0.2f));
  }
  for (double x : {-0.6, 0.6}) {
    add(post, Eigen::Translation3d(x, 0.06, 0) * Eigen::Scaling(0.04, 0.04, 1.8), SemanticClass::kPost,
        Eigen::Vector3f(0.5f, 0.45f, 0.4f));
  }

  for (int b = 0; b < kNumBunches; ++b) {
    Rng rng(kSeed, b);
    // One draw per statement, in the order GCC gives the expression they
    // replace (core/rng.h).
    const double top_z = rng.Uniform(1.15, 1.3);
    const double top_y = rng.Uniform(-0.05, 0.05);
    const double slot = rng.Uniform(0.2, 0.8);
    const Eigen::Vector3d top(-0.75 + 1.5 * (b + slot) / kNumBunches, top_y, top_z);
    const double length = rng.Uniform(0.12, 0.18);
    const double width = rng.Uniform(0.04, 0.06);
    const Eigen::Vector3d knot = top - Eigen::Vector3d(0, 0, 0.03);
    const int32_t peduncle = add(cylinder, CylinderBetween(knot, top, 0.0025), SemanticClass::kPeduncle,
                                 Eigen::Vector3f(0.35f, 0.45f, 0.15f));
    add(cylinder, CylinderBetween(knot - Eigen::Vector3d(0, 0, length), knot, 0.003), SemanticClass::kRachis,
        Eigen::Vector3f(0.35f, 0.45f, 0.15f));
    if (b == kNumBunches / 2) {
      out.peduncle_cut_zone = DiskTarget{0.5 * (knot + top), Eigen::Vector3d(0, -1, 0), 0.01};
      out.peduncle_instance_id = peduncle;
    }
    for (int k = 0; k < kBerriesPerBunch; ++k) {
      // A cone narrowing downwards, berries scattered through it.
      const double h = rng.Uniform(0.0, 1.0);
      const double r = width * (1.0 - 0.7 * h) * std::sqrt(rng.Uniform(0.0, 1.0));
      const double a = rng.Uniform(0.0, 2.0 * std::numbers::pi);
      const Eigen::Vector3d c = knot + Eigen::Vector3d(r * std::cos(a), r * std::sin(a), -h * length);
      const auto tint = static_cast<float>(rng.Uniform(-0.05, 0.05));
      add(berry, Eigen::Translation3d(c) * Eigen::Scaling(rng.Uniform(0.007, 0.009)), SemanticClass::kBerry,
          Eigen::Vector3f(0.25f + tint, 0.1f, 0.3f + tint));
    }
  }
  for (int l = 0; l < kNumLeaves; ++l) {
    Rng rng(kSeed, 1000 + l);
    // One draw per statement, in the order GCC gives the expression they
    // replace (core/rng.h).
    Eigen::Vector3d centre;
    centre.z() = rng.Uniform(0.95, 1.45);
    centre.y() = rng.Uniform(-0.15, 0.05);
    centre.x() = rng.Uniform(-0.8, 0.8);
    // Leaves roughly face the row's side, tilted at random.
    const double tilt_z = rng.Normal(0, 0.5);
    const double tilt_x = rng.Normal(0, 0.5);
    const Eigen::Vector3d normal = (Eigen::Vector3d(0, -1, 0) + Eigen::Vector3d(tilt_x, 0.0, tilt_z)).normalized();
    const double scale = rng.Uniform(0.07, 0.1);
    const double spin = rng.Uniform(0.0, 2.0 * std::numbers::pi);
    const Eigen::Affine3d world_from_leaf = Eigen::Translation3d(centre) *
                                            Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), normal) *
                                            Eigen::AngleAxisd(spin, Eigen::Vector3d::UnitZ()) * Eigen::Scaling(scale);
    add(leaf, world_from_leaf, SemanticClass::kLeaf, Eigen::Vector3f(0.15f, 0.4f, 0.08f));
  }

  out.camera.id = 1;
  out.camera.model = CameraModelType::kPinhole;
  out.camera.width = 640;
  out.camera.height = 480;
  out.camera.fx = out.camera.fy = 525.0;
  out.camera.cx = 319.5;
  out.camera.cy = 239.5;
  // 1 m in front of the row, looking along +y and 10 degrees down; camera
  // x = world x, camera y = world -z (image down), camera z = world +y.
  Eigen::Matrix3d world_from_cam_level;
  world_from_cam_level.col(0) = Eigen::Vector3d::UnitX();
  world_from_cam_level.col(1) = -Eigen::Vector3d::UnitZ();
  world_from_cam_level.col(2) = Eigen::Vector3d::UnitY();
  out.world_from_cam.rotation = Eigen::Quaterniond(
      world_from_cam_level * Eigen::AngleAxisd(-10.0 * std::numbers::pi / 180.0, Eigen::Vector3d::UnitX()));
  out.world_from_cam.translation = Eigen::Vector3d(0.0, -1.0, 1.35);
  return out;
}

const BenchScene& Scene() {
  static const BenchScene scene = MakeBenchScene();
  return scene;
}

const Renderer& SceneRenderer(bool instanced) {
  static std::map<bool, std::unique_ptr<Renderer>> renderers;
  auto& r = renderers[instanced];
  if (!r) r = std::make_unique<Renderer>(Scene().scene, RendererOptions{.instance_shared_meshes = instanced});
  return *r;
}

void BM_RenderView(benchmark::State& state) {
  const RenderOptions options{.num_threads = static_cast<int>(state.range(0)),
                              .ray_packet_size = static_cast<int>(state.range(1))};
  const Renderer& renderer = SceneRenderer(state.range(2) != 0);
  const BenchScene& s = Scene();
  RenderOutput out = renderer.Render(s.camera, s.world_from_cam, options);  // caches the ray table
  int64_t rays = 0;
  for (auto _ : state) {
    out = renderer.Render(s.camera, s.world_from_cam, options);
    benchmark::DoNotOptimize(out.depth_mm.data);
    rays += out.summary.num_rays;
  }
  state.counters["rays_per_second"] = benchmark::Counter(static_cast<double>(rays), benchmark::Counter::kIsRate);
  state.counters["hit_fraction"] =
      static_cast<double>(out.summary.num_hits) / static_cast<double>(out.summary.num_rays);
  state.counters["scene_triangles"] = static_cast<double>(renderer.num_scene_triangles());
}
BENCHMARK(BM_RenderView)
    ->ArgNames({"threads", "packet", "instanced"})
    ->ArgsProduct({{1, 2}, {1, 8}, {1}})
    ->Args({1, 1, 0})
    ->Args({1, 8, 0})
    ->Args({1, 4, 1})
    ->Args({1, 16, 1})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

void BM_BuildRenderer(benchmark::State& state) {
  const bool instanced = state.range(0) != 0;
  const BenchScene& s = Scene();
  for (auto _ : state) {
    Renderer renderer(s.scene, RendererOptions{.instance_shared_meshes = instanced, .num_build_threads = 1});
    benchmark::DoNotOptimize(renderer.num_objects());
  }
}
BENCHMARK(BM_BuildRenderer)->ArgNames({"instanced"})->Arg(0)->Arg(1)->UseRealTime()->Unit(benchmark::kMillisecond);

void BM_PeduncleVisibility(benchmark::State& state) {
  const Renderer& renderer = SceneRenderer(true);
  const BenchScene& s = Scene();
  const std::vector<int32_t> exclude = {s.peduncle_instance_id};
  double fraction = 0.0;
  for (auto _ : state) {
    fraction =
        ComputeDiskVisibility(renderer, s.world_from_cam.translation, s.peduncle_cut_zone, DiskSampling{}, exclude)
            .visible_fraction;
    benchmark::DoNotOptimize(fraction);
  }
  state.counters["visible_fraction"] = fraction;
}
BENCHMARK(BM_PeduncleVisibility)->UseRealTime()->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace seereach::sim

BENCHMARK_MAIN();
