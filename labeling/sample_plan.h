#pragma once
// Boundary-focused sampling (docs/design.md §3, docs/sampling.md): where to put
// the camera for training data, given the soft labels of a session.
//
// Every label (view × bunch) defines an approach axis: the line from its
// camera centre C through its target centre B. Moving the camera along that
// line changes only d = |B − C|; the leaf's lateral offset ΔL, its distance L
// from the target and hence d* = r_B L / (r_B + r_L − ΔL) stay the same, so
// the label's d* holds for every camera distance planned on its axis. The
// sign flips at d* (lateral leaf), so that is where training data is scarce
// and most informative.
//
// A plan spends a budget of N samples:
//   boundary  round(F·N) samples with d uniform in [(1−ε)d*, (1+ε)d*] ∩ R
//             on the axes of labels that have a d* (a lateral leaf), the
//             rest uniform over the reachable range R on any label's axis;
//   uniform   all N uniform over R.
// Each strategy spreads its samples evenly over bunches first (a bunch seen
// in many views gets no more samples than one seen in few) and then picks a
// label (source view) of the bunch at random. Every sample records whether
// it lies in the band |d − d*| ≤ ε·d*, so experiments can report in-band
// and full-range results separately. The planned pose sits on the axis at
// distance d from the target and looks at it, with the simulator's camera
// convention (image y towards world down); `seereach sim --plan` renders it.
//
// Determinism: the allocation draws from Rng(seed, stream) streams, one per
// decision (bunch order, each sample), so a plan is byte-identical for the
// same labels, options and seed.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/json.h"
#include "core/session.h"

namespace seereach {

inline constexpr const char* kSamplePlanFormat = "seereach.sample_plan";
inline constexpr int kSamplePlanFormatVersion = 1;

enum class SampleStrategy { kBoundary, kUniform };
const char* SampleStrategyName(SampleStrategy strategy);
std::optional<SampleStrategy> SampleStrategyFromName(const std::string& name);

// What sampling needs of one soft label (labels.jsonl, contract "Labels").
struct LabelAxis {
  int64_t view_id = 0;
  int64_t bunch_instance_id = 0;
  double d_m = 0.0;
  // Median over the belief of the smallest d* of the lateral leaves; absent
  // when no leaf is ever lateral on this axis. q05/q95 bound its error.
  std::optional<double> d_star_m;
  std::optional<double> d_star_q05_m;
  std::optional<double> d_star_q95_m;
  bool in_band = false;
  double band_eps = 0.0;
  std::string regime;
  Eigen::Vector3d camera_centre_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d target_centre_m = Eigen::Vector3d::Zero();
  int line = 0;  // 1-based line in labels.jsonl, for messages
};

// A label directory as sampling reads it.
struct LabelSet {
  std::string session_id;
  std::string target = "cut_zone";  // what the labels' target centre is: "cut_zone" or "bunch"
  Json session_provenance = Json::object();
  std::vector<LabelAxis> labels;  // file order: sorted by (view_id, bunch_instance_id)
  std::string labels_file;        // as given, for messages
  std::string summary_file;
};

// Reads LABEL_DIR/labels.jsonl (labeling/soft_label.h ReadLabels) and
// LABEL_DIR/label_summary.json, each validated against its schema, and
// checks what sampling relies on: every line of the summary's session, a
// camera centre distinct from the target, no view × bunch twice. Throws
// InputError naming file, line and field.
LabelSet ReadLabelSet(const std::filesystem::path& label_dir);

struct SamplePlanOptions {
  std::filesystem::path labels_dir;
  std::filesystem::path output_file;  // plan.json
  bool overwrite = false;
  SampleStrategy strategy = SampleStrategy::kBoundary;
  double band_fraction = 0.5;      // F: share of the budget drawn inside the band
  std::optional<double> band_eps;  // ε; default: the labels' band_eps
  int budget = 200;                // N: planned samples in all
  // Reachable camera-to-target distances; default from the session
  // provenance (the simulator's closest reach to its farthest standoff).
  std::optional<double> min_distance_m;
  std::optional<double> max_distance_m;
  uint64_t seed = 0;

  bool IsValid(std::string* error) const;
};

struct PlannedSample {
  int64_t sample_id = 0;  // 1-based; `seereach sim --plan` renders it as view `sample_id`
  int64_t bunch_instance_id = 0;
  int64_t source_view_id = 0;
  double d_m = 0.0;
  Pose world_from_cam;
  Eigen::Vector3d target_centre_m = Eigen::Vector3d::Zero();
  bool in_band = false;
  std::optional<double> d_star_m;
  bool drawn_from_band = false;  // boundary strategy: drawn inside the band, else over the range
};

struct SamplePlan {
  std::string plan_id;  // session id of the session `sim --plan` writes
  std::string session_id;
  std::string target = "cut_zone";  // the labels' target kind (label_summary belief_options.target)
  Json session_provenance = Json::object();
  SampleStrategy strategy = SampleStrategy::kBoundary;
  double band_fraction = 0.0;
  double band_eps = 0.0;
  int budget = 0;
  uint64_t seed = 0;
  double min_distance_m = 0.0;
  double max_distance_m = 0.0;
  std::string distance_range_source;  // "session_provenance" or "options"
  int num_bunches = 0;
  int num_band_bunches = 0;       // bunches with at least one label whose band meets the range
  int band_budget_requested = 0;  // round(F·N) (boundary), 0 (uniform)
  int band_budget_planned = 0;    // less when no label has a band in range
  std::vector<PlannedSample> samples;

  int NumInBand() const;
};

// The plan for `labels` (no I/O). Throws InputError when the range cannot
// be resolved (no provenance and no --min/--max-distance-m) or no label is
// usable; UsageError for invalid options.
SamplePlan ComputeSamplePlan(const LabelSet& labels, const SamplePlanOptions& options);

// The camera at `centre_m` looking at `target_m`: z towards the target,
// x = z × world up (image y towards world down), as the simulator aims its
// views.
Pose LookAtPose(const Eigen::Vector3d& centre_m, const Eigen::Vector3d& target_m);

// plan.json (schemas/sample_plan.schema.json).
Json SamplePlanToJson(const SamplePlan& plan);
// Reads and checks a plan: schema, options in range (F in [0, 1], ε ≥ 0),
// unique sample ids 1..N in order, unit quaternions, poses that look at
// their target at their planned distance. Throws InputError naming file
// and field.
SamplePlan ReadSamplePlan(const std::filesystem::path& plan_file);

struct SamplePlanSummary {
  int num_labels = 0;
  int num_bunches = 0;
  int num_band_bunches = 0;
  int num_samples = 0;
  int num_drawn_from_band = 0;
  int num_in_band = 0;
  int band_budget_requested = 0;
  double min_distance_m = 0, max_distance_m = 0;
  std::filesystem::path plan_file;
  double total_time_s = 0;

  std::string ToText() const;
};

// Reads the labels, computes the plan and writes options.output_file
// atomically (nothing is written on any error).
SamplePlanSummary RunSamplePlan(const SamplePlanOptions& options);

}  // namespace seereach
