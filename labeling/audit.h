#pragma once
// `seereach audit SESSION --labels LABEL_DIR [--recon RECON_DIR]
// [--belief BELIEF_DIR] --out REPORT_DIR`, as a library call: the
// label-uncertainty report (docs/audit.md).
//
// REPORT_DIR (written atomically as a directory, byte-identical for the
// same inputs):
//   index.html              the report; opens offline (inline SVG only)
//   crops/*.png             image crops of the per-bunch drill-down
//   labels.csv              every label with its reconstruction quality,
//                           truth (when known) and label-quality score
//   bunches.csv             reconstruction quality per bunch
//   calibration.csv         ECE per event, Brier, accuracy per subset
//   calibration_bins.csv    the reliability bins behind the ECE
//   confusion.csv           true sign x hard label counts per subset
//   audit.json              the same numbers (schemas/audit.schema.json)
//
// Label-quality score (in the spirit of confident learning's
// self-confidence / normalised margin; lower = more likely wrong):
//   q = q_margin * q_views * q_angle * q_residual * q_truth
//   q_margin   = (1 + t_hard - max_{c != hard} t_c) / 2   normalised margin of the
//                                                         label's own target t
//   q_views    = min(1, (n_views - 1) / 2)                 cut point seen in < 3 views is weak
//   q_angle    = min(1, angle / kReferenceAngleDeg)        narrow triangulation is weak
//   q_residual = min(1, 2 sigma_px / rms residual)         residuals beyond 2 sigma are suspect
//   q_truth    = P(true sign) under (P+, P-, P0)           only where ground truth exists
// Geometry factors are 1 when no reconstruction is given.
//
// Calibration (sessions with ground_truth.json): for each event s = +1,
// s = -1, s = 0 the ECE of P(event) with 15 equal-mass bins
// (labeling/calibration.h), the multi-class Brier score of (P+, P-, P0),
// hard-label accuracy and the confusion matrix, for all labels, inside the
// band and outside it — against the labels' occluder model applied to the
// true geometry, and against the physical sign s_phys (ray casting on the
// meshes along the approach path), side by side.

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "labeling/calibration.h"

namespace seereach {

inline constexpr const char* kAuditFileName = "audit.json";
inline constexpr const char* kAuditReportFileName = "index.html";
inline constexpr int kAuditFormatVersion = 1;
inline constexpr double kReferenceAngleDeg = 5.0;

// The acceptance targets, reported as pass/fail.
inline constexpr double kTargetMaxEce = 0.05;
inline constexpr double kTargetMaxBrier = 0.05;
inline constexpr double kTargetMinAccuracyOutsideBand = 0.97;
inline constexpr double kTargetMinUncertaintyRatio = 5.0;

// One session's inputs.
struct AuditInput {
  std::filesystem::path session_dir;
  std::filesystem::path labels_dir;
  std::optional<std::filesystem::path> recon_dir;
  std::optional<std::filesystem::path> belief_dir;
  // Label bunch instance id -> ground-truth bunch instance id, for sessions
  // reconstructed without identity. Empty: the ids are the simulator's, or
  // AuditOptions::match_by_position builds it.
  std::map<int64_t, int64_t> truth_bunch_id;
};

struct AuditOptions {
  std::vector<AuditInput> inputs;
  std::filesystem::path output_dir;
  bool overwrite = true;  // replace an existing REPORT_DIR
  int num_calibration_bins = kDefaultCalibrationBins;
  int num_ranked = 25;             // length of the most-likely-wrong list
  int max_drilldown_bunches = 40;  // drill-downs, lowest label quality first
  int crop_size_px = 240;          // crops are scaled to this width
  // Sessions associated without identity (their bunch ids are association
  // track ids): match each reconstructed bunch to the nearest true one by
  // cut point, within match_distance_m (reconstruction/evaluation.h
  // MatchInstancesToTruth), as `seereach evaluate --match-by-position`
  // does. Needs every input's reconstruction and ground truth.
  bool match_by_position = false;
  double match_distance_m = 0.05;

  bool IsValid(std::string* error) const;
};

// Calibration figures of one subset of labels.
struct CalibrationSubset {
  int num_labels = 0;
  CalibrationResult plus, minus, zero;  // events s = +1, -1, 0
  double brier = 0;
  double accuracy = 0;
  ConfusionMatrix confusion{};  // rows true sign, columns hard label, order (+1, -1, 0)
};

struct AuditSummary {
  int num_sessions = 0;
  int num_views = 0;    // distinct (session, view) among the labels
  int num_bunches = 0;  // distinct (session, bunch)
  int num_labels = 0;
  int num_in_band = 0;         // near either boundary (in_band_d_star or in_band_axis)
  int num_in_band_d_star = 0;  // |d − d*_min| ≤ ε d*_min
  int num_in_band_axis = 0;    // |ΔL − r_L| ≤ ε r_L
  double mean_u_in_band_d_star = 0, mean_u_in_band_axis = 0;
  double mean_u_in_band = 0;
  double mean_u_outside_band = 0;
  bool has_truth = false;  // every session had ground truth
  int num_labels_with_truth = 0;
  CalibrationSubset all, in_band, outside_band, in_band_d_star, in_band_axis;
  // The labels' occluder model ("disk", "lobed_polygon", "mixed"). The
  // subsets above are against that model's sign on the true geometry (the
  // label contract); the physical ones below against s_phys, the ray-cast
  // physical sign of ground_truth.json, side by side.
  std::string occluder_model;
  int num_labels_with_physical_truth = 0;
  CalibrationSubset physical_all, physical_in_band, physical_outside_band;
  std::string belief_histogram_source;  // "samples", "quantiles", "mixed" or "none"
  std::filesystem::path report_file;

  std::string ToText() const;
};

// Reads every input, computes the audit and writes REPORT_DIR. Throws
// UsageError for invalid options and InputError for bad input (naming file
// and field); nothing is written then.
AuditSummary RunAudit(const AuditOptions& options);

}  // namespace seereach
