#pragma once
// Exact visibility of a target region from a camera centre, by ray casting.
//
// The target is represented by deterministic sample points (a disk: the
// peduncle's cut zone or a bunch's silhouette disk; a sphere). The visible
// fraction is the share of points whose segment from the camera centre is
// not blocked by any object other than the target's own instances. This is
// the simulator's ground truth that the approach-effect criterion
// (docs/design.md §2) is checked against.

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "sim/renderer.h"

namespace seereach::sim {

struct DiskTarget {
  Eigen::Vector3d centre_world = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal_world = Eigen::Vector3d::UnitZ();  // need not be unit length
  double radius_m = 0.0;
};

struct DiskSampling {
  // Interior points on a golden-angle (Vogel) spiral, equal area per point.
  int num_interior_points = 48;
  // Points equally spaced on the rim, so an occluder grazing the edge of
  // the region is seen.
  int num_rim_points = 16;
  // Whether a rim point weighs in a visible fraction like an interior
  // point. Counted so, a grazing occluder weighs several times its area (a
  // chord cutting 5 % off the disk crosses 20 % of its rim); the physical
  // sign's approach curve counts the interior only and lets the rim tell
  // "touched" from "wholly visible" (sim/approach_sign.h). The harvest
  // simulator still counts them alike.
  bool rim_counts_as_area = true;

  bool IsValid(std::string* error) const;
};

// Interior points first (spiral order), then rim points (counter-clockwise
// about the normal from the first in-plane axis). The in-plane axes depend
// only on the normal, so the pattern is the same on every call.
std::vector<Eigen::Vector3d> DiskSamplePoints(const DiskTarget& disk, const DiskSampling& sampling);

// Fibonacci-lattice points on a sphere's surface, near-uniform in area.
std::vector<Eigen::Vector3d> SphereSamplePoints(const Eigen::Vector3d& centre_world, double radius_m, int num_points);

struct VisibilityOptions {
  // Segments stop this far short of each point, so a point lying on a
  // surface is not hidden by that surface.
  double clearance_m = 1e-4;

  bool IsValid(std::string* error) const;
};

struct VisibilityResult {
  int num_points = 0;
  int num_visible = 0;
  double visible_fraction = 0.0;  // num_visible / num_points (0 when there are no points)
  std::vector<uint8_t> visible;   // per point, 1 = segment unobstructed
};

// Visibility of `points_world` from `camera_centre_world`, ignoring the
// objects whose instance id is in `target_instance_ids`. Throws UsageError
// for invalid options.
VisibilityResult ComputeVisibility(const Renderer& renderer, const Eigen::Vector3d& camera_centre_world,
                                   std::span<const Eigen::Vector3d> points_world,
                                   std::span<const int32_t> target_instance_ids, const VisibilityOptions& options = {});

// Same for a disk target sampled with `sampling`.
VisibilityResult ComputeDiskVisibility(const Renderer& renderer, const Eigen::Vector3d& camera_centre_world,
                                       const DiskTarget& disk, const DiskSampling& sampling,
                                       std::span<const int32_t> target_instance_ids,
                                       const VisibilityOptions& options = {});

}  // namespace seereach::sim
