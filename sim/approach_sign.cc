#include "sim/approach_sign.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "labeling/criterion.h"
#include "sim/renderer.h"

namespace seereach::sim {

void RendererOccluder::Occluded(const Eigen::Vector3d& from_world, std::span<const Eigen::Vector3d> to_world,
                                std::span<const int32_t> excluded_instance_ids, double clearance_m,
                                std::vector<uint8_t>* blocked) const {
  *blocked = renderer_.SegmentsOccluded(from_world, to_world, excluded_instance_ids, clearance_m);
}

bool ApproachSignOptions::IsValid(std::string* error) const {
  if (!(visible_fraction_min > 0.0 && visible_fraction_min <= 1.0)) {
    *error = "visible_fraction_min must be in (0, 1]";
  } else if (!(closest_reach_m > 0.0)) {
    *error = "closest_reach_m must be positive";
  } else if (!(obstacle_clearance_m >= 0.0)) {
    *error = "obstacle_clearance_m must not be negative";
  } else if (!(step_m > 0.0)) {
    *error = "step_m must be positive";
  } else if (!(ray_clearance_m >= 0.0)) {
    *error = "ray_clearance_m must not be negative";
  } else if (!sampling.IsValid(error)) {
    return false;
  } else {
    return true;
  }
  return false;
}

double DiskVisibleFraction(const SegmentOccluder& occluder, const Eigen::Vector3d& camera_world,
                           const Eigen::Vector3d& target_world, double target_radius_m,
                           std::span<const int32_t> target_instance_ids, const DiskSampling& sampling,
                           double ray_clearance_m) {
  DiskTarget disk;
  disk.centre_world = target_world;
  disk.normal_world = camera_world - target_world;
  disk.radius_m = target_radius_m;
  const std::vector<Eigen::Vector3d> points = DiskSamplePoints(disk, sampling);
  std::vector<uint8_t> blocked;
  occluder.Occluded(camera_world, points, target_instance_ids, ray_clearance_m, &blocked);
  if (sampling.rim_counts_as_area) {
    int visible = 0;
    for (uint8_t b : blocked) visible += b == 0;
    return points.empty() ? 0.0 : static_cast<double>(visible) / static_cast<double>(points.size());
  }
  // The interior points carry equal shares of the area, the rim points
  // none: they only tell "touched" from "wholly visible" (an interior seen
  // whole with a rim point blocked reads half an interior share below 1).
  const size_t interior = std::min(points.size(), static_cast<size_t>(std::max(0, sampling.num_interior_points)));
  size_t visible_interior = 0, visible_rim = 0;
  for (size_t i = 0; i < blocked.size(); ++i) (i < interior ? visible_interior : visible_rim) += blocked[i] == 0;
  if (interior == 0)
    return points.empty() ? 0.0 : static_cast<double>(visible_rim) / static_cast<double>(points.size());
  if (visible_interior == interior && visible_rim < points.size() - interior) {
    return 1.0 - 0.5 / static_cast<double>(interior);
  }
  return static_cast<double>(visible_interior) / static_cast<double>(interior);
}

std::optional<double> FirstObstacleDistance(const SegmentOccluder& occluder, const Eigen::Vector3d& from_world,
                                            const Eigen::Vector3d& direction, double max_distance_m,
                                            std::span<const int32_t> excluded_instance_ids) {
  if (!(max_distance_m > 0.0)) return std::nullopt;
  std::vector<uint8_t> blocked;
  auto blocked_within = [&](double t) {
    const Eigen::Vector3d end[1] = {from_world + t * direction};
    occluder.Occluded(from_world, end, excluded_instance_ids, 0.0, &blocked);
    return blocked[0] != 0;
  };
  if (!blocked_within(max_distance_m)) return std::nullopt;
  // A longer segment along the same ray is blocked whenever a shorter one
  // is, so the first hit is where "blocked within t" switches.
  double lo = 0.0, hi = max_distance_m;
  while (hi - lo > 1e-4) {
    const double mid = 0.5 * (lo + hi);
    (blocked_within(mid) ? hi : lo) = mid;
  }
  return hi;
}

ApproachSignResult PhysicalApproachSign(const SegmentOccluder& occluder, const Eigen::Vector3d& camera_world,
                                        const Eigen::Vector3d& target_world, double target_radius_m,
                                        std::span<const int32_t> target_instance_ids,
                                        const ApproachSignOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("approach sign options: " + error);
  ApproachSignResult r;
  const double d = (target_world - camera_world).norm();
  if (!(d >= kMinCameraDistance_m)) return r;
  r.d_m = d;
  const Eigen::Vector3d u = (target_world - camera_world) / d;
  auto visible_fraction = [&](double d_prime) {
    return DiskVisibleFraction(occluder, target_world - d_prime * u, target_world, target_radius_m, target_instance_ids,
                               options.sampling, options.ray_clearance_m);
  };
  r.visible_fraction_now = visible_fraction(d);
  r.num_distances = 1;
  const bool visible_now = r.visible_fraction_now >= options.visible_fraction_min;

  // Where the approach ends: the closest reach, or an obstacle on the line.
  r.closest_admissible_m = std::min(d, options.closest_reach_m);
  if (d > options.closest_reach_m) {
    const auto hit = FirstObstacleDistance(occluder, camera_world, u, d - options.closest_reach_m, target_instance_ids);
    if (hit) {
      r.stopped_by_obstacle = true;
      r.closest_admissible_m = d - std::max(0.0, *hit - options.obstacle_clearance_m);
    }
  }

  // Cast from d down to d_adm in steps, d_adm itself last.
  std::vector<double> distances;
  for (int k = 1;; ++k) {
    const double dp = d - k * options.step_m;
    if (dp <= r.closest_admissible_m + 1e-9) break;
    distances.push_back(dp);
  }
  if (r.closest_admissible_m < d - 1e-9) distances.push_back(r.closest_admissible_m);
  for (double dp : distances) {
    ++r.num_distances;
    const bool visible = visible_fraction(dp) >= options.visible_fraction_min;
    if (!visible_now && visible) {
      r.clear_distance_m = dp;
      break;
    }
    if (visible_now && !visible) {
      r.hidden_distance_m = dp;
      break;
    }
  }
  if (visible_now) {
    r.sign = r.hidden_distance_m ? -1 : 0;
  } else {
    r.sign = r.clear_distance_m ? +1 : -1;
  }
  return r;
}

bool ApproachCurveOptions::IsValid(std::string* error) const {
  if (!(visible_fraction_min > 0.0 && visible_fraction_min <= 1.0)) {
    *error = "visible_fraction_min must be in (0, 1]";
  } else if (min_distances < 2) {
    *error = "min_distances must be at least 2";
  } else if (!(max_step_m > 0.0)) {
    *error = "max_step_m must be positive";
  } else if (!(ray_clearance_m >= 0.0)) {
    *error = "ray_clearance_m must not be negative";
  } else if (!sampling.IsValid(error)) {
    return false;
  } else {
    return true;
  }
  return false;
}

ApproachCurve CastApproachCurve(const SegmentOccluder& occluder, const Eigen::Vector3d& camera_world,
                                const Eigen::Vector3d& target_world, double target_radius_m,
                                std::span<const int32_t> target_instance_ids, double closest_admissible_m,
                                const ApproachCurveOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("approach curve options: " + error);
  if (!(closest_admissible_m >= 0.0))
    throw UsageError("approach curve: closest admissible distance must not be negative");
  ApproachCurve r;
  const double d = (target_world - camera_world).norm();
  if (!(d >= kMinCameraDistance_m)) return r;
  r.d_m = d;
  r.closest_admissible_m = std::min(d, closest_admissible_m);
  const Eigen::Vector3d u = (target_world - camera_world) / d;
  const double span = d - r.closest_admissible_m;
  int n = 1;
  if (span > 1e-9) {
    n = std::max(options.min_distances, 1 + static_cast<int>(std::ceil(span / options.max_step_m)));
  }
  r.distance_m.reserve(n);
  r.visible_fraction.reserve(n);
  for (int i = 0; i < n; ++i) {
    // Evenly spaced, with both ends exact.
    const double dp = i == 0 ? d : (i == n - 1 ? r.closest_admissible_m : d - span * i / (n - 1));
    r.distance_m.push_back(dp);
    r.visible_fraction.push_back(DiskVisibleFraction(occluder, target_world - dp * u, target_world, target_radius_m,
                                                     target_instance_ids, options.sampling, options.ray_clearance_m));
  }
  const bool visible_now = r.visible_fraction[0] >= options.visible_fraction_min;
  for (int i = 1; i < n; ++i) {
    const bool visible = r.visible_fraction[i] >= options.visible_fraction_min;
    if (!visible_now && visible && !r.clear_distance_m) r.clear_distance_m = r.distance_m[i];
    if (visible_now && !visible && !r.hidden_distance_m) r.hidden_distance_m = r.distance_m[i];
  }
  if (visible_now) {
    r.sign = r.hidden_distance_m ? -1 : 0;
  } else {
    r.sign = r.clear_distance_m ? +1 : -1;
  }
  return r;
}

}  // namespace seereach::sim
