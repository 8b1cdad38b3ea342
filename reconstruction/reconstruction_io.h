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
  std::string reason;   // TriangulationStatusName(), e.g. "too_few_inliers"
  std::string message;
  std::vector<int64_t> view_ids;
};

struct ObjectReject {
  std::string category;  // "bunch" or "leaf"
  int64_t instance_id = 0;
  std::string reason;    // e.g. "missing_keypoint"
  std::string message;
};

struct PoseRecord {
  int64_t view_id = 0;
  Pose world_from_cam;
  bool refined = false;                // free in the adjustment
  std::optional<Matrix6d> covariance;  // session convention (core/session.h)
};

struct Reconstruction {
  std::string session_id;
  double sigma_px = 1.0;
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
Reconstruction ReconstructionFromJson(const Json& reconstruction, const Json& rejects, const std::string& file);

// Writes both files into `dir` (created if missing), each atomically.
void WriteReconstruction(const Reconstruction& reconstruction, const std::filesystem::path& dir);
// Reads and schema-validates both files; throws InputError.
Reconstruction ReadReconstruction(const std::filesystem::path& dir);

}  // namespace seereach
