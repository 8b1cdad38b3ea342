#pragma once
// The approach-effect criterion (docs/design.md §2): does moving the camera
// towards a target along the line of sight help, hurt or not change what a
// leaf hides of it?
//
// The criterion reduces one camera × target × leaf triple to four numbers,
// all measured in the frame of the approach axis u = (B - C) / |B - C|:
//
//   d   camera-to-target distance               |B - C|
//   L   leaf's distance from the target          (B - P) · u
//   ΔL  leaf's lateral offset from the axis      |(P - B) - ((P - B)·u) u|
//
// and, with the target radius r_B and the leaf radius r_L, the onset
// distance d* = r_B L / (r_B + r_L - ΔL). The geometry behind d*: for a disk
// target facing the camera and a disk leaf parallel to it, central
// projection from the camera maps the leaf onto the target plane by a
// homothety about the axis point, with ratio k = d / (d - L) > 1. The
// leaf's shadow is then a disk of centre offset k ΔL and radius k r_L, and it
// overlaps the target exactly when k (ΔL - r_L) < r_B, i.e. d > d* (lateral
// leaf) or always (near-axis leaf, ΔL ≤ r_L, whose shadow contains the axis
// point and so only grows as k grows). This is exact in 3D, not only in the
// section through the axis and the leaf centre; labeling/disk_raycast.h
// checks it by casting rays.
//
// Semantics at the boundaries, chosen so that every case in the regime
// table of docs/design.md §2 holds without exceptions:
//
//   * The leaf is a closed disk; the target is its relative interior (the
//     open disk when r_B > 0, the single point when r_B = 0). "Occluded"
//     means some ray from the camera centre to such a target point meets
//     the leaf. So at d = d* exactly, where the shadow only touches the
//     target's rim, the target is clear (s = 0), and a point target on the
//     leaf's rim (r_B = 0, ΔL = r_L) is hidden (s = -1).
//   * Candidate: 0 < L < d strictly. A leaf at or behind the target plane
//     (L ≤ 0) or at or behind the camera plane (L ≥ d) is not between them
//     and never occludes.
//   * Regimes are tested in table order: near-axis ΔL ≤ r_L first, then
//     lateral ΔL < r_B + r_L, else distant. This matters only when r_B = 0,
//     where the lateral band is empty and ΔL = r_L would otherwise satisfy
//     both the near-axis and the distant row.
//   * A point leaf (r_L = 0) is near-axis only when it lies on the axis
//     (ΔL = 0); elsewhere it is lateral or distant like any other leaf.
//   * Camera at the target (d below kMinCameraDistance_m), non-finite
//     coordinates or radii, negative radii and (for EvaluateApproach) a
//     negative ΔL are invalid input: the
//     result carries a status that says which, every number in it is
//     finite or +infinity (never NaN), and its sign is 0.
//
// Speed: the belief stage evaluates this for every posterior sample
// (tens of millions per second), so nothing here allocates, throws or logs;
// errors travel in the status field.

#include <cstdint>
#include <span>

#include <Eigen/Core>

namespace seereach {

// Below this camera-to-target distance the approach axis is not defined:
// u = (B - C) / d would be dominated by the rounding of the coordinates.
// A nanometre is far below any real camera standoff and far above the
// rounding of coordinates of a vineyard-sized scene (~1e-14 m at 100 m).
inline constexpr double kMinCameraDistance_m = 1e-9;

enum class CriterionStatus : uint8_t {
  kOk = 0,
  kCameraAtTarget,  // d < kMinCameraDistance_m: no approach axis
  kNonFiniteInput,  // a coordinate or radius is NaN or infinite
  kNegativeRadius,  // r_B < 0 or r_L < 0
  kNegativeOffset,  // ΔL < 0 passed to EvaluateApproach
};

// Name for messages and reports ("ok", "camera at target", ...).
const char* CriterionStatusName(CriterionStatus status);

// The sign of the approach effect of one leaf, or of a view (several leaves).
enum class ApproachSign : int8_t {
  kHurts = -1,  // approaching never clears the target
  kNone = 0,    // the leaf does not occlude the target at this distance
  kHelps = +1,  // occluded now, clear for every distance ≤ d*
};

inline int ToInt(ApproachSign sign) { return static_cast<int>(sign); }

enum class LeafRegime : uint8_t {
  kInvalid = 0,   // status != kOk
  kNotCandidate,  // not 0 < L < d: leaf behind the target or behind the camera
  kNearAxis,      // ΔL ≤ r_L
  kLateral,       // r_L < ΔL < r_B + r_L
  kDistant,       // ΔL ≥ r_B + r_L
};

const char* LeafRegimeName(LeafRegime regime);

// Where the leaf is relative to the approach axis. Radii do not enter here,
// so one geometry serves every (r_B, r_L) of a belief sample that shares
// C, B and P.
struct LeafGeometry {
  CriterionStatus status = CriterionStatus::kOk;
  double d_m = 0.0;                                   // |B - C|
  Eigen::Vector3d u_world = Eigen::Vector3d::Zero();  // approach axis, unit (zero if invalid)
  double L_m = 0.0;                                   // (B - P) · u
  double delta_L_m = 0.0;                             // lateral offset of P from the axis
};

// What the criterion says about one leaf.
struct SignResult {
  CriterionStatus status = CriterionStatus::kOk;
  LeafRegime regime = LeafRegime::kInvalid;
  ApproachSign sign = ApproachSign::kNone;
  // d* is defined for candidates with ΔL < r_B + r_L. When it is not,
  // has_d_star is false and d_star_m is +infinity: the distant regime's
  // limit (d* → ∞ as ΔL → r_B + r_L), and "no finite onset distance" for
  // non-candidates and invalid input. Near-axis leaves have d* ≤ L < d.
  bool has_d_star = false;
  double d_star_m = 0.0;
  // The leaf hides part of the target at the current distance d. Equals
  // sign != kNone: s = 0 means exactly "does not occlude now".
  bool occluded = false;
};

// d, u, L, ΔL from the camera centre C, target centre B and leaf centre P
// (world coordinates, metres). Invalid when d < kMinCameraDistance_m or a
// coordinate is not finite.
LeafGeometry ComputeLeafGeometry(const Eigen::Vector3d& camera_center_world, const Eigen::Vector3d& target_center_world,
                                 const Eigen::Vector3d& leaf_center_world);

// Regime, d* and sign of one leaf of radius r_L for a target of radius r_B.
SignResult EvaluateLeaf(const LeafGeometry& geometry, double target_radius_m, double leaf_radius_m);

// The same from the scalars directly, for callers that sample (d, L, ΔL)
// rather than points. d_m must be ≥ kMinCameraDistance_m; delta_L_m ≥ 0.
SignResult EvaluateApproach(double d_m, double L_m, double delta_L_m, double target_radius_m, double leaf_radius_m);

// d* = r_B L / (r_B + r_L - ΔL), the camera distance at which the leaf's
// shadow touches the target's rim. Returns false (and leaves *d_star_m
// alone) when ΔL ≥ r_B + r_L, where no finite onset exists.
bool OnsetDistance(double L_m, double delta_L_m, double target_radius_m, double leaf_radius_m, double* d_star_m);

// The view's sign from its leaves' signs: -1 if any leaf hurts, else +1 if
// any helps, else 0. A hurting leaf dominates because approaching cannot
// clear it, whatever the other leaves do. Associative and commutative, so
// callers may fold leaves in any order (CombineSigns(kNone, s) == s).
inline ApproachSign CombineSigns(ApproachSign a, ApproachSign b) {
  if (a == ApproachSign::kHurts || b == ApproachSign::kHurts) return ApproachSign::kHurts;
  if (a == ApproachSign::kHelps || b == ApproachSign::kHelps) return ApproachSign::kHelps;
  return ApproachSign::kNone;
}

// Folds CombineSigns over all leaves of a view; kNone for no leaves.
ApproachSign CombineLeafSigns(std::span<const ApproachSign> leaf_signs);

}  // namespace seereach
