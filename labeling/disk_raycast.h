#pragma once
// An independent check of the approach-effect criterion by ray casting.
//
// The criterion (labeling/criterion.h) decides occlusion from one formula,
// d > d*. This file decides it the slow way, without that formula: the
// target is a disk of radius r_B centred at B facing the camera, the leaf a
// disk of radius r_L centred at P parallel to it (docs/design.md §2 "What the
// criterion is exact about"), and a target point counts as hidden when the
// segment from the camera centre to it meets the leaf disk, found by
// intersecting the segment with the leaf's plane.
//
// Sampling the target. Occlusion begins at one point: the target's rim
// point nearest the leaf, in the plane through the axis and the leaf
// centre. A ray cast that misses it reports "clear" slightly past the true
// onset, however dense its other samples are, so that point is added
// explicitly (DiskTargetSamples carries unit-disk points; the extremal rim
// point depends on the leaf and is computed per scene). The other samples
// are the target centre, a ring of rim points, and a sunflower (Vogel
// spiral) pattern over the interior whose points each stand for an equal
// area, so the fraction of blocked interior points estimates the occluded
// area fraction. The same unit-disk pattern is used at every camera
// distance, so area changes between two distances are measured on the same
// points, not on two noisy estimates.
//
// DiskOverlapArea gives the occluded area in closed form (the lens of the
// target and the leaf's shadow) for reports that need area changes finer
// than the sampling; it assumes the shadow model the ray cast checks.

#include <string>
#include <vector>

#include <Eigen/Core>

namespace seereach {

// A disk target and one disk leaf parallel to it (both with normal n).
struct DiskScene {
  Eigen::Vector3d target_center_world = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal_world = Eigen::Vector3d::UnitZ();  // unit; the approach axis u
  double target_radius_m = 0.0;
  Eigen::Vector3d leaf_center_world = Eigen::Vector3d::Zero();
  double leaf_radius_m = 0.0;

  bool IsValid(std::string* error) const;
};

struct DiskRaycastOptions {
  // Sunflower points over the interior (area estimate).
  int num_interior_samples = 4096;
  // Equally spaced points on the rim (besides the extremal rim point).
  int num_rim_samples = 256;

  bool IsValid(std::string* error) const;
};

// Sample points on the unit disk, shared by every scene and distance.
class DiskTargetSamples {
 public:
  explicit DiskTargetSamples(const DiskRaycastOptions& options);

  // Interior points first (equal-area), then the centre, then the rim.
  const std::vector<Eigen::Vector2d>& points() const { return points_; }
  int num_interior() const { return num_interior_; }

 private:
  std::vector<Eigen::Vector2d> points_;
  int num_interior_ = 0;
};

struct DiskRaycastResult {
  int num_rays = 0;              // all samples, the extremal rim point included
  int num_blocked = 0;           // rays that meet the leaf disk
  int num_interior = 0;          // equal-area interior samples
  int num_interior_blocked = 0;  // of those, blocked
  bool extremal_rim_blocked = false;
  // num_interior_blocked / num_interior.
  double occluded_area_fraction = 0.0;
  bool clear() const { return num_blocked == 0; }
};

// The camera centre at distance d on the approach axis: C(d) = B - d·n.
Eigen::Vector3d CameraOnAxis(const DiskScene& scene, double d_m);

// Casts one ray from camera_center_world to every target sample (and to
// the extremal rim point). If stop_at_first_block is true the cast stops at
// the first blocked ray (for "is it occluded" questions); the counts are
// then partial. The scene must be valid and the camera on the target's
// front side.
DiskRaycastResult RaycastDiskTarget(const DiskScene& scene, const Eigen::Vector3d& camera_center_world,
                                    const DiskTargetSamples& samples, bool stop_at_first_block = false);

// Area of the intersection of two disks with radii r1, r2 whose centres are
// center_distance apart (closed form, the circular lens).
double DiskOverlapArea(double r1_m, double r2_m, double center_distance_m);

// Occluded fraction of the target's area for a camera on the axis at d, in
// closed form: the leaf's shadow on the target plane is the leaf scaled by
// d / (d - L) about the axis point. 0 for a leaf not strictly between camera
// and target.
double ShadowOverlapFraction(const DiskScene& scene, double d_m);

}  // namespace seereach
