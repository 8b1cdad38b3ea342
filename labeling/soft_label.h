#pragma once
// `seereach label SESSION --belief BELIEF_DIR --out LABEL_DIR`, as a
// library call: soft sign labels from a belief, exactly as docs/design.md §3
// defines them.
//
//   P+, P−, P0   the belief's weighted probabilities of the combined sign
//                (the multi-leaf rule of §2 is applied per sample, in the
//                belief stage)
//   m            min(P+, P−), the mass on which +1 and −1 contradict
//   target       (helps, hurts, ambiguous) = (P+ − m, P− − m, P0 + 2m)
//   hard label   argmax of the target; ties go to "ambiguous" (the only
//                ties possible: helps and hurts are never both positive),
//                so a coin flip between a sign and no sign is not acted on
//   u            1 − max(P+, P−, P0)
//   entropy      of (P+, P−, P0), in bits (0 log 0 = 0; at most log2 3)
//   d_m          the median of the belief's d samples
//   d_star_min_m the median over samples of the smallest lateral d*
//   in_band      near one of the two boundaries where the sign changes:
//                |d − d*_min| ≤ ε d*_min (lateral/clear; false when no
//                sample is lateral) or |(ΔL − r_L)/r_L| ≤ ε with the
//                belief's axis_offset_rel median (near-axis/lateral, where
//                the sign flips between −1 and +1)
//   regime       the most probable regime of the deciding leaf (see
//                DecidingLeaf in soft_label.cc and docs/labels.md)
//
// Files (all atomic; no absolute paths, so equal inputs give byte-equal
// outputs in any workspace):
//   LABEL_DIR/labels.jsonl        one line per view × bunch, sorted by
//                                 (view_id, bunch_instance_id) (schemas/label.schema.json)
//   LABEL_DIR/labels.csv          the same columns, flattened
//   LABEL_DIR/label_summary.json  counts, options, session provenance
//                                 (schemas/label_summary.schema.json)
//
// --inflate-cov F: the belief is recomputed in memory from the
// reconstruction it was made from (belief.json's inputs.reconstruction_dir,
// relative to the belief directory, or `recon_dir` when given; its SHA-256
// must match the one the belief recorded), with every covariance times F and
// the belief's own samples, seed and target.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/json.h"
#include "labeling/belief.h"

namespace seereach {

inline constexpr const char* kLabelsFileName = "labels.jsonl";
inline constexpr const char* kLabelsCsvFileName = "labels.csv";
inline constexpr const char* kLabelSummaryFileName = "label_summary.json";
inline constexpr int kLabelSummaryFormatVersion = 1;
inline constexpr double kDefaultBandEps = 0.1;

enum class HardLabel { kHelps, kHurts, kAmbiguous };
const char* HardLabelName(HardLabel label);  // "helps", "hurts", "ambiguous"
std::optional<HardLabel> HardLabelFromName(const std::string& name);

struct SoftLabel {
  std::string session_id;
  int64_t view_id = 0;
  int64_t bunch_instance_id = 0;
  int64_t count_plus = 0, count_minus = 0, count_zero = 0, count_total = 0;
  double p_plus = 0, p_minus = 0, p_zero = 0;
  double m = 0;
  double helps = 0, hurts = 0, ambiguous = 0;
  HardLabel hard_label = HardLabel::kAmbiguous;
  double u = 0;
  double entropy_bits = 0;
  double d_m = 0;
  std::optional<double> d_star_min_m;  // median
  std::optional<double> d_star_min_q05_m, d_star_min_q95_m;
  // Median and 5/95 % quantiles of the belief's axis_offset_rel: how far
  // the occluding leaf is from the near-axis/lateral boundary ΔL = r_L,
  // relative to r_L; null when no sample has a near-axis or lateral leaf.
  std::optional<double> axis_offset_rel, axis_offset_rel_q05, axis_offset_rel_q95;
  bool in_band = false;         // in_band_d_star || in_band_axis
  bool in_band_d_star = false;  // |d − d*_min| ≤ ε d*_min
  bool in_band_axis = false;    // |axis_offset_rel| ≤ ε
  double band_eps = kDefaultBandEps;
  std::string regime = "none";  // "near-axis", "lateral", "distant", "none"
  std::optional<int64_t> deciding_leaf_instance_id;
  int num_candidate_leaves = 0;
  Eigen::Vector3d camera_centre_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d target_centre_m = Eigen::Vector3d::Zero();
  // The occluder model of the belief behind the label ("disk", "lobed_polygon").
  std::string occluder_model = "disk";
};

// The label of one belief entry. `band_eps` ≥ 0.
SoftLabel ComputeLabel(const BeliefEntry& entry, const std::string& session_id, double band_eps);
// Every entry, in the belief's (sorted) order.
std::vector<SoftLabel> ComputeLabels(const Belief& belief, double band_eps);

Json LabelToJson(const SoftLabel& label);
// From one line that passed label.schema.json; `file` and `line` (1-based) for messages.
SoftLabel LabelFromJson(const Json& json, const std::string& file, int line);
// The meaning of one parsed label, beyond its schema: counts that add up to
// the total, P+, P−, P0 in [0, 1] summing to 1, and m, the target, u, the
// entropy, the hard label and in_band as ComputeLabel defines them from
// those (a label edited by hand or by another tool is caught here).
std::vector<Issue> CheckLabel(const SoftLabel& label, const std::string& file, int line);
// Reads LABEL_DIR/labels.jsonl, validating each line against its schema and CheckLabel;
// throws InputError naming the file, the line ("line N") and the field.
std::vector<SoftLabel> ReadLabels(const std::filesystem::path& label_dir);

// The CSV header and one row (same columns as the JSON, flattened; empty
// cells for nulls).
std::string LabelsCsvHeader();
std::string LabelToCsvRow(const SoftLabel& label);

struct LabelOptions {
  std::filesystem::path session_dir;
  std::filesystem::path belief_dir;
  std::filesystem::path output_dir;
  // Only with inflate_cov != 1: where the reconstruction is (empty: from belief.json).
  std::filesystem::path recon_dir;
  double band_eps = kDefaultBandEps;
  // 1: use the belief as it is. Else recompute it with every covariance × F.
  double inflate_cov = 1.0;
  // Set and different from the belief's model: the belief is recomputed in
  // memory with this model (from the reconstruction, as for inflate_cov).
  std::optional<OccluderModel> occluder_model;
  // With a recomputed lobed-polygon belief: leaves without the keypoints
  // the polygon needs fall back to the disk, with a warning in the labels.
  bool occluder_fallback = false;
  int num_threads = 1;
  bool show_progress = false;

  bool IsValid(std::string* error) const;
};

struct LabelSummary {
  std::string session_id;
  int num_labels = 0;
  int helps = 0, hurts = 0, ambiguous = 0;
  int in_band = 0;
  double mean_u_in_band = 0, mean_u_outside_band = 0;
  bool belief_recomputed = false;
  std::string occluder_model;
  std::vector<std::string> occluder_warnings;  // leaves that fell back to the disk
  double time_s = 0;
  std::filesystem::path labels_file, csv_file, summary_file;

  std::string ToText() const;
};

// Throws InputError for bad input — including a negative band_eps (the
// bad-input contract: exit 1, nothing written) — and UsageError for other
// invalid options. Nothing is written when it throws.
LabelSummary RunLabel(const LabelOptions& options);

}  // namespace seereach
