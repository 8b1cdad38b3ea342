#pragma once
// Leaf and bunch geometry from depth, and an occupancy map of the session.
//
// A second, independent estimate of the geometry the keypoint pipeline
// triangulates (objects.h), from the session's depth images and instance
// masks:
//
//  1. Every view's depth is back-projected pixel by pixel (z-depth along
//     the undistorted pixel ray) into the world frame through the view's
//     world_from_cam pose. Pixels of an instance are kept only where the
//     whole (2e+1)^2 neighbourhood carries the same instance id (the mask
//     eroded by e pixels, per category), which drops the mixed pixels at
//     object edges.
//     Each (instance, view) cloud is voxel-downsampled on its own
//     (point_filters.h), so every point remembers the view it came from;
//     the views are then concatenated per instance.
//  2. Statistical outlier removal (point_filters.h; PCL's rule, an exact
//     grid k-nearest search) cleans each instance's cloud.
//  3. Leaves: a RANSAC plane (PCL SACMODEL_PLANE, refined on its inliers);
//     the inliers are projected into the plane and the disk is the
//     circumscribed circle of their outline (LeafCentreMethod); the normal
//     points towards the cameras that saw the leaf.
//  4. Bunches (BunchMethod): the circle of the silhouette across the
//     viewing direction, with the centre one radius behind the visible
//     surface, or a RANSAC sphere (PCL SACMODEL_SPHERE) through the berries.
//  5. Covariances (see docs/depth_fusion.md): the sum of
//       - the pose uncertainty, propagated: a view's pose error moves its
//         points rigidly, so the estimate moves by J_v dpose_v with
//         J_v = [-[x - C_v]_x, I] weighted by the view's share of points
//         (poses of different views independent);
//       - the view-to-view spread: the delete-one-view jackknife of the
//         whole fit, which sees occlusion (each view shows a different part
//         of the outline) and misregistration (a leaf's refits from per-view
//         sums and outlines, leaf_disk.h);
//       - the fit's own noise (Gauss-Newton covariance of the plane from
//         the residuals) and, for the disk centre and radius, an outline
//         model term, `outline_sigma_fraction` x radius, in the plane: the
//         lobed leaf covers only part of its circumscribed disk, so the
//         circle through its outline is off by a fraction of the radius
//         that no residual reveals (calibrated in docs/depth_fusion.md).
//  6. All views go into one OctoMap OcTree, each as a scan from its camera
//     centre (free space carved along every ray; the background's rays only
//     through the corridor in front of what the view looked at),
//     serialised in OctoMap's binary format (.bt) for later visibility
//     queries (OccupancyMap).
//
// Instances are classified by the annotations' category for their
// instance_id (COCO "bunch" / "leaf"); instances without a categorised
// annotation only go into the occupancy map.
//
// Determinism: views are processed in parallel into their own slots, every
// instance is fitted on its own (PCL's RANSAC uses a fixed seed), and the
// results are assembled in id order, so the output is identical for any
// thread count.

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/session.h"
#include "reconstruction/leaf_outline.h"

namespace seereach {

using Matrix7d = Eigen::Matrix<double, 7, 7>;

enum class LeafCentreMethod {
  // Centre and radius of the smallest circle enclosing the projected
  // inliers (strays are the outlier removal's and the plane test's job).
  kCircumscribedCircle,
  // Centroid of the projected inliers; radius = `radius_quantile` of their
  // distances from it.
  kCentroid,
};
const char* LeafCentreMethodName(LeafCentreMethod method);

enum class BunchMethod {
  // Silhouette circle across the mean viewing direction (centre, radius),
  // the centre one radius behind the visible surface on its axis.
  kSilhouette,
  // RANSAC sphere (PCL SACMODEL_SPHERE) through the visible berries,
  // refined on its inliers.
  kSphere,
};
const char* BunchMethodName(BunchMethod method);

struct DepthFusionOptions {
  // Mask erosion per category. Mixed edge pixels of a leaf fail the
  // plane inlier test anyway, and erosion cuts the pointed lobe tips that
  // define its circumscribed disk (measured: 1 px erosion doubles the
  // radius error), so leaves keep their mask; bunches drop one pixel.
  int leaf_mask_erosion_px = 0;
  int bunch_mask_erosion_px = 1;
  double min_depth_m = 0.05;
  double max_depth_m = 3.0;
  // Voxel grid of every (instance, view) cloud.
  double voxel_size_m = 0.002;
  // Statistical outlier removal on one point per voxel of this edge (all
  // views together): neighbours, and the cut in standard deviations of the
  // mean neighbour distance. A point stays when its voxel does.
  double outlier_voxel_size_m = 0.002;
  int outlier_mean_k = 16;
  double outlier_stddev_mult = 2.5;
  // Fewer cleaned points than this: the instance is not fitted.
  int min_points = 60;

  double plane_distance_threshold_m = 0.004;
  int plane_max_iterations = 300;
  // RANSAC (planes and spheres) searches the model on every k-th point, at
  // most this many; the inliers are then taken among all points and the
  // model refined on them. The delete-one-view jackknife refits the
  // inliers without RANSAC.
  int ransac_max_points = 3000;
  LeafCentreMethod leaf_centre_method = LeafCentreMethod::kCircumscribedCircle;
  double radius_quantile = 0.99;
  // One-sigma outline model error of the disk centre (per in-plane axis)
  // and radius, as a fraction of the radius; see the file comment.
  double outline_sigma_fraction = 0.045;
  // Rays of the measured leaf outline (leaf_outline.h); 0: none.
  int leaf_outline_rays = kDefaultLeafOutlineRays;

  BunchMethod bunch_method = BunchMethod::kSphere;
  double sphere_distance_threshold_m = 0.012;
  int sphere_max_iterations = 500;
  // One-sigma model error of the bunch centre (per axis) and radius, as a
  // fraction of the fitted radius: the visible envelope of loosely packed
  // berries is not the bounding sphere the bunch is defined by (calibrated
  // in docs/depth_fusion.md).
  double bunch_model_sigma_fraction = 0.25;
  double sphere_min_radius_m = 0.02;
  double sphere_max_radius_m = 0.15;

  // Occupancy map.
  bool build_octomap = true;
  // Cost grows with the free volume each view carves, as 1 / resolution^3:
  // 2 cm is 4x faster than 1 cm on the simulator's sessions
  // (docs/depth_fusion.md).
  double octomap_resolution_m = 0.02;
  double octomap_max_range_m = 2.0;  // rays longer than this are cut
  // Every n-th pixel in x and y of the background; pixels of leaves and
  // bunches all go in (the endpoints are merged per voxel anyway), so thin
  // leaves are not carved away by the rays that pass them.
  int octomap_pixel_stride = 4;
  // Background rays (pixels of no leaf or bunch) carve free space only up to
  // the farthest leaf or bunch point of their view plus this margin: the
  // corridor between the camera and what it looked at, which is where
  // visibility is asked. Free space farther back stays unknown; it was half
  // of the map's cost (docs/depth_fusion.md). Infinity: the whole range, as
  // a plain scan.
  double octomap_corridor_margin_m = 0.1;

  int num_threads = 1;

  bool IsValid(std::string* error) const;
};

// Why a view contributed nothing.
struct DepthViewReject {
  int64_t view_id = 0;
  std::string reason;
};

struct DepthLeaf {
  int64_t instance_id = 0;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // unit, towards the cameras
  double radius_m = 0;
  // Over (centre, normal, radius), as objects.h's LeafDisk.
  Matrix7d covariance = Matrix7d::Zero();
  int num_points = 0;   // cleaned points
  int num_inliers = 0;  // plane inliers
  double plane_rms_m = 0;
  // The plane inliers' outline about `centre` (when leaf_outline_rays > 0).
  std::optional<LeafOutline> outline;
  std::vector<int64_t> view_ids;  // views that contributed points
  // "fewer_than_3_views" (no jackknife term in the covariance),
  // "cut_by_image_border" (every view saw it touching the image border).
  std::vector<std::string> flags;
};

struct DepthBunch {
  int64_t instance_id = 0;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Matrix3d centre_covariance = Eigen::Matrix3d::Zero();
  double radius_m = 0;
  double radius_variance_m2 = 0;
  int num_points = 0;
  int num_inliers = 0;
  double sphere_rms_m = 0;
  std::vector<int64_t> view_ids;
  // As DepthLeaf's, plus "sphere_fit_covariance_singular".
  std::vector<std::string> flags;
};

// An instance that had depth but could not be fitted.
struct DepthObjectReject {
  int64_t instance_id = 0;
  ObjectCategory category = ObjectCategory::kBunch;
  std::string reason;
};

enum class DepthFusionStatus {
  kOk,
  kNoDepth,  // no view has a usable depth image: nothing was estimated
};
const char* DepthFusionStatusName(DepthFusionStatus status);

struct DepthFusionSummary {
  DepthFusionStatus status = DepthFusionStatus::kOk;
  int num_views = 0;
  int num_views_used = 0;
  int64_t num_points_back_projected = 0;
  int64_t num_points_after_voxel = 0;
  int64_t num_points_removed_as_outliers = 0;
  int num_leaves = 0;
  int num_bunches = 0;
  int num_octomap_scans = 0;
  int64_t num_octomap_occupied_leaves = 0;
  double back_projection_time_s = 0, fitting_time_s = 0, octomap_time_s = 0, total_time_s = 0;

  std::string ToText() const;
};

struct DepthFusionResult {
  DepthFusionSummary summary;
  std::vector<DepthLeaf> leaves;    // by instance id
  std::vector<DepthBunch> bunches;  // by instance id
  std::vector<DepthViewReject> view_rejects;
  std::vector<DepthObjectReject> object_rejects;
  // The occupancy map in OctoMap's binary format (.bt); empty when not built.
  std::string octomap_binary;
};

// Reads the session's depth and instance masks (files relative to
// session.root). Unreadable or mis-sized images reject their view; a
// session without usable depth gives status kNoDepth. Throws UsageError
// for invalid options.
DepthFusionResult FuseDepth(const Session& session, const DepthFusionOptions& options);

// Writes result.octomap_binary atomically (OctoMap .bt).
void WriteOctoMap(const DepthFusionResult& result, const std::filesystem::path& path);

// A loaded occupancy map for visibility queries.
class OccupancyMap {
 public:
  enum class State { kUnknown, kFree, kOccupied };

  // Reads an OctoMap binary (.bt) file; throws InputError naming the file
  // when it cannot be read or parsed.
  static OccupancyMap Load(const std::filesystem::path& path);
  // Parses bytes in OctoMap's binary format; `name` is used in messages.
  static OccupancyMap FromBinary(const std::string& bytes, const std::string& name);

  OccupancyMap(OccupancyMap&&) noexcept;
  OccupancyMap& operator=(OccupancyMap&&) noexcept;
  ~OccupancyMap();

  State Query(const Eigen::Vector3d& point_world) const;
  double resolution_m() const;
  int64_t NumOccupiedLeaves() const;
  int64_t NumLeaves() const;

 private:
  struct Impl;
  explicit OccupancyMap(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Two independent Gaussian estimates of the same quantity, combined by
// inverse-covariance weighting: S = (S_a^-1 + S_b^-1)^-1,
// x = S (S_a^-1 a + S_b^-1 b). Returns nullopt when a covariance is not
// positive definite.
struct GaussianEstimate3 {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();
};
std::optional<GaussianEstimate3> CombineEstimates(const GaussianEstimate3& a, const GaussianEstimate3& b);

struct GaussianEstimate1 {
  double mean = 0;
  double variance = 1;
};
std::optional<GaussianEstimate1> CombineEstimates(const GaussianEstimate1& a, const GaussianEstimate1& b);

}  // namespace seereach
