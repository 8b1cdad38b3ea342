#pragma once
// The reconstruction a `seereach triangulate` run produces, and its files:
//
//   RECON_DIR/reconstruction.json   bunches, leaves, tracks, refined poses,
//                                   BA and covariance summary
//                                   (schemas/reconstruction.schema.json)
//   RECON_DIR/rejects.json          every rejected track and object with
//                                   its reason (schemas/reconstruction_rejects.schema.json)
//
// Covariances are written as row-major nested arrays in metres (and
// radians for rotations); a covariance that could not be computed is null
// and the item carries a flag saying why. Nothing non-finite is ever
// written: WriteReconstruction checks and refuses.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/json.h"
#include "core/session.h"
#include "reconstruction/bundle_adjustment.h"
#include "reconstruction/objects.h"
#include "reconstruction/triangulation.h"

namespace seereach {

inline constexpr const char* kReconstructionFileName = "reconstruction.json";
// The fused occupancy map (OctoMap binary), written when the session has depth.
inline constexpr const char* kOctoMapFileName = "octomap.bt";
inline constexpr const char* kRejectsFileName = "rejects.json";
inline constexpr int kReconstructionFormatVersion = 1;

struct TrackRecord {
  TrackKey key;
  Eigen::Vector3d point_world = Eigen::Vector3d::Zero();
  std::optional<Eigen::Matrix3d> covariance;
  std::vector<int64_t> view_ids;          // the inliers, used in the adjustment
  std::vector<double> residuals_px;       // after adjustment, per inlier view
  std::vector<int64_t> outlier_view_ids;  // detections the robust triangulation dropped
  double triangulation_angle_deg = 0;
  double rms_residual_px = 0;
  std::vector<std::string> flags;
};

struct TrackReject {
  TrackKey key;
  std::string reason;  // TriangulationStatusName(), e.g. "too_few_inliers"
  std::string message;
  std::vector<int64_t> view_ids;
};

struct ObjectReject {
  ObjectCategory category = ObjectCategory::kBunch;
  int64_t instance_id = 0;
  std::string reason;  // e.g. "missing_keypoint"
  std::string message;
};

struct PoseRecord {
  int64_t view_id = 0;
  Pose world_from_cam;
  bool refined = false;                // free in the adjustment
  std::optional<Matrix6d> covariance;  // session convention (core/session.h)
};

// The keypoint noise of one category of observations ("bunch" and "leaf":
// visible keypoints, COCO v = 2; "occluded": v = 1 of either), and its
// a-posteriori estimate from the adjustment's residuals (triangulate.h,
// docs/reconstruction.md "Pixel noise").
struct PixelNoiseCategory {
  std::string category;
  double sigma_px = 1.0;              // used to weight the residuals and scale the covariances
  std::optional<double> estimate_px;  // from the residuals; nullopt without redundant observations
  int num_observations = 0;           // residuals of tracks with >= 3 inlier views (the redundant ones)
  bool reliable = false;              // enough of them for the estimate to be trusted
  std::string source = "given";       // of sigma_px: "given", "estimate", "pooled" (all categories), "nominal"
};

struct PixelNoise {
  std::string method = "given";                // "given" (--sigma-px N) or "auto"
  int num_passes = 1;                          // adjustments run (auto: until the estimate reproduces the sigma used)
  std::vector<PixelNoiseCategory> categories;  // bunch, leaf, occluded (when used)
  const PixelNoiseCategory* Find(const std::string& category) const;
};

struct Reconstruction {
  std::string session_id;
  // The bunch keypoints' noise used (every category's is in pixel_noise).
  double sigma_px = 1.0;
  PixelNoise pixel_noise;
  BundleAdjustmentSummary bundle_adjustment;
  std::string covariance_method;
  bool covariance_rank_deficient = false;
  std::vector<BunchGeometry> bunches;
  std::vector<LeafDisk> leaves;
  std::vector<TrackRecord> tracks;
  std::vector<PoseRecord> poses;
  std::vector<TrackReject> track_rejects;
  std::vector<ObjectReject> object_rejects;

  const TrackRecord* FindTrack(const TrackKey& key) const;
  const BunchGeometry* FindBunch(int64_t instance_id) const;
  const LeafDisk* FindLeaf(int64_t instance_id) const;
};

Json ReconstructionToJson(const Reconstruction& reconstruction);
Json RejectsToJson(const Reconstruction& reconstruction);
// From documents that passed their schemas; `file` is used in messages.
// Also checks their meaning (CheckReconstruction) and throws InputError
// with every problem found.
Reconstruction ReconstructionFromJson(const Json& reconstruction, const Json& rejects, const std::string& file);

// A variance above this (a standard deviation over 1 km, or 1000 rad) is
// not a measurement of a vineyard: a reader that sampled from it would
// produce nonsense without a word.
inline constexpr double kMaxReconstructionVariance = 1e6;

// The meaning of a parsed reconstruction, beyond its schema: every
// covariance symmetric, positive semi-definite, with a non-negative
// diagonal and no variance above kMaxReconstructionVariance; each leaf ×
// bunch cross-covariance within the Cauchy–Schwarz bound of the two
// marginals; unit leaf normals and quaternions; one residual per inlier
// view; unique instance ids; may_occlude naming reconstructed bunches.
// Issues name `file`, the item ("bunch 3") and the JSON pointer.
std::vector<Issue> CheckReconstruction(const Reconstruction& reconstruction, const std::string& file);

// The same checks on one covariance: "" when it is fine, else what is wrong.
std::string CheckCovarianceMatrix(const Eigen::MatrixXd& covariance);

// Writes both files into `dir` (created if missing), each atomically.
void WriteReconstruction(const Reconstruction& reconstruction, const std::filesystem::path& dir);
// Reads and schema-validates both files; throws InputError.
Reconstruction ReadReconstruction(const std::filesystem::path& dir);

}  // namespace seereach
