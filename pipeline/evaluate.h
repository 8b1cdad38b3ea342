#pragma once
// `seereach evaluate`: accuracy of a reconstruction against the simulator's
// ground truth (ground_truth.json): the figures of docs/reconstruction.md.

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "core/json.h"
#include "core/session.h"
#include "io/colmap_io.h"
#include "reconstruction/evaluation.h"

namespace seereach {

// The detection noise of the session's measurement model for the
// Cramér–Rao bound: the simulator's keypoint_sigma_px from the session's
// provenance, else `fallback_sigma_px` (the reconstruction's sigma_px).
double MeasurementSigmaPx(const Session& session, double fallback_sigma_px);

// Cramér–Rao bounds of the reconstruction's cut points (reconstruction/
// cramer_rao.h) at the true poses and cut points, keyed by bunch instance
// id; fills `note` with how they were computed, or why not (then the map
// is empty). The reconstruction's tracks must carry the simulator's
// instance ids (not association ids).
std::map<int64_t, Eigen::Matrix3d> CutPointCramerRaoBounds(const Session& session, const Reconstruction& reconstruction,
                                                           const ReconstructionTruth& truth, double sigma_px,
                                                           std::string* note);

// report.ToJson() plus "bunch_ids" (the instance id of each entry of
// cut_point_errors_m), so that two reports can be compared on the bunches
// both found (scripts/colmap-compare). The JSON of `seereach evaluate --json`.
Json EvaluationJson(const EvaluationReport& report);

// ---- COLMAP models (`seereach evaluate --colmap-model`, scripts/colmap-compare)

// How a COLMAP model's 3D points were tied back to annotation identities.
struct ColmapPointMapping {
  int num_points3d = 0;
  int num_points_mapped = 0;        // majority of the track is one (category, instance, keypoint)
  int num_points_duplicate = 0;     // mapped to an identity another point represents better
  int num_points_unidentified = 0;  // no observation of the track has an instance identity
  double mean_track_purity = 0;     // mapped points: share of the track agreeing with its majority
  int num_cut_points = 0;           // bunches that got a cut point

  Json ToJson() const;
};

// COLMAP splits or merges tracks by its own rules, so a 3D point is matched
// to the identity (category, instance_id, keypoint name) that most of its
// track's 2D points carry (ties: the smallest identity). When several points
// map to one identity, the one with the most agreeing observations is kept
// (then the smaller reprojection error, then the smaller POINT3D_ID). The
// result has one bunch per identified cut point, with the bunch centre when
// its centre keypoint was triangulated too; COLMAP gives no covariances, and
// no leaves are built. Throws InputError naming `points_file` when a track
// refers to an image or POINT2D_IDX the map does not have.
Reconstruction ReconstructionFromColmapPoints(const std::vector<ColmapPoint3D>& points, const ColmapKeypointMap& map,
                                              const std::string& points_file, ColmapPointMapping* mapping);

struct ColmapEvaluation {
  ColmapPointMapping mapping;
  EvaluationReport report;  // cut point figures only (no covariances, no leaves)

  // EvaluationJson(report) plus "source": "colmap" and "colmap_mapping".
  Json ToJson() const;
  std::string ToText() const;
};

// Reads MODEL_DIR/points3D.txt (or .bin) and evaluates its cut points
// against the truth. The map must be of the same session.
ColmapEvaluation EvaluateColmapModel(const std::filesystem::path& model_dir, const ColmapKeypointMap& map,
                                     const ReconstructionTruth& truth);

}  // namespace seereach
