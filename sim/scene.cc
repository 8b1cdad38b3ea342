#include "sim/scene.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <numbers>

#include <fmt/format.h>

#include "core/error.h"
#include "core/rng.h"
#include "sim/mesh_io.h"

namespace seereach::sim {
namespace {

constexpr double kPi = std::numbers::pi;

// Stream tags, mixed with the seed so that each kind of item has its own
// family of streams.
constexpr uint64_t kBunchStreamTag = 1;
constexpr uint64_t kCanopyStreamTag = 2;
constexpr uint64_t kShootStreamTag = 3;

// Berries may press into each other a little (a compact bunch), but their
// centres stay at least this fraction of the radius sum apart.
constexpr double kBerrySeparation = 0.85;
constexpr int kBerryAttempts = 60;
constexpr int kCanopyAttempts = 50;
// Bunch centres are spaced at least this many bunch radii apart.
constexpr double kMinBunchSpacingRadii = 4.0;

const Eigen::Vector3f kRachisAlbedo(0.32f, 0.36f, 0.14f);
const Eigen::Vector3f kCaneAlbedo(0.33f, 0.24f, 0.15f);
const Eigen::Vector3f kPostAlbedo(0.47f, 0.40f, 0.31f);
const Eigen::Vector3f kGroundAlbedo(0.30f, 0.25f, 0.18f);

struct UnitMeshes {
  std::shared_ptr<const TriangleMesh> berry, leaf, cane, post, ground;
};

UnitMeshes LoadUnitMeshes(const MeshFiles& files) {
  auto load = [](const std::filesystem::path& p) { return std::make_shared<const TriangleMesh>(LoadTriangleMesh(p)); };
  return UnitMeshes{load(files.berry), load(files.leaf), load(files.cane), load(files.post), load(files.ground)};
}

Eigen::Vector3f VaryAlbedo(const Eigen::Vector3f& base, double sd, Rng* rng) {
  Eigen::Vector3f c;
  for (int i = 0; i < 3; ++i) {
    c[i] = static_cast<float>(std::clamp(base[i] + rng->Normal(0.0, sd), 0.0, 1.0));
  }
  return c;
}

// Two unit vectors completing `u` to a right-handed orthonormal basis; the
// first is horizontal unless u is vertical.
void PerpendicularBasis(const Eigen::Vector3d& u, Eigen::Vector3d* e1, Eigen::Vector3d* e2) {
  Eigen::Vector3d a = u.cross(Eigen::Vector3d::UnitZ());
  if (a.norm() < 1e-6) a = u.cross(Eigen::Vector3d::UnitX());
  *e1 = a.normalized();
  *e2 = u.cross(*e1).normalized();
}

// `n` tilted away from itself by an angle ~ |N(0, sd)| about a random axis.
Eigen::Vector3d TiltNormal(const Eigen::Vector3d& n, double sd_rad, Rng* rng) {
  Eigen::Vector3d e1, e2;
  PerpendicularBasis(n, &e1, &e2);
  const double psi = rng->Uniform(0.0, 2.0 * kPi);
  const double angle = std::abs(rng->Normal(0.0, sd_rad));
  const Eigen::Vector3d axis = std::cos(psi) * e1 + std::sin(psi) * e2;
  return (Eigen::AngleAxisd(angle, axis) * n).normalized();
}

// Maps the unit cylinder (radius 1, z in [0, 1]) onto a segment.
Eigen::Affine3d SegmentTransform(const Segment& s) {
  const Eigen::Vector3d axis = s.end_world - s.start_world;
  const double length = axis.norm();
  Eigen::Affine3d t = Eigen::Affine3d::Identity();
  t.translate(s.start_world);
  t.rotate(Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), axis / length));
  t.scale(Eigen::Vector3d(s.radius_m, s.radius_m, length));
  return t;
}

// Leaf frame: +z along the normal, +y (the top lobe) as close to world up as
// the normal allows, turned by `spin_rad` about the normal.
Eigen::Affine3d LeafTransform(const Leaf& leaf, double spin_rad) {
  const Eigen::Vector3d z = leaf.normal_world;
  Eigen::Vector3d y = Eigen::Vector3d::UnitZ() - Eigen::Vector3d::UnitZ().dot(z) * z;
  if (y.norm() < 1e-6) y = Eigen::Vector3d::UnitY() - Eigen::Vector3d::UnitY().dot(z) * z;
  y = Eigen::AngleAxisd(spin_rad, z) * y.normalized();
  const Eigen::Vector3d x = y.cross(z);
  Eigen::Matrix3d r;
  r.col(0) = x;
  r.col(1) = y;
  r.col(2) = z;
  Eigen::Affine3d t = Eigen::Affine3d::Identity();
  t.translate(leaf.centre_world);
  t.rotate(r);
  t.scale(leaf.radius_m);
  return t;
}

Eigen::Affine3d SphereTransform(const Eigen::Vector3d& centre, double radius) {
  Eigen::Affine3d t = Eigen::Affine3d::Identity();
  t.translate(centre);
  t.scale(radius);
  return t;
}

// Berry centres inside the bunch sphere (|c - B| + r <= r_B) and inside a
// cone that narrows downwards, the usual shape of a grape cluster.
std::vector<Berry> PlaceBerries(const Cultivar& cultivar, const Eigen::Vector3d& centre, double bunch_radius,
                                Rng* rng) {
  const int count = cultivar.bunch.berry_count.Sample(rng);
  std::vector<Berry> berries;
  berries.reserve(count);
  for (int i = 0; i < count; ++i) {
    const double r = cultivar.bunch.berry_radius_m.Sample(rng);
    const double inner = bunch_radius - r;
    Eigen::Vector3d best = centre;
    double best_clearance = -std::numeric_limits<double>::infinity();
    for (int attempt = 0; attempt < kBerryAttempts; ++attempt) {
      Eigen::Vector3d p;
      do {
        // One draw per statement, in the order GCC gives the expression
        // they replace (core/rng.h).
        for (int i = 2; i >= 0; --i) p[i] = rng->Uniform(-1, 1);
      } while (p.squaredNorm() > 1.0 || std::hypot(p.x(), p.y()) > 0.65 + 0.35 * p.z());
      const Eigen::Vector3d c = centre + inner * p;
      // Clearance: the worst ratio of distance to the allowed separation.
      double clearance = std::numeric_limits<double>::infinity();
      for (const Berry& b : berries) {
        clearance = std::min(clearance, (c - b.centre_world).norm() / (kBerrySeparation * (r + b.radius_m)));
      }
      if (clearance > best_clearance) {
        best_clearance = clearance;
        best = c;
      }
      if (clearance >= 1.0) break;
    }
    berries.push_back(Berry{best, r});
  }
  return berries;
}

// Whether a canopy leaf at `p` with radius `r_leaf` would touch a bunch or
// stand in the approach corridor in front of it.
bool InBunchCorridor(const std::vector<Bunch>& bunches, const Eigen::Vector3d& p, double r_leaf) {
  for (const Bunch& b : bunches) {
    const Eigen::Vector3d rel = p - b.centre_world;
    if (rel.norm() < b.radius_m + r_leaf) return true;
    const double distance = -rel.dot(b.approach_dir_world);  // L = (B - P) · u
    const double offset = (rel + distance * b.approach_dir_world).norm();
    if (distance > 0.0 && offset < b.radius_m + r_leaf) return true;
  }
  return false;
}

}  // namespace

bool SceneOptions::IsValid(std::string* error) const {
  if (num_bunches < 1 || num_bunches > kMaxBunches) {
    *error = fmt::format("num_bunches must be in [1, {}], got {}", kMaxBunches, num_bunches);
    return false;
  }
  if (!(approach_yaw_sd_rad >= 0.0) || !(approach_pitch_sd_rad >= 0.0)) {
    *error = "approach_yaw_sd_rad and approach_pitch_sd_rad must not be negative";
    return false;
  }
  return true;
}

VineyardScene GenerateVineyardRow(const Cultivar& cultivar, const SceneOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("scene options: " + error);
  const UnitMeshes meshes = LoadUnitMeshes(cultivar.meshes);
  const TrellisSpec& trellis = cultivar.trellis;

  VineyardScene scene;
  scene.cultivar = cultivar.name;
  scene.seed = options.seed;
  VineyardSceneSummary& summary = scene.summary;

  const double min_spacing = kMinBunchSpacingRadii * cultivar.bunch.radius_m.max;
  const double row_length = std::max(trellis.row_length_m, options.num_bunches * min_spacing);
  summary.row_length_m = row_length;
  summary.row_extended = row_length > trellis.row_length_m;
  const double spacing = row_length / options.num_bunches;

  // Bunches: each hangs from the cordon on its peduncle, centred at x slots
  // with jitter of a quarter slot, so neighbours stay two radii apart.
  for (int k = 0; k < options.num_bunches; ++k) {
    Rng rng(MixSeed(MixSeed(options.seed, kBunchStreamTag), static_cast<uint64_t>(k)));
    Bunch bunch;
    bunch.id = k;
    bunch.instance_id = kBunchInstanceBase + k;
    bunch.radius_m = cultivar.bunch.radius_m.Sample(&rng);
    const double x = (k + 0.5) * spacing + rng.Uniform(-0.25, 0.25) * spacing;
    const double y = rng.Uniform(-0.02, 0.02);
    const Eigen::Vector3d top(x, y, trellis.cordon_height_m - trellis.cordon_radius_m);
    // Hanging direction: down, with a small sway.
    // One draw per statement, in the order GCC gives the expression they
    // replace (core/rng.h).
    const double sway_y = rng.Normal(0.0, 0.1);
    const double sway_x = rng.Normal(0.0, 0.1);
    const Eigen::Vector3d down = Eigen::Vector3d(sway_x, sway_y, -1.0).normalized();
    const double peduncle_length = cultivar.bunch.peduncle_length_m.Sample(&rng);
    const Eigen::Vector3d bunch_top = top + peduncle_length * down;
    bunch.centre_world = bunch_top + bunch.radius_m * down;
    bunch.peduncle = Peduncle{top,
                              bunch_top,
                              top + 0.5 * peduncle_length * down,
                              cultivar.bunch.peduncle_radius_m,
                              cultivar.bunch.cut_zone_radius_m,
                              kPeduncleInstanceBase + k};
    bunch.rachis = Segment{bunch_top, bunch.centre_world + 0.6 * bunch.radius_m * down, cultivar.bunch.rachis_radius_m};
    const double yaw = rng.Normal(0.0, options.approach_yaw_sd_rad);
    const double pitch = rng.Normal(0.0, options.approach_pitch_sd_rad);
    bunch.approach_dir_world =
        Eigen::Vector3d(std::sin(yaw) * std::cos(pitch), -std::cos(yaw) * std::cos(pitch), -std::sin(pitch));
    bunch.berries = PlaceBerries(cultivar, bunch.centre_world, bunch.radius_m, &rng);
    summary.num_berries += static_cast<int>(bunch.berries.size());

    const Eigen::Vector3f bunch_albedo = VaryAlbedo(cultivar.bunch.berry_albedo, cultivar.bunch.albedo_sd, &rng);
    for (const Berry& berry : bunch.berries) {
      scene.render.objects.push_back(RenderObject{meshes.berry, SphereTransform(berry.centre_world, berry.radius_m),
                                                  bunch.instance_id, SemanticClass::kBerry,
                                                  VaryAlbedo(bunch_albedo, 0.5 * cultivar.bunch.albedo_sd, &rng)});
    }
    scene.render.objects.push_back(RenderObject{meshes.cane, SegmentTransform(bunch.rachis), bunch.instance_id,
                                                SemanticClass::kRachis,
                                                VaryAlbedo(kRachisAlbedo, cultivar.bunch.albedo_sd, &rng)});
    scene.render.objects.push_back(RenderObject{
        meshes.cane,
        SegmentTransform(Segment{bunch.peduncle.top_world, bunch.peduncle.bottom_world, bunch.peduncle.radius_m}),
        bunch.peduncle.instance_id, SemanticClass::kPeduncle,
        VaryAlbedo(kRachisAlbedo, cultivar.bunch.albedo_sd, &rng)});

    // Leaves placed for this bunch, relative to its nominal approach axis.
    const Eigen::Vector3d& u = bunch.approach_dir_world;
    Eigen::Vector3d e1, e2;
    PerpendicularBasis(u, &e1, &e2);
    const int num_leaves = cultivar.leaves.per_bunch.Sample(&rng);
    for (int i = 0; i < num_leaves; ++i) {
      Leaf leaf;
      leaf.radius_m = cultivar.leaves.radius_m.Sample(&rng);
      const double offset = cultivar.leaves.offset_m.Sample(&rng);
      const double distance = cultivar.leaves.distance_m.Sample(&rng);
      const double phi = rng.Uniform(0.0, 2.0 * kPi);
      const Eigen::Vector3d lateral = std::cos(phi) * e1 + std::sin(phi) * e2;
      leaf.centre_world = bunch.centre_world - distance * u + offset * lateral;
      leaf.normal_world = TiltNormal(-u, cultivar.leaves.tilt_sd_rad, &rng);
      leaf.bunch_id = k;
      leaf.placed_offset_m = offset;
      leaf.placed_distance_m = distance;
      if (offset <= leaf.radius_m) {
        ++summary.leaves_near_axis;
      } else if (offset < bunch.radius_m + leaf.radius_m) {
        ++summary.leaves_lateral;
      } else {
        ++summary.leaves_distant;
      }
      const double spin = rng.Normal(0.0, 0.4);
      const Eigen::Vector3f albedo = VaryAlbedo(cultivar.leaves.albedo, cultivar.leaves.albedo_sd, &rng);
      leaf.id = static_cast<int>(scene.leaves.size());
      if (leaf.id >= kMaxLeaves) throw UsageError("scene exceeds the instance-id scheme: too many leaves");
      leaf.instance_id = kLeafInstanceBase + leaf.id;
      scene.render.objects.push_back(
          RenderObject{meshes.leaf, LeafTransform(leaf, spin), leaf.instance_id, SemanticClass::kLeaf, albedo});
      scene.leaves.push_back(leaf);
    }
    summary.num_bunch_leaves += num_leaves;
    scene.bunches.push_back(std::move(bunch));
  }
  summary.num_bunches = static_cast<int>(scene.bunches.size());

  // Canopy leaves, facing the robot side loosely, outside every bunch's
  // approach corridor.
  if (options.canopy) {
    const int requested = static_cast<int>(std::lround(cultivar.canopy.leaves_per_m * row_length));
    for (int j = 0; j < requested; ++j) {
      Rng rng(MixSeed(MixSeed(options.seed, kCanopyStreamTag), static_cast<uint64_t>(j)));
      Leaf leaf;
      leaf.radius_m = cultivar.leaves.radius_m.Sample(&rng);
      bool placed = false;
      for (int attempt = 0; attempt < kCanopyAttempts && !placed; ++attempt) {
        // One draw per statement, in the order GCC gives the expression they
        // replace (core/rng.h).
        const double height = cultivar.canopy.height_m.Sample(&rng);
        const double depth = cultivar.canopy.depth_m.Sample(&rng);
        const double along = rng.Uniform(0.0, row_length);
        leaf.centre_world = Eigen::Vector3d(along, depth, trellis.cordon_height_m + height);
        placed = !InBunchCorridor(scene.bunches, leaf.centre_world, leaf.radius_m);
      }
      if (!placed) {
        ++summary.canopy_leaves_dropped;
        continue;
      }
      leaf.normal_world = TiltNormal(Eigen::Vector3d::UnitY(), 2.0 * cultivar.leaves.tilt_sd_rad, &rng);
      const double spin = rng.Normal(0.0, 0.6);
      const Eigen::Vector3f albedo = VaryAlbedo(cultivar.leaves.albedo, cultivar.leaves.albedo_sd, &rng);
      leaf.id = static_cast<int>(scene.leaves.size());
      if (leaf.id >= kMaxLeaves) throw UsageError("scene exceeds the instance-id scheme: too many leaves");
      leaf.instance_id = kLeafInstanceBase + leaf.id;
      scene.render.objects.push_back(
          RenderObject{meshes.leaf, LeafTransform(leaf, spin), leaf.instance_id, SemanticClass::kLeaf, albedo});
      scene.leaves.push_back(leaf);
      ++summary.num_canopy_leaves;
    }
  }

  // Canes: the cordon along the row, and vertical shoots rising from it.
  auto add_cane = [&](const Segment& segment, bool cordon, Rng* rng) {
    Cane cane;
    cane.id = static_cast<int>(scene.canes.size());
    if (cane.id >= kMaxCanes) throw UsageError("scene exceeds the instance-id scheme: too many canes");
    cane.instance_id = kCaneInstanceBase + cane.id;
    cane.segment = segment;
    cane.cordon = cordon;
    scene.render.objects.push_back(RenderObject{meshes.cane, SegmentTransform(segment), cane.instance_id,
                                                SemanticClass::kCane, VaryAlbedo(kCaneAlbedo, 0.03, rng)});
    scene.canes.push_back(cane);
  };
  Rng shoot_rng(MixSeed(options.seed, kShootStreamTag));
  add_cane(Segment{Eigen::Vector3d(0.0, 0.0, trellis.cordon_height_m),
                   Eigen::Vector3d(row_length, 0.0, trellis.cordon_height_m), trellis.cordon_radius_m},
           true, &shoot_rng);
  const int num_shoots = std::max(1, static_cast<int>(std::floor(row_length / trellis.shoot_spacing_m)));
  for (int i = 0; i < num_shoots; ++i) {
    const double x = (i + 0.5) * row_length / num_shoots;
    const Eigen::Vector3d start(x, 0.0, trellis.cordon_height_m);
    // One draw per statement, in the order GCC gives the expression they
    // replace (core/rng.h).
    const double lean_y = shoot_rng.Normal(0.0, 0.08);
    const double lean_x = shoot_rng.Normal(0.0, 0.08);
    const Eigen::Vector3d lean(lean_x, lean_y, 1.0);
    add_cane(Segment{start, start + trellis.shoot_length_m * lean.normalized(), trellis.shoot_radius_m}, false,
             &shoot_rng);
  }

  // Posts at both row ends and evenly between, at most post_spacing apart.
  const int post_intervals = std::max(1, static_cast<int>(std::ceil(row_length / trellis.post_spacing_m - 1e-9)));
  if (post_intervals + 1 > kMaxPosts) throw UsageError("scene exceeds the instance-id scheme: too many posts");
  std::vector<double> post_x;
  for (int i = 0; i <= post_intervals; ++i) post_x.push_back(row_length * i / post_intervals);
  for (double x : post_x) {
    Post post;
    post.id = static_cast<int>(scene.posts.size());
    post.instance_id = kPostInstanceBase + post.id;
    post.base_world = Eigen::Vector3d(x, 0.0, 0.0);
    post.height_m = trellis.post_height_m;
    post.radius_m = trellis.post_radius_m;
    Eigen::Affine3d t = Eigen::Affine3d::Identity();
    t.translate(post.base_world);
    t.scale(Eigen::Vector3d(post.radius_m, post.radius_m, post.height_m));
    scene.render.objects.push_back(RenderObject{meshes.post, t, post.instance_id, SemanticClass::kPost,
                                                VaryAlbedo(kPostAlbedo, 0.03, &shoot_rng)});
    scene.posts.push_back(post);
  }

  if (options.ground) {
    // Wide enough to fill the view of a camera up to a few metres off the row.
    Eigen::Affine3d t = Eigen::Affine3d::Identity();
    t.translate(Eigen::Vector3d(0.5 * row_length, 0.0, 0.0));
    t.scale(Eigen::Vector3d(row_length + 10.0, 10.0, 1.0));
    scene.render.objects.push_back(
        RenderObject{meshes.ground, t, kGroundInstanceId, SemanticClass::kGround, kGroundAlbedo});
  }
  summary.num_render_objects = static_cast<int>(scene.render.objects.size());
  return scene;
}

}  // namespace seereach::sim
