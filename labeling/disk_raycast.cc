#include "labeling/disk_raycast.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <Eigen/Geometry>

#include "core/error.h"

namespace seereach {
namespace {

// Two unit vectors spanning the plane normal to n (n unit).
void PlaneBasis(const Eigen::Vector3d& n, Eigen::Vector3d* e1, Eigen::Vector3d* e2) {
  // Cross with the world axis least aligned with n, so the result is never
  // close to zero.
  Eigen::Index min_axis = 0;
  n.cwiseAbs().minCoeff(&min_axis);
  *e1 = n.cross(Eigen::Vector3d::Unit(min_axis)).normalized();
  *e2 = n.cross(*e1);
}

// Does the segment from the camera centre c to the target point t meet the
// closed leaf disk? The leaf plane must lie strictly between the two
// (0 < s < 1 along the segment): a leaf in the target plane or through the
// camera centre is not in front of the target.
bool SegmentHitsLeaf(const Eigen::Vector3d& c, const Eigen::Vector3d& t, const Eigen::Vector3d& leaf_center,
                     const Eigen::Vector3d& n, double leaf_radius_sq) {
  const Eigen::Vector3d ray = t - c;
  const double along = ray.dot(n);
  if (!(along > 0.0)) return false;
  const double s = (leaf_center - c).dot(n) / along;
  if (!(s > 0.0 && s < 1.0)) return false;
  const Eigen::Vector3d hit = c + s * ray;
  return (hit - leaf_center).squaredNorm() <= leaf_radius_sq;
}

}  // namespace

bool DiskScene::IsValid(std::string* error) const {
  if (!target_center_world.allFinite() || !leaf_center_world.allFinite() || !normal_world.allFinite()) {
    *error = "scene coordinates must be finite";
    return false;
  }
  if (std::abs(normal_world.norm() - 1.0) > 1e-9) {
    *error = "normal_world must be a unit vector";
    return false;
  }
  if (!(target_radius_m >= 0.0) || !(leaf_radius_m >= 0.0) || !std::isfinite(target_radius_m) ||
      !std::isfinite(leaf_radius_m)) {
    *error = "radii must be finite and >= 0";
    return false;
  }
  return true;
}

bool DiskRaycastOptions::IsValid(std::string* error) const {
  if (num_interior_samples < 1) {
    *error = "num_interior_samples must be >= 1";
    return false;
  }
  if (num_rim_samples < 1) {
    *error = "num_rim_samples must be >= 1";
    return false;
  }
  return true;
}

DiskTargetSamples::DiskTargetSamples(const DiskRaycastOptions& options) {
  std::string error;
  SEEREACH_CHECK(options.IsValid(&error), error);
  num_interior_ = options.num_interior_samples;
  points_.reserve(static_cast<size_t>(num_interior_) + 1 + options.num_rim_samples);
  // Vogel's sunflower: point i at radius sqrt((i + 1/2) / N) sits in the
  // middle of an annulus of area π/N, and the golden-angle turn spreads the
  // points evenly in angle, so each point stands for an equal area.
  const double golden_angle = std::numbers::pi * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < num_interior_; ++i) {
    const double radius = std::sqrt((i + 0.5) / num_interior_);
    const double angle = golden_angle * i;
    points_.emplace_back(radius * std::cos(angle), radius * std::sin(angle));
  }
  points_.emplace_back(0.0, 0.0);
  for (int j = 0; j < options.num_rim_samples; ++j) {
    const double angle = 2.0 * std::numbers::pi * j / options.num_rim_samples;
    points_.emplace_back(std::cos(angle), std::sin(angle));
  }
}

Eigen::Vector3d CameraOnAxis(const DiskScene& scene, double d_m) {
  return scene.target_center_world - d_m * scene.normal_world;
}

DiskRaycastResult RaycastDiskTarget(const DiskScene& scene, const Eigen::Vector3d& camera_center_world,
                                    const DiskTargetSamples& samples, bool stop_at_first_block) {
  const Eigen::Vector3d& n = scene.normal_world;
  const Eigen::Vector3d& b = scene.target_center_world;
  const double leaf_radius_sq = scene.leaf_radius_m * scene.leaf_radius_m;
  Eigen::Vector3d e1, e2;
  PlaneBasis(n, &e1, &e2);

  DiskRaycastResult result;
  result.num_interior = samples.num_interior();

  // The rim point nearest the leaf: in the direction of the leaf centre's
  // lateral offset. A leaf on the axis has every rim point equally near.
  const Eigen::Vector3d target_to_leaf = scene.leaf_center_world - b;
  const Eigen::Vector3d lateral = target_to_leaf - target_to_leaf.dot(n) * n;
  const double lateral_norm = lateral.norm();
  const Eigen::Vector3d extremal_direction = lateral_norm > 0.0 ? Eigen::Vector3d(lateral / lateral_norm) : e1;
  const Eigen::Vector3d extremal_point = b + scene.target_radius_m * extremal_direction;
  ++result.num_rays;
  result.extremal_rim_blocked =
      SegmentHitsLeaf(camera_center_world, extremal_point, scene.leaf_center_world, n, leaf_radius_sq);
  if (result.extremal_rim_blocked) {
    ++result.num_blocked;
    if (stop_at_first_block) return result;
  }

  const std::vector<Eigen::Vector2d>& points = samples.points();
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3d target_point = b + scene.target_radius_m * (points[i].x() * e1 + points[i].y() * e2);
    ++result.num_rays;
    if (!SegmentHitsLeaf(camera_center_world, target_point, scene.leaf_center_world, n, leaf_radius_sq)) {
      continue;
    }
    ++result.num_blocked;
    if (static_cast<int>(i) < samples.num_interior()) ++result.num_interior_blocked;
    if (stop_at_first_block) break;
  }
  result.occluded_area_fraction = static_cast<double>(result.num_interior_blocked) / result.num_interior;
  return result;
}

double DiskOverlapArea(double r1_m, double r2_m, double center_distance_m) {
  const double c = center_distance_m;
  if (c >= r1_m + r2_m) return 0.0;
  const double r_min = std::min(r1_m, r2_m);
  if (c <= std::abs(r1_m - r2_m)) return std::numbers::pi * r_min * r_min;
  // Lens: the two circular segments cut off by the common chord.
  const double cos1 = std::clamp((c * c + r1_m * r1_m - r2_m * r2_m) / (2.0 * c * r1_m), -1.0, 1.0);
  const double cos2 = std::clamp((c * c + r2_m * r2_m - r1_m * r1_m) / (2.0 * c * r2_m), -1.0, 1.0);
  const double kite = (-c + r1_m + r2_m) * (c + r1_m - r2_m) * (c - r1_m + r2_m) * (c + r1_m + r2_m);
  return r1_m * r1_m * std::acos(cos1) + r2_m * r2_m * std::acos(cos2) - 0.5 * std::sqrt(std::max(kite, 0.0));
}

double ShadowOverlapFraction(const DiskScene& scene, double d_m) {
  const Eigen::Vector3d target_to_leaf = scene.leaf_center_world - scene.target_center_world;
  const double leaf_depth_m = -target_to_leaf.dot(scene.normal_world);
  if (!(leaf_depth_m > 0.0 && leaf_depth_m < d_m)) return 0.0;
  const double lateral_m = (target_to_leaf + leaf_depth_m * scene.normal_world).norm();
  const double scale = d_m / (d_m - leaf_depth_m);
  const double r_b = scene.target_radius_m;
  // A point target is wholly hidden or wholly seen.
  if (r_b == 0.0) return lateral_m <= scene.leaf_radius_m ? 1.0 : 0.0;
  const double area = DiskOverlapArea(r_b, scale * scene.leaf_radius_m, scale * lateral_m);
  return area / (std::numbers::pi * r_b * r_b);
}

}  // namespace seereach
