#pragma once
// `seereach belief SESSION --recon RECON_DIR --out BELIEF_DIR`, as a library
// call: Monte Carlo beliefs over the approach geometry (docs/design.md §3).
//
// For every view × bunch whose target projects into the view, K samples
// θ_k = (B, r_B, P_1..P_n, r_L1..r_Ln) are drawn from the reconstruction's
// Gaussian posterior and each is pushed through the criterion of
// labeling/criterion.h (ΔL, L, d*, s per leaf, the combined sign by the
// multi-leaf rule). B is drawn once per sample and shared by every leaf of
// that sample, so the leaves of a view are judged against the same target.
//
// Joint Gaussian: B ~ N(μ_B, Σ_B); each leaf's (P_i, r_Li) is drawn from its
// conditional given B, using the reconstruction's cross-covariance Cov(P_i, B)
// when it reports one (independent otherwise). Leaves are conditionally
// independent given B: the pairwise (B, P_i) marginals are exact, which is
// all the reconstruction reports, and the joint is positive semidefinite by
// construction. docs/belief.md derives it.
//
// Candidate leaves per view × bunch: every leaf whose may_occlude names the
// bunch, plus every leaf that lies within `candidate_sigma` standard
// deviations of being between camera and target and of overlapping the
// lateral band (docs/belief.md has the rule); all others are left out since
// their probability of mattering is below that tail.
//
// Samples are uniformly weighted (they are drawn from the posterior itself),
// so weight_sum = K and ess = K; both are reported so consumers need not
// assume it.
//
// Determinism: per view × bunch, e = MixSeed(MixSeed(seed, view_id),
// bunch_instance_id); the target's draws come from Rng(e) and each
// candidate leaf's from Rng(MixSeed(e, leaf_instance_id), 1) (ziggurat
// normals, docs/belief.md); entries are computed independently and stored
// by index, so the output is byte-identical for any thread count.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/session.h"
#include "labeling/criterion.h"
#include "labeling/leaf_shape.h"
#include "reconstruction/reconstruction_io.h"

namespace seereach {

inline constexpr const char* kBeliefFileName = "belief.json";
inline constexpr const char* kBeliefSamplesFileName = "samples.bin";
inline constexpr int kBeliefFormatVersion = 1;
// The cut-zone radius when neither --target-radius-m nor the session's
// ground truth gives one (the default cultivar's).
inline constexpr double kDefaultCutZoneRadius_m = 0.012;
// LeafDisk flag of a leaf the belief built from the tracks of a rejected leaf.
inline constexpr const char* kPartialLeafFlag = "partial_from_tracks";

// What the sign is about: the peduncle's cut zone (B = cut point, r_B the
// cut-zone radius, fixed) or the whole bunch (B = bunch centre, r_B the
// bunch radius, sampled).
enum class BeliefTarget { kCutZone, kBunch };
const char* BeliefTargetName(BeliefTarget target);  // "cut_zone", "bunch"
std::optional<BeliefTarget> BeliefTargetFromName(const std::string& name);

struct BeliefOptions {
  std::filesystem::path session_dir;
  std::filesystem::path recon_dir;
  std::filesystem::path output_dir;
  int num_samples = 2048;
  uint64_t seed = 0;
  int num_threads = 1;
  // Unset: the target the session's ground truth (or provenance "target")
  // names, else cut_zone.
  std::optional<BeliefTarget> target;
  // Unset: cut_zone → the bunch's cut_zone_radius_m from the session's
  // ground truth, else kDefaultCutZoneRadius_m; bunch → the reconstructed
  // radius, sampled. Set: r_B is this, fixed, for every bunch.
  std::optional<double> target_radius_m;
  // Every covariance (and cross-covariance) is multiplied by this
  // (sensitivity studies): draws deviate from the mean by sqrt(F) as much.
  double inflate_cov = 1.0;
  // Leaves within this many standard deviations of mattering are candidates.
  double candidate_sigma = 5.0;
  // Also evaluate leaves the reconstruction rejected as objects but whose
  // centre and rim points were triangulated (PartialLeaves in belief.cc,
  // docs/belief.md). Off by default: pooled over fresh seeds they make the
  // labels worse (docs/labels.md), their estimates being confidently wrong
  // where the missing keypoints would have decided the regime.
  bool partial_leaves = false;
  // Which occluder model turns each sample into a sign (labeling/leaf_shape.h):
  // the depth outline (default: it agrees best with the physical sign,
  // docs/criterion.md), the lobed polygon or the disk criterion.
  // The depth outline needs the leaves' outlines from depth fusion
  // (reconstruction.json leaves/depth/outline); the lobed polygon each
  // candidate leaf's five keypoint tracks and a fitted normal. Missing
  // input is an InputError naming the leaf and the field (for the depth
  // outline: a reconstruction in which no leaf has one), unless
  // occluder_fallback is set: then a leaf without a depth outline is judged
  // by its lobed polygon, one without keypoints by the disk criterion, and
  // a warning is recorded (belief.json, then the labels). Complete data
  // that do not define the shape always fall back with a warning: a leaf
  // that depth fusion could not fit where others have outlines goes to its
  // lobed polygon, keypoints not in a lobed layout (noise on a small or
  // edge-on leaf) to the disk.
  OccluderModel occluder_model = OccluderModel::kDepthOutline;
  bool occluder_fallback = false;
  // Polygon models only: v_min of the physical sign, the arm's closest
  // reach, and the clearance the camera keeps in front of a leaf whose disk
  // its approach line crosses (it stops there: LeafStopDistance).
  double visible_fraction_min = 0.95;
  double closest_reach_m = 0.2;
  double leaf_clearance_m = kLeafClearance_m;
  bool keep_samples = false;
  bool show_progress = false;

  bool IsValid(std::string* error) const;
};

// mean, sd (n - 1) and the 5/50/95 % quantiles (linear interpolation between
// order statistics, R's type 7) of the samples where the quantity is defined.
struct SampleSummary {
  double mean = 0, sd = 0, q05 = 0, q50 = 0, q95 = 0;
};
// The summary of `values` (at least one). Quantiles by selection, not a sort.
SampleSummary SummariseSamples(std::vector<double> values);

struct LeafBelief {
  int64_t leaf_instance_id = 0;
  bool named_by_may_occlude = false;  // else added by the sigma rule
  bool cross_covariance = false;      // Cov(P, B) from the reconstruction was used
  bool has_covariance = true;         // false: the leaf was taken as exact
  bool partial = false;               // from the tracks of a leaf the reconstruction rejected
  SampleSummary delta_L_m, L_m;
  std::optional<SampleSummary> d_star_m;  // over samples with a finite d*
  double d_star_fraction_defined = 0;
  double p_near_axis = 0, p_lateral = 0, p_distant = 0, p_not_between = 0;
  double p_plus = 0, p_minus = 0, p_zero = 0;
};

struct BeliefEntry {
  int64_t view_id = 0;
  int64_t bunch_instance_id = 0;
  Eigen::Vector3d camera_centre_m = Eigen::Vector3d::Zero();  // C (fixed)
  Eigen::Vector3d target_centre_m = Eigen::Vector3d::Zero();  // mean of B
  double target_radius_m = 0;                                 // mean of r_B
  bool target_has_covariance = true;
  SampleSummary d_m;
  int64_t count_plus = 0, count_minus = 0, count_zero = 0, count_total = 0;
  double weight_sum = 0;
  double ess = 0;
  double p_plus = 0, p_minus = 0, p_zero = 0;  // weighted
  // Per sample, the smallest d* over the leaves that are lateral in it.
  std::optional<SampleSummary> d_star_min_m;
  double d_star_min_fraction_defined = 0;
  // (ΔL − r_L) / r_L of the near-axis or lateral leaf closest to the
  // near-axis/lateral boundary, per sample; over the samples that have one.
  std::optional<SampleSummary> axis_offset_rel;
  double axis_offset_fraction_defined = 0;
  std::vector<LeafBelief> leaves;
};

// The draws of one entry, for --keep-samples (docs/belief.md, samples.bin).
struct BeliefEntrySamples {
  std::vector<double> weight, target_xyz, target_radius, d;  // xyz: 3 per sample
  std::vector<int8_t> sign;
  // Per leaf (outer), per sample (inner).
  std::vector<std::vector<double>> leaf_xyz, leaf_radius, L, delta_L, d_star;  // d_star: +inf when undefined
  std::vector<std::vector<uint8_t>> regime;                                    // LeafRegime values
  std::vector<std::vector<int8_t>> leaf_sign;
};

struct Belief {
  std::string session_id;
  int num_samples = 0;
  uint64_t seed = 0;
  BeliefTarget target = BeliefTarget::kCutZone;
  // "option" (--target-radius-m), "ground_truth", "default" or
  // "reconstruction" (bunch target, sampled).
  std::string target_radius_source;
  std::optional<double> target_radius_m;  // set when one radius serves every bunch
  double inflate_cov = 1.0;
  double candidate_sigma = 5.0;
  bool partial_leaves = false;
  OccluderModel occluder_model = OccluderModel::kDisk;
  double visible_fraction_min = 0.95;  // lobed polygon only
  double closest_reach_m = 0.2;        // lobed polygon only
  // Polygon models; absent in beliefs made before the camera stopped in
  // front of leaves.
  std::optional<double> leaf_clearance_m;
  bool occluder_fallback = false;
  // One line per leaf judged by another model than the one asked for
  // (occluder_fallback, or keypoints not in a lobed layout), naming the
  // leaf and why.
  std::vector<std::string> occluder_warnings;
  std::string reconstruction_sha256;  // of reconstruction.json; empty in memory
  std::string reconstruction_dir;     // relative to the belief directory; empty in memory
  std::vector<BeliefEntry> entries;   // sorted by (view_id, bunch_instance_id)
};

// Where the target of each bunch comes from, resolved from the options and
// the session (RunBelief does this; exposed for tests and the label stage).
struct TargetSpec {
  BeliefTarget kind = BeliefTarget::kCutZone;
  std::string radius_source;
  std::optional<double> fixed_radius_m;               // every bunch
  std::vector<std::pair<int64_t, double>> per_bunch;  // instance id → cut-zone radius (ground truth)
};
TargetSpec ResolveTarget(const Session& session, const BeliefOptions& options);

// In memory. `options` supplies num_samples, seed, num_threads,
// inflate_cov, candidate_sigma; paths are not used. `samples`, when not
// null, receives the draws of every entry (same order as entries).
Belief ComputeBelief(const Session& session, const Reconstruction& reconstruction, const TargetSpec& target,
                     const BeliefOptions& options, std::vector<BeliefEntrySamples>* samples = nullptr);

// The same with the target resolved from the options and the session
// (ResolveTarget), as RunBelief does.
Belief ComputeBelief(const Session& session, const Reconstruction& reconstruction, const BeliefOptions& options);

// Throws InputError (naming the reconstruction file and field) when the
// reconstruction is not of this session: another session_id, or a view id
// the session does not have.
void CheckReconstructionMatchesSession(const Session& session, const Reconstruction& reconstruction,
                                       const std::filesystem::path& recon_dir);

Json BeliefToJson(const Belief& belief);
// From a document that passed belief.schema.json; `file` is for messages.
Belief BeliefFromJson(const Json& json, const std::string& file);
// The meaning of a parsed belief, beyond its schema: sign and regime
// probabilities in [0, 1] summing to 1, counts that add up to K =
// options.samples, weight_sum > 0 and 0 < ess ≤ K, ordered quantiles,
// fractions in [0, 1], entries sorted and unique, unique leaves per entry.
// Issues name `file`, the entry ("view 3 bunch 7") and the JSON pointer.
std::vector<Issue> CheckBelief(const Belief& belief, const std::string& file);
// Reads BELIEF_DIR/belief.json, validates its schema and its meaning (CheckBelief).
Belief ReadBelief(const std::filesystem::path& belief_dir);

struct BeliefSummary {
  std::string session_id;
  int num_entries = 0;
  int num_views = 0;
  int num_bunches = 0;
  int num_leaf_evaluations = 0;       // candidate leaves summed over entries
  int64_t num_samples_evaluated = 0;  // (B, P, r_B, r_L) draws through the criterion
  int plus = 0, minus = 0, zero = 0;  // entries whose most probable sign is +1 / −1 / 0
  std::string target;
  double time_s = 0;
  std::filesystem::path belief_file;
  std::filesystem::path samples_file;  // empty without keep_samples

  // One line, without a trailing newline (the log and the command add it).
  std::string ToText() const;
};

// samples.bin (docs/belief.md, "samples.bin"): the draws of every entry of
// `belief`, in its entry order, `samples[e]` for `belief.entries[e]`.
std::string BeliefSamplesToBytes(const Belief& belief, const std::vector<BeliefEntrySamples>& samples);

// The inverse, checked against the belief it belongs to: the header, each
// entry's view, bunch, leaf ids and sample count, and the length. Entries
// for which `wanted(view_id, bunch_instance_id)` is false are skipped and
// left empty (a file can hold millions of draws). Throws InputError naming
// `file` and the byte offset.
std::vector<BeliefEntrySamples> BeliefSamplesFromBytes(
    const std::string& bytes, const Belief& belief, const std::string& file,
    const std::function<bool(int64_t view_id, int64_t bunch_instance_id)>& wanted = {});

// Loads the session and the reconstruction, checks they match, computes the
// belief and writes BELIEF_DIR/belief.json (and samples.bin with
// keep_samples), each atomically. Throws UsageError for invalid options and
// InputError for bad input; nothing is written then.
BeliefSummary RunBelief(const BeliefOptions& options);

}  // namespace seereach
