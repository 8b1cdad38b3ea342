#pragma once
// Tracks and robust multi-view triangulation.
//
// A track is every detection of one physical keypoint: (category, instance,
// keypoint name) -> (view id, pixel, sigma_px) per view. Identity-based
// tracks come from annotation instance ids (BuildTracksFromIdentity);
// association without identity produces the same Track structure, so the
// rest of the pipeline does not care where a track came from.
//
// Triangulation follows COLMAP's EstimateTriangulation: RANSAC over view
// pairs with an angular error threshold for creation (2 degrees), cheirality
// and a minimum triangulation angle (1.5 degrees), then completion with the
// views whose reprojection error is below 4 px. The minimal solver and the
// final refit are the multi-view linear (DLT) solution on undistorted,
// normalised coordinates, conditioned by centring and scaling the camera
// centres so that far-away (absurd) poses do not ruin the conditioning.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/error.h"
#include "core/session.h"

namespace seereach {

struct TrackObservation {
  int64_t view_id = 0;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  double sigma_px = 1.0;
  int64_t annotation_id = 0;  // 0 when the detection has no annotation
  bool occluded = false;      // COCO v = 1: the annotator's estimate of a hidden point
};

struct TrackKey {
  ObjectCategory category = ObjectCategory::kBunch;
  int64_t instance_id = 0;
  std::string keypoint;  // e.g. "cut_point", "tip"

  std::string ToString() const;  // "bunch 3 cut_point"
  auto operator<=>(const TrackKey&) const = default;
};

struct Track {
  TrackKey key;
  std::vector<TrackObservation> observations;  // sorted by view id
};

// Tracks from annotation instance ids: one per (category, instance,
// point keypoint), visible (visibility 2) detections only, sorted by key.
// A second detection of the same track in the same view is dropped and
// reported in `warnings` (may be null). Annotations without an instance id
// are skipped and counted in `num_without_identity` (may be null).
std::vector<Track> BuildTracksFromIdentity(const Session& session, double sigma_px, double occluded_sigma_scale,
                                           std::vector<Issue>* warnings, int* num_without_identity);

struct TriangulationOptions {
  // RANSAC creation threshold on the angle between an observation's ray
  // and the direction to the point (COLMAP: create_max_angle_error = 2).
  double create_max_angle_error_deg = 2.0;
  // Completion threshold on the reprojection error (COLMAP: 4 px).
  double complete_max_reproj_error_px = 4.0;
  // For an observation that carries its pose covariance and pixel sigma,
  // the completion threshold is widened to this many standard deviations
  // of its predicted error (pixel noise plus the pose covariance projected
  // at the current point), never below complete_max_reproj_error_px:
  // 2 mm / 0.2 degree of pose noise alone moves a projection by ~2 px, so a
  // fixed 4 px drops correct detections. 0 keeps the fixed threshold.
  double complete_max_reproj_error_sigma = 3.0;
  // Minimum angle at the point between the rays of some inlier pair
  // (COLMAP: min_tri_angle = 1.5).
  double min_tri_angle_deg = 1.5;
  int min_num_inliers = 2;
  // A track whose inliers are fewer than this fraction of its observations
  // is rejected: it is more likely a wrong association than a point.
  double min_inlier_ratio = 0.5;
  // All view pairs are tried when there are at most this many; otherwise
  // this many random pairs (seeded, per track).
  int max_ransac_trials = 400;

  bool IsValid(std::string* error) const;
};

struct TriangulationObservation {
  const Camera* camera = nullptr;
  Pose world_from_cam;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  // Optional: the pose's 6x6 covariance (session convention) and the
  // keypoint's noise, for the per-observation completion threshold.
  std::optional<Matrix6d> pose_covariance;
  double sigma_px = 0;
};

enum class TriangulationStatus {
  kSuccess,
  kTooFewViews,    // fewer than two usable observations
  kSmallAngle,     // no pair (or inlier set) reaches min_tri_angle_deg
  kBehindCameras,  // every candidate point fails cheirality
  kTooFewInliers,  // consensus too small (outliers, wrong association)
};
// Stable identifiers used in rejects.json: "too_few_views", ...
std::string TriangulationStatusName(TriangulationStatus status);

struct TriangulationResult {
  TriangulationStatus status = TriangulationStatus::kTooFewViews;
  std::string message;  // why, in words, when status != kSuccess
  Eigen::Vector3d point_world = Eigen::Vector3d::Zero();
  std::vector<int> inliers;  // indices into the observations, ascending
  // Reprojection error per observation; negative where the point does not
  // project (behind the camera, or the pixel does not undistort).
  std::vector<double> residuals_px;
  // Completion threshold used per observation at the final point.
  std::vector<double> thresholds_px;
  double triangulation_angle_deg = 0.0;  // max over inlier pairs
  int num_trials = 0;

  bool ok() const { return status == TriangulationStatus::kSuccess; }
};

// Linear triangulation from two or more views (normalised coordinates
// x = X/Z, y = Y/Z per view). Returns nullopt when the solution is at
// infinity or not finite.
std::optional<Eigen::Vector3d> TriangulateDlt(const std::vector<Pose>& cam_from_world,
                                              const std::vector<Eigen::Vector2d>& normalized);

// Angle (radians) at `point` between the rays from the two centres.
double TriangulationAngle(const Eigen::Vector3d& centre1, const Eigen::Vector3d& centre2, const Eigen::Vector3d& point);

TriangulationResult TriangulateRobust(const std::vector<TriangulationObservation>& observations,
                                      const TriangulationOptions& options, uint64_t seed);

}  // namespace seereach
