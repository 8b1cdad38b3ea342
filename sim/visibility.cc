#include "sim/visibility.h"

#include <cmath>
#include <numbers>

#include <fmt/format.h>
#include <Eigen/Geometry>

#include "core/error.h"

namespace seereach::sim {
namespace {

const double kGoldenAngle = std::numbers::pi * (3.0 - std::sqrt(5.0));

// Orthonormal in-plane axes for a unit normal, a fixed function of it.
void PlaneAxes(const Eigen::Vector3d& n, Eigen::Vector3d* u, Eigen::Vector3d* v) {
  // Cross with the world axis least aligned with n: well conditioned.
  const Eigen::Vector3d a = n.cwiseAbs();
  Eigen::Vector3d helper = Eigen::Vector3d::UnitX();
  if (a.y() <= a.x() && a.y() <= a.z()) helper = Eigen::Vector3d::UnitY();
  if (a.z() < a.x() && a.z() < a.y()) helper = Eigen::Vector3d::UnitZ();
  *u = n.cross(helper).normalized();
  *v = n.cross(*u);
}

}  // namespace

bool DiskSampling::IsValid(std::string* error) const {
  if (num_interior_points < 0 || num_rim_points < 0 || num_interior_points + num_rim_points == 0) {
    *error = fmt::format("need >= 0 interior and rim points and at least one in all, got {} and {}",
                         num_interior_points, num_rim_points);
    return false;
  }
  return true;
}

bool VisibilityOptions::IsValid(std::string* error) const {
  if (!(clearance_m >= 0.0 && std::isfinite(clearance_m))) {
    *error = fmt::format("clearance_m must be finite and >= 0, got {}", clearance_m);
    return false;
  }
  return true;
}

std::vector<Eigen::Vector3d> DiskSamplePoints(const DiskTarget& disk, const DiskSampling& sampling) {
  std::string error;
  if (!sampling.IsValid(&error)) throw UsageError("disk sampling: " + error);
  if (!(disk.radius_m >= 0.0) || !(disk.normal_world.norm() > 0.0)) {
    throw UsageError("disk target needs radius >= 0 and a non-zero normal");
  }
  Eigen::Vector3d u, v;
  PlaneAxes(disk.normal_world.normalized(), &u, &v);
  std::vector<Eigen::Vector3d> points;
  points.reserve(sampling.num_interior_points + sampling.num_rim_points);
  const int n = sampling.num_interior_points;
  for (int i = 0; i < n; ++i) {
    // Radius sqrt((i + 0.5) / n) gives each point the same share of area.
    const double r = disk.radius_m * std::sqrt((i + 0.5) / n);
    const double theta = i * kGoldenAngle;
    points.push_back(disk.centre_world + r * (std::cos(theta) * u + std::sin(theta) * v));
  }
  const int m = sampling.num_rim_points;
  for (int j = 0; j < m; ++j) {
    const double theta = 2.0 * std::numbers::pi * j / m;
    points.push_back(disk.centre_world + disk.radius_m * (std::cos(theta) * u + std::sin(theta) * v));
  }
  return points;
}

std::vector<Eigen::Vector3d> SphereSamplePoints(const Eigen::Vector3d& centre_world, double radius_m, int num_points) {
  if (num_points < 1 || !(radius_m >= 0.0)) {
    throw UsageError(
        fmt::format("sphere sampling needs >= 1 point and radius >= 0, got {} and {}", num_points, radius_m));
  }
  std::vector<Eigen::Vector3d> points;
  points.reserve(num_points);
  for (int i = 0; i < num_points; ++i) {
    // Equal-area bands in z, golden-angle steps in longitude.
    const double z = 1.0 - 2.0 * (i + 0.5) / num_points;
    const double rho = std::sqrt(std::max(0.0, 1.0 - z * z));
    const double theta = i * kGoldenAngle;
    points.push_back(centre_world + radius_m * Eigen::Vector3d(rho * std::cos(theta), rho * std::sin(theta), z));
  }
  return points;
}

VisibilityResult ComputeVisibility(const Renderer& renderer, const Eigen::Vector3d& camera_centre_world,
                                   std::span<const Eigen::Vector3d> points_world,
                                   std::span<const int32_t> target_instance_ids, const VisibilityOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("visibility options: " + error);
  const std::vector<uint8_t> occluded =
      renderer.SegmentsOccluded(camera_centre_world, points_world, target_instance_ids, options.clearance_m);
  VisibilityResult result;
  result.num_points = static_cast<int>(points_world.size());
  result.visible.resize(occluded.size());
  for (size_t i = 0; i < occluded.size(); ++i) {
    result.visible[i] = occluded[i] ? 0 : 1;
    result.num_visible += result.visible[i];
  }
  result.visible_fraction = result.num_points > 0 ? static_cast<double>(result.num_visible) / result.num_points : 0.0;
  return result;
}

VisibilityResult ComputeDiskVisibility(const Renderer& renderer, const Eigen::Vector3d& camera_centre_world,
                                       const DiskTarget& disk, const DiskSampling& sampling,
                                       std::span<const int32_t> target_instance_ids, const VisibilityOptions& options) {
  const std::vector<Eigen::Vector3d> points = DiskSamplePoints(disk, sampling);
  return ComputeVisibility(renderer, camera_centre_world, points, target_instance_ids, options);
}

}  // namespace seereach::sim
