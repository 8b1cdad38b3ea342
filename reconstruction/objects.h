#pragma once
// Object geometry from triangulated keypoints, with first-order covariances.
//
// Bunch: the cut point and the centre are triangulated keypoints; the
// radius comes from the rim keypoints, which mark the silhouette (not a 3D
// point): per view, the image half-width of the silhouette times the
// centre's depth over the focal length, averaged over views.
//
// Leaf: a disk. Centre = the centre keypoint; normal = the unit normal of
// (tip - base) x (left - right), oriented towards the cameras; radius = the
// mean distance of the four rim keypoints from the centre. The 7x7
// covariance of (centre, normal, radius) is J * Sigma * J^T with Sigma the
// joint 15x15 covariance of the five points (cross blocks included: the
// points share poses) and J the Jacobian of the fit.
//
// Occlusion (docs/design.md §2): a leaf may occlude a bunch when, from some
// view's camera centre C, the leaf lies between C and the bunch
// (0 < L < d) and its disk overlaps the bunch's cone,
// (dL - r_L) / (d - L) < r_B / d.

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/session.h"
#include "reconstruction/leaf_outline.h"

namespace seereach {

using Matrix7d = Eigen::Matrix<double, 7, 7>;

// The depth-based estimate of an object (reconstruction/depth_fusion.h),
// kept beside the fused values so an audit can compare the two.
struct DepthEstimate {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Matrix3d centre_covariance = Eigen::Matrix3d::Zero();
  std::optional<Eigen::Vector3d> normal;  // leaves only
  double radius_m = 0;
  double radius_variance_m2 = 0;
  int num_points = 0;
  std::optional<LeafOutline> outline;  // leaves only, about `centre` in the plane of `normal`
};

struct BunchGeometry {
  int64_t instance_id = 0;
  Eigen::Vector3d cut_point = Eigen::Vector3d::Zero();
  std::optional<Eigen::Matrix3d> cut_point_covariance;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  std::optional<Eigen::Matrix3d> centre_covariance;
  double radius_m = 0;
  double radius_variance_m2 = 0;
  int radius_num_views = 0;
  std::vector<std::string> flags;
  std::optional<DepthEstimate> depth;  // when depth was fused in (flag "depth_fused")
};

struct LeafOcclusion {
  int64_t bunch_instance_id = 0;
  std::vector<int64_t> view_ids;  // views from which the leaf is in the way
  // Cross-covariances E[(leaf centre - mean)(point - mean)^T] (rows: the
  // leaf centre, columns: the bunch point). The points share free poses,
  // so they are correlated; nullopt where they share none (independent)
  // or the covariance is unavailable.
  std::optional<Eigen::Matrix3d> cross_covariance_cut_point;
  std::optional<Eigen::Matrix3d> cross_covariance_centre;
};

struct LeafDisk {
  int64_t instance_id = 0;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  double radius_m = 0;
  std::optional<Matrix7d> covariance;  // over (centre, normal, radius)
  std::vector<LeafOcclusion> may_occlude;
  std::vector<std::string> flags;
  std::optional<DepthEstimate> depth;  // when depth was fused in (flag "depth_fused")
};

// The rim keypoints of one bunch in one view (top, bottom, left, right);
// `rim_valid` says which were annotated.
struct BunchRimObservation {
  const Camera* camera = nullptr;
  Pose world_from_cam;
  std::array<Eigen::Vector2d, 4> rim_px;
  std::array<bool, 4> rim_valid = {true, true, true, true};
  double sigma_px = 1.0;
};

struct RadiusEstimate {
  bool ok = false;
  double radius_m = 0;
  double variance_m2 = 0;
  int num_views = 0;
  int num_partial_views = 0;  // views that lacked a rim keypoint
};

// Combines the per-view radii. In a view, each opposite pair of rim
// keypoints gives a half-width (variance sigma^2 / 2 in pixels); a rim
// keypoint whose partner is missing gives its distance from the projected
// centre (variance 2 sigma^2: its own noise and about as much for where the
// centre projects). A view's normalised half-size is the inverse-variance
// mean of what it has, times the centre's depth; views are combined by
// inverse variance. The variance is that pixel noise plus the depth
// uncertainty of the centre (fully correlated across views), and never less
// than the weighted spread of the per-view estimates says (s^2 / n), so
// disagreeing views widen it. The value does not depend on
// `centre_covariance`, only the variance does.
RadiusEstimate EstimateBunchRadius(const Eigen::Vector3d& centre, const Eigen::Matrix3d& centre_covariance,
                                   const std::vector<BunchRimObservation>& observations);

// Leaf points in LeafKeypointNames() order: centre, tip, base, left, right.
// `joint_covariance` is 15x15 over them (nullopt: no covariance).
// `viewer` orients the normal (towards it).
LeafDisk FitLeafDisk(const std::array<Eigen::Vector3d, 5>& points,
                     const std::optional<Eigen::MatrixXd>& joint_covariance, const Eigen::Vector3d& viewer);

bool LeafOccludesFrom(const Eigen::Vector3d& camera_centre, const Eigen::Vector3d& bunch_centre, double bunch_radius_m,
                      const Eigen::Vector3d& leaf_centre, double leaf_radius_m);

}  // namespace seereach
