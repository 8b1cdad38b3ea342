// The active-viewpoint baseline: occupancy fusion, the occlusion test, the
// next-best-view search and the policy wrapper (planner/active_viewpoint.h,
// docs/planner.md).

#include "planner/active_viewpoint.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include <time.h>

#include <fmt/format.h>
#include <Eigen/Geometry>

// OctoMap's header templates print debug lines on stderr unless told not to.
#define OCTOMAP_NODEBUGOUT
#include <octomap/OcTree.h>

#include "core/error.h"
#include "core/math.h"
#include "labeling/sample_plan.h"

namespace seereach::planner {
namespace {

octomap::point3d Point(const Eigen::Vector3d& p) {
  return octomap::point3d(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()));
}

Json Vec3(const Eigen::Vector3d& v) { return Json::array({v.x(), v.y(), v.z()}); }

double ThreadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

bool Finite(const std::vector<double>& values) {
  return std::all_of(values.begin(), values.end(), [](double v) { return std::isfinite(v); });
}

}  // namespace

// ---- Options ------------------------------------------------------------------

bool ActiveViewpointOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* field, const std::string& why) {
    *error = fmt::format("{} {}", field, why);
    return false;
  };
  auto positive = [&](double v, const char* field) {
    return (v > 0.0 && std::isfinite(v)) || fail(field, fmt::format("must be positive, got {}", v));
  };
  auto nonneg = [&](double v, const char* field) {
    return (v >= 0.0 && std::isfinite(v)) || fail(field, fmt::format("must not be negative, got {}", v));
  };
  if (!(voxel_size_m >= 0.002 && voxel_size_m <= 0.5)) {
    return fail("voxel_size_m", fmt::format("must be in [0.002, 0.5] m, got {}", voxel_size_m));
  }
  if (!positive(integration_max_range_m, "integration_max_range_m")) return false;
  if (integration_pixel_stride < 1) return fail("integration_pixel_stride", "must be at least 1");
  if (!positive(target_region_radius_m, "target_region_radius_m")) return false;
  if (target_region_radius_m < 0.5 * voxel_size_m) {
    return fail("target_region_radius_m", fmt::format("must be at least half a voxel ({} m), got {}",
                                                      0.5 * voxel_size_m, target_region_radius_m));
  }
  if (!positive(occlusion_radius_m, "occlusion_radius_m") || !nonneg(occlusion_margin_m, "occlusion_margin_m")) {
    return false;
  }
  if (!(occlusion_fraction_min > 0.0 && occlusion_fraction_min <= 1.0)) {
    return fail("occlusion_fraction_min", fmt::format("must be in (0, 1], got {}", occlusion_fraction_min));
  }
  if (!Finite(wrist_yaw_offsets_rad)) return fail("wrist_yaw_offsets_rad", "must be finite");
  if (!Finite(wrist_pitch_offsets_rad)) return fail("wrist_pitch_offsets_rad", "must be finite");
  if (!Finite(base_offsets_m)) return fail("base_offsets_m", "must be finite");
  for (double b : back_off_offsets_m) {
    if (!(b > 0.0 && std::isfinite(b))) return fail("back_off_offsets_m", fmt::format("must be positive, got {}", b));
  }
  if (rays_per_axis < 1 || rays_per_axis > 256) {
    return fail("rays_per_axis", fmt::format("must be in [1, 256], got {}", rays_per_axis));
  }
  if (!positive(ray_max_range_m, "ray_max_range_m")) return false;
  if (!nonneg(cost_per_m, "cost_per_m") || !nonneg(cost_per_rad, "cost_per_rad") || !nonneg(cost_per_s, "cost_per_s") ||
      !nonneg(min_utility_voxels, "min_utility_voxels")) {
    return false;
  }
  if (max_moves_per_episode < 0) return fail("max_moves_per_episode", "must not be negative");
  return true;
}

Json ActiveViewpointOptions::ToJson() const {
  return Json{{"voxel_size_m", voxel_size_m},
              {"integration_max_range_m", integration_max_range_m},
              {"integration_pixel_stride", integration_pixel_stride},
              {"target_region_radius_m", target_region_radius_m},
              {"occlusion_radius_m", occlusion_radius_m},
              {"occlusion_margin_m", occlusion_margin_m},
              {"occlusion_fraction_min", occlusion_fraction_min},
              {"wrist_yaw_offsets_rad", wrist_yaw_offsets_rad},
              {"wrist_pitch_offsets_rad", wrist_pitch_offsets_rad},
              {"base_offsets_m", base_offsets_m},
              {"back_off_offsets_m", back_off_offsets_m},
              {"rays_per_axis", rays_per_axis},
              {"ray_max_range_m", ray_max_range_m},
              {"cost_per_m", cost_per_m},
              {"cost_per_rad", cost_per_rad},
              {"cost_per_s", cost_per_s},
              {"min_utility_voxels", min_utility_voxels},
              {"max_moves_per_episode", max_moves_per_episode}};
}

// ---- Kinematics -----------------------------------------------------------------

Eigen::Vector3d CameraCentreOf(const Eigen::Vector3d& target, double base_x_m, double base_y_m, double extension_m,
                               double wrist_yaw_rad, double wrist_pitch_rad) {
  const Eigen::Vector2d rel(base_x_m - target.x(), base_y_m - target.y());
  const double d = rel.norm();
  const Eigen::Vector2d h = d > 1e-12 ? Eigen::Vector2d(rel / d) : Eigen::Vector2d(0.0, 1.0);
  const double cy = std::cos(wrist_yaw_rad), sy = std::sin(wrist_yaw_rad);
  const Eigen::Vector2d hr(cy * h.x() - sy * h.y(), sy * h.x() + cy * h.y());
  const double cp = std::cos(wrist_pitch_rad), sp = std::sin(wrist_pitch_rad);
  return target + (d - extension_m) * Eigen::Vector3d(cp * hr.x(), cp * hr.y(), sp);
}

Eigen::Vector3d TargetEstimateOf(const sim::Proprioception& p) {
  return Eigen::Vector3d(p.target_estimate_m[0], p.target_estimate_m[1], p.target_estimate_m[2]);
}

Eigen::Vector3d CameraCentreOf(const sim::Proprioception& p) {
  return CameraCentreOf(TargetEstimateOf(p), p.base_x_m, p.base_y_m, p.arm_extension_m, p.wrist_yaw_rad,
                        p.wrist_pitch_rad);
}

Pose CameraPoseOf(const sim::Proprioception& p) { return LookAtPose(CameraCentreOf(p), TargetEstimateOf(p)); }

// ---- Occupancy map ------------------------------------------------------------------

struct OccupancyMap::Impl {
  explicit Impl(double resolution) : tree(resolution) {}
  octomap::OcTree tree;
  mutable octomap::KeyRay ray;  // reused: a KeyRay allocates its whole capacity

  const octomap::OcTreeNode* Node(const octomap::OcTreeKey& key) const { return tree.search(key); }
  bool Occupied(const octomap::OcTreeKey& key) const {
    const octomap::OcTreeNode* n = tree.search(key);
    return n && tree.isNodeOccupied(n);
  }
  Eigen::Vector3d Centre(const octomap::OcTreeKey& key) const {
    return Eigen::Vector3d(tree.keyToCoord(key[0]), tree.keyToCoord(key[1]), tree.keyToCoord(key[2]));
  }
  // Calls f(key, centre) for every voxel with centre within r of c.
  template <typename F>
  void ForEachWithin(const Eigen::Vector3d& c, double r, F&& f) const {
    octomap::OcTreeKey lo, hi;
    if (!tree.coordToKeyChecked(Point(c - Eigen::Vector3d::Constant(r)), lo) ||
        !tree.coordToKeyChecked(Point(c + Eigen::Vector3d::Constant(r)), hi)) {
      return;
    }
    octomap::OcTreeKey k;
    for (unsigned x = lo[0]; x <= hi[0]; ++x) {
      for (unsigned y = lo[1]; y <= hi[1]; ++y) {
        for (unsigned z = lo[2]; z <= hi[2]; ++z) {
          k[0] = static_cast<octomap::key_type>(x);
          k[1] = static_cast<octomap::key_type>(y);
          k[2] = static_cast<octomap::key_type>(z);
          const Eigen::Vector3d centre = Centre(k);
          if ((centre - c).norm() <= r) f(k, centre);
        }
      }
    }
  }
};

OccupancyMap::OccupancyMap(double voxel_size_m) : impl_(std::make_unique<Impl>(voxel_size_m)) {}
OccupancyMap::~OccupancyMap() = default;
OccupancyMap::OccupancyMap(OccupancyMap&&) noexcept = default;
OccupancyMap& OccupancyMap::operator=(OccupancyMap&&) noexcept = default;

void OccupancyMap::Clear() { impl_->tree.clear(); }
double OccupancyMap::voxel_size_m() const { return impl_->tree.getResolution(); }
int64_t OccupancyMap::num_leaves() const { return static_cast<int64_t>(impl_->tree.getNumLeafNodes()); }

int OccupancyMap::InsertDepth(const std::vector<uint16_t>& depth_mm, const Camera& camera, const Pose& world_from_cam,
                              double max_range_m, int pixel_stride) {
  SEEREACH_CHECK(depth_mm.size() == static_cast<size_t>(camera.width) * camera.height, "depth image size");
  octomap::Pointcloud scan;
  const Eigen::Matrix3d rot = world_from_cam.rotation.toRotationMatrix();
  int used = 0;
  for (int y = 0; y < camera.height; y += pixel_stride) {
    for (int x = 0; x < camera.width; x += pixel_stride) {
      const uint16_t mm = depth_mm[static_cast<size_t>(y) * camera.width + x];
      if (mm == 0) continue;  // a hole or nothing in range: no evidence either way
      const double z = mm * 1e-3;
      const Eigen::Vector3d p_cam((x - camera.cx) / camera.fx * z, (y - camera.cy) / camera.fy * z, z);
      scan.push_back(Point(rot * p_cam + world_from_cam.translation));
      ++used;
    }
  }
  // Discretized: readings that end in one voxel cast one ray (a close
  // view puts dozens of pixels in a voxel), which keeps fusion within the
  // slow branch's period.
  impl_->tree.insertPointCloud(scan, Point(world_from_cam.translation), max_range_m, /*lazy_eval=*/true,
                               /*discretize=*/true);
  impl_->tree.updateInnerOccupancy();
  return used;
}

void OccupancyMap::MarkOccupied(const Eigen::Vector3d& p) { impl_->tree.updateNode(Point(p), true); }
void OccupancyMap::MarkFree(const Eigen::Vector3d& p) { impl_->tree.updateNode(Point(p), false); }

VoxelState OccupancyMap::State(const Eigen::Vector3d& p) const {
  const octomap::OcTreeNode* n = impl_->tree.search(Point(p));
  if (!n) return VoxelState::kUnknown;
  return impl_->tree.isNodeOccupied(n) ? VoxelState::kOccupied : VoxelState::kFree;
}

int OccupancyMap::CountVoxelsWithin(const Eigen::Vector3d& c, double r) const {
  int n = 0;
  impl_->ForEachWithin(c, r, [&](const octomap::OcTreeKey&, const Eigen::Vector3d&) { ++n; });
  return n;
}

int OccupancyMap::CountUnknownWithin(const Eigen::Vector3d& c, double r) const {
  int n = 0;
  impl_->ForEachWithin(c, r, [&](const octomap::OcTreeKey& k, const Eigen::Vector3d&) { n += !impl_->Node(k); });
  return n;
}

int OccupancyMap::InformationGain(const Eigen::Vector3d& camera, const Eigen::Vector3d& target, double region_radius_m,
                                  int rays_per_axis, double max_range_m) const {
  const Eigen::Vector3d axis = target - camera;
  const double d = axis.norm();
  if (d < 1e-9) return 0;
  const Eigen::Vector3d z = axis / d;
  Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ());
  if (x.norm() < 1e-9) x = Eigen::Vector3d::UnitX();
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  // The grid spans the region's angular extent (the whole forward
  // hemisphere's tangent square when the camera is inside the region).
  const double half = d > region_radius_m ? std::tan(std::asin(region_radius_m / d)) : 1.0;
  const double length = std::min(max_range_m, d + region_radius_m + voxel_size_m());
  const double r2 = region_radius_m * region_radius_m;
  octomap::KeySet gained;
  const octomap::OcTree& tree = impl_->tree;
  for (int i = 0; i < rays_per_axis; ++i) {
    for (int j = 0; j < rays_per_axis; ++j) {
      const double u = half * (2.0 * (i + 0.5) / rays_per_axis - 1.0);
      const double v = half * (2.0 * (j + 0.5) / rays_per_axis - 1.0);
      const Eigen::Vector3d dir = (z + u * x + v * y).normalized();
      if (!tree.computeRayKeys(Point(camera), Point(camera + length * dir), impl_->ray)) continue;
      bool first = true;
      for (const octomap::OcTreeKey& key : impl_->ray) {
        // The camera's own voxel is never an obstacle: it stands there.
        if (first) {
          first = false;
          continue;
        }
        const octomap::OcTreeNode* node = tree.search(key);
        if (node) {
          if (tree.isNodeOccupied(node)) break;
          continue;
        }
        if ((impl_->Centre(key) - target).squaredNorm() <= r2) gained.insert(key);
      }
    }
  }
  return static_cast<int>(gained.size());
}

bool OccupancyMap::SegmentBlocked(const Eigen::Vector3d& a, const Eigen::Vector3d& b) const {
  const octomap::OcTree& tree = impl_->tree;
  if (!tree.computeRayKeys(Point(a), Point(b), impl_->ray)) return true;
  bool first = true;
  for (const octomap::OcTreeKey& key : impl_->ray) {
    if (first) {
      first = false;
      continue;
    }
    if (impl_->Occupied(key)) return true;
  }
  octomap::OcTreeKey end;
  return tree.coordToKeyChecked(Point(b), end) && impl_->Occupied(end);
}

// ---- Occlusion test -------------------------------------------------------------------

Json OcclusionTest::ToJson() const {
  return Json{{"target_depth_m", target_depth_m},
              {"disk_radius_px", disk_radius_px},
              {"pixels", pixels},
              {"readings", readings},
              {"occluders", occluders},
              {"occluded_fraction", occluded_fraction},
              {"occluded", occluded}};
}

OcclusionTest TestOcclusion(const sim::Observation& obs, const sim::HarvestOptions& harvest,
                            const ActiveViewpointOptions& options) {
  OcclusionTest t;
  const Camera camera = sim::WristCamera(harvest);
  if (obs.width != camera.width || obs.height != camera.height ||
      obs.depth_mm.size() != static_cast<size_t>(camera.width) * camera.height) {
    return t;
  }
  const Pose pose = CameraPoseOf(obs.proprio);
  const Eigen::Vector3d target_cam = pose.Inverse() * TargetEstimateOf(obs.proprio);
  if (target_cam.z() <= 1e-6) return t;
  t.target_depth_m = target_cam.z();
  const double u = camera.fx * target_cam.x() / target_cam.z() + camera.cx;
  const double v = camera.fy * target_cam.y() / target_cam.z() + camera.cy;
  t.disk_radius_px = std::max(1.0, camera.fx * options.occlusion_radius_m / target_cam.z());
  const double r = t.disk_radius_px;
  const double closer_than_m = t.target_depth_m - options.occlusion_margin_m;
  const int x0 = std::max(0, static_cast<int>(std::floor(u - r))),
            x1 = std::min(camera.width - 1, static_cast<int>(std::ceil(u + r)));
  const int y0 = std::max(0, static_cast<int>(std::floor(v - r))),
            y1 = std::min(camera.height - 1, static_cast<int>(std::ceil(v + r)));
  for (int y = y0; y <= y1; ++y) {
    for (int x = x0; x <= x1; ++x) {
      if ((x - u) * (x - u) + (y - v) * (y - v) > r * r) continue;
      ++t.pixels;
      const uint16_t mm = obs.depth_mm[static_cast<size_t>(y) * camera.width + x];
      if (mm == 0) continue;
      ++t.readings;
      t.occluders += mm * 1e-3 < closer_than_m;
    }
  }
  t.occluded_fraction = t.readings > 0 ? static_cast<double>(t.occluders) / t.readings : 0.0;
  t.occluded = t.readings > 0 && t.occluded_fraction >= options.occlusion_fraction_min;
  return t;
}

// ---- Candidates and the search -------------------------------------------------------

const char* ViewpointKindName(ViewpointKind kind) {
  switch (kind) {
    case ViewpointKind::kStay: return "stay";
    case ViewpointKind::kWrist: return "wrist";
    case ViewpointKind::kReposition: return "reposition";
    case ViewpointKind::kBackOff: return "back_off";
  }
  return "?";
}

Json ViewpointCandidate::ToJson() const {
  return Json{{"kind", ViewpointKindName(kind)},
              {"plan", sim::PlanToString(plan)},
              {"camera_centre_m", Vec3(camera_centre_m)},
              {"camera_travel_m", camera_travel_m},
              {"wrist_rotation_rad", wrist_rotation_rad},
              {"restoration_s", restoration_s},
              {"path_blocked", path_blocked},
              {"gain_voxels", gain_voxels},
              {"cost_voxels", cost_voxels},
              {"utility", utility}};
}

std::vector<ViewpointCandidate> GenerateCandidates(const sim::Proprioception& p, const ActiveViewpointOptions& options,
                                                   const sim::HarvestOptions& harvest) {
  const Eigen::Vector3d target = TargetEstimateOf(p);
  const Eigen::Vector3d c0 = CameraCentreOf(p);
  const double cone = harvest.dexterity_cone_deg * kRadiansPerDegree;
  auto restoration = [&](sim::HarvestOption option) {
    return static_cast<int>(option) == p.current_option ? 0.0 : harvest.restoration_s[static_cast<int>(option)];
  };
  std::vector<ViewpointCandidate> out;
  ViewpointCandidate stay;
  stay.camera_centre_m = c0;
  out.push_back(stay);
  for (double dy : options.wrist_yaw_offsets_rad) {
    for (double dp : options.wrist_pitch_offsets_rad) {
      if (dy == 0.0 && dp == 0.0) continue;
      const double yaw = p.wrist_yaw_rad + dy, pitch = p.wrist_pitch_rad + dp;
      if (std::hypot(yaw, pitch) > cone + 1e-9) continue;
      ViewpointCandidate c;
      c.kind = ViewpointKind::kWrist;
      c.plan = {sim::PlanStep{sim::HarvestOption::kReconfigureWrist, yaw, pitch}};
      c.camera_centre_m = CameraCentreOf(target, p.base_x_m, p.base_y_m, p.arm_extension_m, yaw, pitch);
      c.wrist_rotation_rad = std::hypot(dy, dp);
      c.restoration_s = restoration(sim::HarvestOption::kReconfigureWrist);
      out.push_back(c);
    }
  }
  for (double dx : options.base_offsets_m) {
    if (dx == 0.0) continue;
    const double x = p.base_x_m + dx;
    // The reposition keeps the extension unless the camera would come
    // closer than the closest reach (the simulator's rule).
    const double root = std::hypot(x - target.x(), p.base_y_m - target.y());
    const double e =
        std::clamp(std::min(p.arm_extension_m, root - harvest.closest_reach_m), 0.0, harvest.reach_limit_m);
    ViewpointCandidate c;
    c.kind = ViewpointKind::kReposition;
    c.plan = {sim::PlanStep{sim::HarvestOption::kReposition, x}};
    c.camera_centre_m = CameraCentreOf(target, x, p.base_y_m, e, p.wrist_yaw_rad, p.wrist_pitch_rad);
    c.restoration_s = restoration(sim::HarvestOption::kReposition);
    out.push_back(c);
  }
  const double d0 = (c0 - target).norm();
  for (double db : options.back_off_offsets_m) {
    if (d0 < 1e-9) break;
    ViewpointCandidate c;
    c.kind = ViewpointKind::kBackOff;
    c.plan = {sim::PlanStep{sim::HarvestOption::kBackOff, d0 + db}};
    c.camera_centre_m = target + (c0 - target) * ((d0 + db) / d0);
    c.restoration_s = restoration(sim::HarvestOption::kBackOff);
    out.push_back(c);
  }
  for (ViewpointCandidate& c : out) c.camera_travel_m = (c.camera_centre_m - c0).norm();
  return out;
}

NbvDecision PlanNextBestView(const OccupancyMap& map, const sim::Proprioception& p,
                             const ActiveViewpointOptions& options, const sim::HarvestOptions& harvest) {
  const auto t0 = std::chrono::steady_clock::now();
  const double cpu0 = ThreadCpuSeconds();
  NbvDecision dec;
  dec.t_s = p.time_s;
  const Eigen::Vector3d target = TargetEstimateOf(p);
  const Eigen::Vector3d c0 = CameraCentreOf(p);
  dec.region_voxels = map.CountVoxelsWithin(target, options.target_region_radius_m);
  dec.region_unknown_voxels = map.CountUnknownWithin(target, options.target_region_radius_m);
  dec.candidates = GenerateCandidates(p, options, harvest);
  for (size_t i = 0; i < dec.candidates.size(); ++i) {
    ViewpointCandidate& c = dec.candidates[i];
    c.cost_voxels = options.cost_per_m * c.camera_travel_m + options.cost_per_rad * c.wrist_rotation_rad +
                    options.cost_per_s * c.restoration_s;
    c.path_blocked = i > 0 && map.SegmentBlocked(c0, c.camera_centre_m);
    if (!c.path_blocked) {
      c.gain_voxels = map.InformationGain(c.camera_centre_m, target, options.target_region_radius_m,
                                          options.rays_per_axis, options.ray_max_range_m);
    }
    c.utility = c.gain_voxels - c.cost_voxels;
    if (!c.path_blocked && c.utility > dec.candidates[dec.best].utility) dec.best = static_cast<int>(i);
  }
  dec.move = dec.best > 0 && dec.candidates[dec.best].utility >= dec.candidates[0].utility + options.min_utility_voxels;
  dec.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  dec.cpu_seconds = ThreadCpuSeconds() - cpu0;
  return dec;
}

Json NbvDecision::ToJson(bool with_candidates) const {
  int blocked = 0;
  for (const ViewpointCandidate& c : candidates) blocked += c.path_blocked;
  Json j{{"t_s", t_s},
         {"occlusion", occlusion.ToJson()},
         {"region_voxels", region_voxels},
         {"region_unknown_voxels", region_unknown_voxels},
         {"candidates_evaluated", static_cast<int>(candidates.size())},
         {"candidates_blocked", blocked},
         {"move", move},
         {"stay", candidates.empty() ? Json(nullptr) : candidates.front().ToJson()},
         {"best", candidates.empty() ? Json(nullptr) : candidates[best].ToJson()}};
  if (with_candidates) {
    Json all = Json::array();
    for (const ViewpointCandidate& c : candidates) all.push_back(c.ToJson());
    j["candidates"] = all;
  }
  return j;
}

// ---- Reports -------------------------------------------------------------------------

Json ActiveViewpointEpisodeReport::ToJson() const {
  Json d = Json::array();
  for (const NbvDecision& dec : decisions) d.push_back(dec.ToJson(false));
  return Json{{"episode_id", episode_id},
              {"inner_policy", inner_policy},
              {"slow_calls", slow_calls},
              {"occluded_observations", occluded_observations},
              {"nbv_moves", nbv_moves},
              {"handed_back", handed_back},
              {"decisions", d}};
}

void ActiveViewpointReportSink::Add(ActiveViewpointEpisodeReport report) {
  std::lock_guard<std::mutex> lock(mutex_);
  reports_.push_back(std::move(report));
}

std::vector<ActiveViewpointEpisodeReport> ActiveViewpointReportSink::Reports() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<ActiveViewpointEpisodeReport> out = reports_;
  std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.episode_id < b.episode_id; });
  return out;
}

Json ActiveViewpointRunJson(const std::vector<ActiveViewpointEpisodeReport>& reports,
                            const ActiveViewpointOptions& options) {
  int occluded = 0, moved = 0, moves = 0, decisions = 0;
  Json episodes = Json::array();
  for (const ActiveViewpointEpisodeReport& r : reports) {
    occluded += r.occluded_observations > 0;
    moved += r.nbv_moves > 0;
    moves += r.nbv_moves;
    decisions += static_cast<int>(r.decisions.size());
    episodes.push_back(r.ToJson());
  }
  return Json{{"format", "seereach.active_viewpoint_report"},
              {"format_version", 1},
              {"options", options.ToJson()},
              {"episodes_total", static_cast<int>(reports.size())},
              {"episodes_occluded", occluded},
              {"episodes_moved", moved},
              {"nbv_moves", moves},
              {"nbv_decisions", decisions},
              {"episodes", episodes}};
}

std::string ActiveViewpointRunText(const std::vector<ActiveViewpointEpisodeReport>& reports) {
  std::vector<double> ms, cpu_ms;
  int occluded = 0, moves = 0;
  for (const ActiveViewpointEpisodeReport& r : reports) {
    occluded += r.occluded_observations > 0;
    moves += r.nbv_moves;
    for (const NbvDecision& d : r.decisions) {
      ms.push_back(d.seconds * 1e3);
      cpu_ms.push_back(d.cpu_seconds * 1e3);
    }
  }
  std::sort(ms.begin(), ms.end());
  std::sort(cpu_ms.begin(), cpu_ms.end());
  auto at = [](const std::vector<double>& v, double q) {
    return v.empty() ? 0.0 : v[static_cast<size_t>(q * static_cast<double>(v.size() - 1) + 0.5)];
  };
  return fmt::format(
      "active-viewpoint: {} of {} episodes occluded at a slow tick, {} NBV moves, {} NBV evaluations "
      "(wall median {:.2f} ms, p90 {:.2f} ms; CPU median {:.2f} ms, p90 {:.2f} ms)",
      occluded, reports.size(), moves, ms.size(), at(ms, 0.5), at(ms, 0.9), at(cpu_ms, 0.5), at(cpu_ms, 0.9));
}

// ---- The policy ------------------------------------------------------------------------

ActiveViewpointPolicy::ActiveViewpointPolicy(std::unique_ptr<sim::HarvestPolicy> inner,
                                             const ActiveViewpointOptions& options, const sim::HarvestOptions& harvest,
                                             std::shared_ptr<ActiveViewpointReportSink> sink)
    : inner_(std::move(inner)),
      options_(options),
      harvest_(harvest),
      sink_(std::move(sink)),
      map_(options.voxel_size_m) {
  SEEREACH_CHECK(inner_ != nullptr, "the active-viewpoint policy needs an inner policy");
}

ActiveViewpointPolicy::~ActiveViewpointPolicy() { FlushReport(); }

std::string ActiveViewpointPolicy::Name() const { return "active-viewpoint/" + inner_->Name(); }

void ActiveViewpointPolicy::FlushReport() {
  if (!episode_open_) return;
  episode_open_ = false;
  if (sink_) sink_->Add(report_);
}

void ActiveViewpointPolicy::BeginEpisode(const sim::EpisodeContext& context) {
  FlushReport();
  map_.Clear();
  report_ = ActiveViewpointEpisodeReport{};
  report_.episode_id = context.episode_id;
  report_.inner_policy = inner_->Name();
  move_pending_ = false;
  moving_ = false;
  move_plan_.clear();
  follower_ = sim::PlanFollower();
  episode_open_ = true;
  inner_->BeginEpisode(context);
}

sim::SlowResult ActiveViewpointPolicy::Slow(const sim::Observation& obs) {
  ++report_.slow_calls;
  sim::SlowResult result = inner_->Slow(obs);
  const Camera camera = sim::WristCamera(harvest_);
  if (obs.width != camera.width || obs.height != camera.height ||
      obs.depth_mm.size() != static_cast<size_t>(camera.width) * camera.height) {
    return result;  // not this camera's image: nothing to fuse or test
  }
  map_.InsertDepth(obs.depth_mm, camera, CameraPoseOf(obs.proprio), options_.integration_max_range_m,
                   options_.integration_pixel_stride);
  if (move_pending_ || moving_) return result;
  const OcclusionTest occlusion = TestOcclusion(obs, harvest_, options_);
  if (!occlusion.occluded) {
    if (report_.occluded_observations > 0) report_.handed_back = "unoccluded";
    return result;
  }
  ++report_.occluded_observations;
  if (report_.nbv_moves >= options_.max_moves_per_episode) {
    report_.handed_back = "budget";
    return result;
  }
  NbvDecision decision = PlanNextBestView(map_, obs.proprio, options_, harvest_);
  decision.occlusion = occlusion;
  if (decision.move) {
    move_pending_ = true;
    move_observation_s_ = obs.time_s;
    move_plan_ = decision.candidates[decision.best].plan;
    ++report_.nbv_moves;
    report_.handed_back = "moving";
  } else {
    report_.handed_back = "no_gain";
  }
  report_.decisions.push_back(std::move(decision));
  return result;
}

sim::Action ActiveViewpointPolicy::Fast(const sim::SlowResult& cached, const sim::Proprioception& proprio) {
  // The move acts once the slow result of the observation it was planned
  // on has arrived, as the slow branch's latency demands.
  if (move_pending_ && cached.valid && cached.observation_time_s >= move_observation_s_ - 1e-9) {
    follower_ = sim::PlanFollower(move_plan_, harvest_);
    move_pending_ = false;
    moving_ = true;
  }
  if (moving_) {
    const sim::Action a = follower_.Next(proprio);
    if (!follower_.done()) return a;
    moving_ = false;
    report_.handed_back = "after_move";
  }
  return inner_->Fast(cached, proprio);
}

std::unique_ptr<sim::HarvestPolicy> MakeActiveViewpointPolicy(std::unique_ptr<sim::HarvestPolicy> inner,
                                                              const ActiveViewpointOptions& options,
                                                              const sim::HarvestOptions& harvest,
                                                              std::shared_ptr<ActiveViewpointReportSink> sink) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("active-viewpoint: " + error);
  if (!harvest.IsValid(&error)) throw UsageError("active-viewpoint: harvest options: " + error);
  if (!inner) throw UsageError("active-viewpoint: no inner policy");
  return std::make_unique<ActiveViewpointPolicy>(std::move(inner), options, harvest, std::move(sink));
}

}  // namespace seereach::planner
