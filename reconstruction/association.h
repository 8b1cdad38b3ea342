#pragma once
// Association of keypoint detections across views when instance identity is
// missing (`--no-identity` sessions, real annotations without track ids).
//
// Each annotation is one detection of one physical instance (a bunch or a
// leaf) in one view, with its named keypoints. Association groups each
// category's detections into tracks, one per physical instance, using only
// geometry: the poses are known (with the uncertainty their covariance
// states), so detections of one instance must agree on where each of its
// point keypoints is in 3D.
//
// Method (docs/association.md has the reasoning and measured figures):
//  1. Every keypoint is undistorted to normalised coordinates once. Each
//     keypoint observation carries a 2x2 covariance: the pixel noise plus
//     the view's pose covariance pushed through the projection (so 2 mm /
//     0.2 degree of pose noise widens the gate by the right amount at the
//     right depth).
//  2. Seeds: every pair of detections in two views whose regions (their
//     image pyramids up to max_depth_m) overlap, and whose shared
//     keypoints lie, by their median, within the epipolar gate; their
//     shared keypoints are triangulated (ray midpoint + Gauss-Newton) and a
//     seed survives when the majority of them fit both views (Mahalanobis
//     gate), lie in both views (in front, within max_depth_m, inside the
//     image), and the pair sees the point under a usable triangulation
//     angle.
//  3. Scoring: a seed is projected, with its point covariance, into every
//     other view whose region holds one of its points; the best-fitting
//     unassigned detection of that view (median Mahalanobis distance over
//     the shared keypoints) supports it when it is within the gate. A point
//     predicted outside the image (or beyond max_depth_m) counts as a
//     miss (the linearised gate means nothing there); bunch rim keypoints,
//     predicted from the centre and the track's radius, count like point
//     keypoints. Score = number of views.
//  4. Greedy best-first assignment with lazy re-scoring (scores only fall
//     as detections are taken, so a stale score is an upper bound): the
//     best seed becomes a track, is refined (multi-view triangulation of
//     each keypoint with outlier rejection, every member re-checked, every
//     view re-searched) until its membership is stable, and its detections
//     are taken. At most one detection per view per track, one track per
//     detection.
//
// Robustness: medians over a detection's keypoints (a minority of outlier
// keypoints does not break a match), per-keypoint outlier rejection in the
// refinement, and tracks that need no detection in every view (missed
// detections just leave a view out).
//
// Deterministic: no randomness; ties are broken by annotation ids; the
// parallel parts (seeds and their scores) write into slots by index, so the
// result is identical for any thread count.

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/session.h"

namespace seereach {

struct AssociationOptions {
  // Keypoint detection noise (isotropic, per axis).
  double sigma_px = 1.0;
  // Pose noise assumed for views without a pose covariance (0: exact).
  // Views with a covariance use it.
  double default_pose_sigma_rotation_deg = 0.0;
  double default_pose_sigma_translation_mm = 0.0;
  // A keypoint agrees with a 3D hypothesis when its Mahalanobis distance
  // (pixel noise + pose noise + the hypothesis' own uncertainty) is below
  // this; a detection agrees when the median over its shared keypoints
  // does. sqrt of the chi-square(2) 99.9 % quantile is 3.72.
  double max_mahalanobis = 3.7;
  // The epipolar prefilter for seed pairs, in the same sigma units, with
  // pose noise taken at `min_depth_m` (so it can only be looser than the
  // triangulation check that follows).
  double max_epipolar_sigma = 3.7;
  // Seed pairs must see their points under at least this angle: below it
  // the depth is so uncertain that the seed predicts little in other views.
  double min_seed_angle_deg = 2.0;
  // Points must be at least this far in front of every camera of a track.
  double min_depth_m = 0.05;
  // And at most this far (the depth along the camera's axis): a hypothesis
  // point beyond it counts as outside the view. This bounds the region each
  // view can see, so seeds are only formed between views whose regions
  // overlap and a hypothesis is only scored in the views whose region holds
  // it: the work grows with the session's length instead of its square.
  // 3 m is the depth range depth fusion trusts; the simulator's labelled
  // instances lie at 0.05-2.0 m (docs/association.md). Infinity searches
  // every pair of views.
  double max_depth_m = 3.0;
  // Only keypoints with at least this COCO visibility are used (1: labelled
  // but occluded, 2: visible).
  int min_visibility = 1;
  // Bunches: the rim keypoints give each detection's apparent radius over
  // the focal length; times the depth of the hypothesis' centre it is the
  // bunch radius, the same in every view. A seed pair whose radii differ by
  // more than this factor is not one bunch; supporting detections are
  // checked on their rim keypoints instead (bunch_rim_sigma_fraction). 0
  // switches all size evidence off. On the simulator's default
  // noise (1 px, 5 % outlier keypoints) 95 % of correct detections give
  // 0.93-1.03 of the true radius and 99 % 0.81-1.20 (docs/association.md).
  double max_bunch_scale_ratio = 1.5;
  // Bunches, once a hypothesis has a radius (the median over its detections
  // of rim scale x depth): each labelled rim keypoint is predicted at the
  // centre -/+ radius along the camera's y (top, bottom) and x (left, right)
  // axes and joins the point keypoints in the strict-majority test, so a
  // detection with two of its three point keypoints displaced still matches
  // on its rim. The rim gate adds this fraction of the radius along the
  // axis (the track radius' own error, a bunch a little out of round).
  // Needs max_bunch_scale_ratio > 0 (the radius).
  double bunch_rim_sigma_fraction = 0.05;
  // Tracks need detections in at least this many views.
  int min_track_views = 2;
  // Refinement rounds per accepted track (re-triangulate, re-check,
  // re-search every view) before membership must be stable.
  int max_refine_iterations = 5;
  int num_threads = 1;

  bool IsValid(std::string* error) const;
};

// Why a detection is not in any track.
enum class AssociationStatus {
  kAssigned,
  kUnsupportedCategory,  // not "bunch" or "leaf", or keypoints do not match the category
  kUnknownView,          // its view or camera is not in the session
  kNoUsableKeypoints,    // no point keypoint with enough visibility that undistorts
  kNoConsistentPartner,  // nothing in another view agrees with it (seen in one view only)
  kNotInAnyTrack,        // it had partners, but no accepted track kept it
};
// Stable identifiers: "assigned", "unsupported_category", "unknown_view",
// "no_usable_keypoints", "no_consistent_partner", "not_in_any_track".
std::string AssociationStatusName(AssociationStatus status);

struct DetectionAssignment {
  int64_t annotation_id = 0;
  int64_t view_id = 0;
  // Unset when the annotation's category is neither object (kUnsupportedCategory).
  std::optional<ObjectCategory> category;
  std::optional<int64_t> track_id;  // set iff status == kAssigned
  AssociationStatus status = AssociationStatus::kNoConsistentPartner;
};

struct AssociationTrack {
  int64_t track_id = 0;  // 1, 2, ... in category order, then smallest annotation id
  ObjectCategory category = ObjectCategory::kBunch;
  std::vector<int64_t> annotation_ids;  // one per view, sorted by view id
  std::vector<int64_t> view_ids;        // same order
  // Triangulated points of the keypoints that have at least two inlier
  // observations, by keypoint name.
  std::map<std::string, Eigen::Vector3d> points_world;
  double median_error_px = 0;  // over all inlier keypoint observations
  double max_triangulation_angle_deg = 0;
};

struct AssociationSummary {
  int num_detections = 0;
  int num_assigned = 0;
  int num_tracks = 0;
  int num_seeds = 0;         // pairs that passed the two-view checks
  int num_seeds_scored = 0;  // scorings, including lazy re-scorings
  int num_refine_rounds = 0;
  std::map<std::string, int> num_by_status;  // AssociationStatusName -> count
  double seeds_time_s = 0, scoring_time_s = 0, greedy_time_s = 0, total_time_s = 0;

  std::string ToText() const;
};

struct AssociationResult {
  std::vector<DetectionAssignment> detections;  // sorted by annotation id
  std::vector<AssociationTrack> tracks;         // sorted by track id
  AssociationSummary summary;

  const DetectionAssignment* Find(int64_t annotation_id) const;
};

// Associates every annotation of `session` (instance ids, if any, are
// ignored). Throws UsageError for invalid options. A session without
// annotations gives an empty result.
AssociationResult AssociateDetections(const Session& session, const AssociationOptions& options);

// The session's annotations with `instance_id` set to the assigned track id
// (unassigned detections get none), so that identity-based triangulation
// (BuildTracksFromIdentity) runs unchanged on an association result.
Annotations AnnotationsWithAssociatedIds(const Session& session, const AssociationResult& result);
Session SessionWithAssociatedIds(const Session& session, const AssociationResult& result);

// ---- Evaluation against known identity (simulator truth) ----

// annotation id -> true instance id, from annotations that carry identity.
std::map<int64_t, int64_t> TruthInstancesFromAnnotations(const Annotations& annotations);
// A copy of the session with every instance id removed.
Session StripInstanceIds(const Session& session);

// Pairwise metrics over detections: a predicted pair (two detections in one
// track) is correct when both belong to the same true instance; a true pair
// is two detections of the same instance (same category). Instances seen in
// a single view contribute no true pair, so recall counts instances seen in
// at least two views, as the brief asks.
struct AssociationMetrics {
  int64_t num_detections = 0;  // with a truth entry
  int64_t num_assigned = 0;
  int64_t num_multi_view_detections = 0;  // of instances detected in >= 2 views
  int64_t num_multi_view_assigned = 0;
  int64_t num_predicted_pairs = 0;
  int64_t num_true_pairs = 0;
  int64_t num_correct_pairs = 0;
  int num_tracks = 0;
  int num_pure_tracks = 0;  // every detection of one true instance
  int num_multi_view_instances = 0;
  int num_split_instances = 0;     // detections spread over more than one track
  int64_t num_without_truth = 0;   // detections the truth map does not know (ignored)
  double precision = 1.0;          // correct / predicted pairs (1 when none predicted)
  double recall = 1.0;             // correct / true pairs (1 when none exist)
  double assigned_fraction = 1.0;  // assigned / detections
  double multi_view_assigned_fraction = 1.0;

  std::string ToText() const;
};

// `category` unset: every detection; else only that object's.
AssociationMetrics EvaluateAssociation(const AssociationResult& result,
                                       const std::map<int64_t, int64_t>& truth_instance_by_annotation,
                                       std::optional<ObjectCategory> category = std::nullopt);

}  // namespace seereach
