#pragma once
// `seereach triangulate SESSION --out RECON_DIR`, as a library call.
//
// 1. Tracks from instance identity (triangulation.h).
// 2. Robust triangulation of every track, in parallel; a track that fails
//    goes to the rejects with its reason, the rest goes on.
// 3. Bundle adjustment (bundle_adjustment.h) per connected component: points
//    are coupled only through free (uncertain) poses, so with fixed poses
//    every point is its own small problem and with free poses the
//    components are the groups of bunches that share views.
// 4. Marginal covariances per component (covariance.h), poses free.
// 5. Object geometry (objects.h): bunches, leaf disks, occlusion candidates.
//
// Deterministic for any thread count: items are computed independently,
// each track's RANSAC has its own seeded stream, results are stored by
// index, and Ceres runs single-threaded within a component.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include "core/session.h"
#include "reconstruction/association.h"
#include "reconstruction/bundle_adjustment.h"
#include "reconstruction/covariance.h"
#include "reconstruction/depth_fusion.h"
#include "reconstruction/reconstruction_io.h"
#include "reconstruction/triangulation.h"

namespace seereach {

struct TriangulateOptions {
  std::filesystem::path session_dir;
  std::filesystem::path output_dir;
  // Keypoint detection noise, pixels. Sessions do not state it; with
  // sigma_px_auto it is only the first pass's weight.
  double sigma_px = 1.0;
  // COCO v = 1 keypoints (labelled but occluded: the annotator's estimate)
  // are used with sigma_px times this; 0 ignores them.
  double occluded_sigma_scale = 3.0;
  // Estimate the noise from the adjustment's own residuals, per category
  // (bunch, leaf, occluded), and adjust again with it until the estimate
  // reproduces the sigma used (at most kMaxPixelNoisePasses adjustments).
  // The covariances then follow the estimated noise. docs/reconstruction.md.
  bool sigma_px_auto = true;
  // Per-category noise overriding sigma_px (and sigma_px ×
  // occluded_sigma_scale for occluded keypoints) where set.
  std::optional<double> bunch_sigma_px, leaf_sigma_px, occluded_sigma_px;
  // With depth maps and instance masks in the session: fit leaves and
  // bunches in the depth (PCL), fuse them with the keypoint estimates, and
  // write RECON_DIR/octomap.bt.
  bool fuse_depth = true;
  DepthFusionOptions depth_fusion;
  uint64_t seed = 0;
  int num_threads = 1;
  bool show_progress = true;
  TriangulationOptions triangulation;
  BundleAdjustmentOptions bundle_adjustment;
  CovarianceOptions covariance;
  // For sessions without instance ids (their sigma_px and num_threads are
  // this struct's).
  AssociationOptions association;
  // After the adjustment, a track whose RMS whitened residual exceeds this
  // is flagged "high_residual" (kept: the flag is for audits).
  double high_residual_sigma = 3.0;

  bool IsValid(std::string* error) const;
};

// A category's estimate is trusted from this many redundant residuals
// (tracks with at least 3 inlier views): the median of chi-square(2)
// draws then has a relative standard error of about 5 % in sigma.
inline constexpr int kMinPixelNoiseObservations = 100;
inline constexpr int kMaxPixelNoisePasses = 3;
// Estimates are clamped to at least this (noise-free input would give 0,
// and a zero sigma cannot weight a residual).
inline constexpr double kMinPixelNoise_px = 0.01;

struct TriangulateSummary {
  int num_views = 0;
  int num_tracks = 0;
  int num_triangulated = 0;
  int num_rejected_tracks = 0;
  int num_observations = 0;
  int num_outlier_observations = 0;
  int num_bunches = 0;
  int num_leaves = 0;
  int num_rejected_objects = 0;
  int num_without_identity = 0;  // annotations skipped for lack of an instance id
  PixelNoise pixel_noise;
  bool associated = false;  // identity came from association (no ids in the input)
  int num_association_tracks = 0;
  int depth_leaves_fused = 0;  // objects whose depth estimate was fused in
  int depth_bunches_fused = 0;
  double depth_time_s = 0;
  std::filesystem::path octomap_file;  // empty when no depth
  BundleAdjustmentSummary bundle_adjustment;
  // The adjustment of every pixel-noise pass, in order (one without
  // sigma_px_auto); the last is `bundle_adjustment`.
  std::vector<BundleAdjustmentSummary> noise_passes;
  std::string covariance_method;
  double triangulation_time_s = 0;
  double adjustment_time_s = 0;  // BA and covariance (wall clock)
  // Summed over the components (which run in parallel): not wall clock.
  double covariance_time_s = 0;
  double objects_time_s = 0;
  double total_time_s = 0;
  std::filesystem::path reconstruction_file;
  std::filesystem::path rejects_file;

  bool any_rejected() const { return num_rejected_tracks > 0 || num_rejected_objects > 0; }
  std::string ToText() const;
};

// Works on a session in memory (tests, other stages); writes nothing.
// `options.session_dir` and `output_dir` are not used. Throws InputError
// when the session has no usable identity-annotated keypoints.
Reconstruction ReconstructSession(const Session& session, const TriangulateOptions& options,
                                  TriangulateSummary* summary);

// Loads the session, reconstructs, writes RECON_DIR/reconstruction.json and
// rejects.json. Throws UsageError for invalid options, InputError for bad
// input.
TriangulateSummary RunTriangulate(const TriangulateOptions& options);

}  // namespace seereach
