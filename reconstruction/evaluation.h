#pragma once
// Accuracy of a reconstruction against known geometry (simulator or
// synthetic truth), given as plain structs so that nothing here depends on
// sim/. Reports the figures of docs/reconstruction.md: cut point errors (median, 95th
// percentile, RMSE), covariance honesty (NEES and the fraction of true
// points inside their 95 % ellipsoid), leaf centre, normal and radius errors.

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/json.h"
#include "reconstruction/reconstruction_io.h"

namespace seereach {

struct TruthBunch {
  int64_t instance_id = 0;
  Eigen::Vector3d cut_point = Eigen::Vector3d::Zero();
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double radius_m = 0;
};

struct TruthLeaf {
  int64_t instance_id = 0;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  double radius_m = 0;
};

struct ReconstructionTruth {
  std::vector<TruthBunch> bunches;
  std::vector<TruthLeaf> leaves;
  std::map<int64_t, Pose> world_from_cam;  // true pose per view id (may be empty)
};

// chi-square(3) 95 % quantile: a true point is inside its 95 % ellipsoid
// when its NEES is below this.
inline constexpr double kChiSquare3Quantile95 = 7.814727903251178;

struct EvaluationReport {
  int num_bunches_truth = 0;
  int num_bunches_found = 0;
  int num_leaves_truth = 0;
  int num_leaves_found = 0;
  std::vector<int64_t> bunch_ids;          // in the order of the per-bunch vectors
  std::vector<double> cut_point_errors_m;  // per found bunch
  std::vector<double> cut_point_nees;      // per found bunch with a covariance
  std::vector<double> bunch_radius_relative_errors;
  std::vector<double> leaf_centre_errors_m;
  std::vector<double> leaf_normal_errors_deg;  // angle between normals, sign ignored
  std::vector<double> leaf_radius_relative_errors;
  std::vector<double> leaf_centre_nees;

  // Summaries (0 when the vector is empty).
  double cut_point_median_m = 0, cut_point_p95_m = 0, cut_point_rmse_m = 0;
  double cut_point_mean_nees = 0, cut_point_inside_95 = 0;
  double leaf_centre_median_m = 0, leaf_radius_median_relative = 0, leaf_normal_median_deg = 0;

  // Efficiency against the Cramér–Rao bound (reconstruction/cramer_rao.h),
  // over the found bunches that have a bound: RMSE / CRLB-RMSE with
  // CRLB-RMSE = sqrt(mean trace of the bound). Set by AddCutPointBounds.
  bool crlb_computed = false;
  std::string crlb_note;  // how it was computed, or why not
  int num_cut_points_with_crlb = 0;
  double cut_point_crlb_rmse_m = 0;
  double cut_point_rmse_over_crlb = 0;

  Json ToJson() const;
  std::string ToText() const;
};

// NEES e^T S^-1 e of an error under a covariance; negative when S is not
// positive definite.
double Nees(const Eigen::Vector3d& error, const Eigen::Matrix3d& covariance);

// Percentile by linear interpolation between order statistics (q in [0, 1]).
double Percentile(std::vector<double> values, double q);

EvaluationReport EvaluateReconstruction(const Reconstruction& reconstruction, const ReconstructionTruth& truth);

// Fills the CRLB fields of a report from per-bunch bounds on the cut point
// (keyed by the bunch ids of report.bunch_ids). `note` says how the bounds
// were computed.
void AddCutPointBounds(const std::map<int64_t, Eigen::Matrix3d>& cut_point_bound_by_bunch, const std::string& note,
                       EvaluationReport* report);

// Reads SESSION/ground_truth.json (schema-checked) into plain truth structs.
ReconstructionTruth LoadReconstructionTruth(const std::filesystem::path& ground_truth_file);

// When the reconstruction's instance ids are association track ids rather
// than the simulator's, relabels each reconstructed bunch and leaf with the
// id of the nearest true one (cut point / leaf centre), provided it lies
// within `max_distance_m`; unmatched objects keep an id no truth has.
// Returns the number of objects relabelled.
int MatchInstancesToTruth(const ReconstructionTruth& truth, double max_distance_m, Reconstruction* reconstruction);

}  // namespace seereach
