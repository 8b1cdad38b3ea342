#include "labeling/criterion.h"

#include <cmath>
#include <limits>

namespace seereach {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

SignResult Invalid(CriterionStatus status) {
  SignResult result;
  result.status = status;
  result.regime = LeafRegime::kInvalid;
  result.sign = ApproachSign::kNone;
  result.has_d_star = false;
  result.d_star_m = kInfinity;
  result.occluded = false;
  return result;
}

}  // namespace

const char* CriterionStatusName(CriterionStatus status) {
  switch (status) {
    case CriterionStatus::kOk: return "ok";
    case CriterionStatus::kCameraAtTarget: return "camera at target (no approach axis)";
    case CriterionStatus::kNonFiniteInput: return "non-finite input";
    case CriterionStatus::kNegativeRadius: return "negative radius";
    case CriterionStatus::kNegativeOffset: return "negative lateral offset";
  }
  return "unknown status";
}

const char* LeafRegimeName(LeafRegime regime) {
  switch (regime) {
    case LeafRegime::kInvalid: return "invalid";
    case LeafRegime::kNotCandidate: return "not a candidate";
    case LeafRegime::kNearAxis: return "near-axis";
    case LeafRegime::kLateral: return "lateral";
    case LeafRegime::kDistant: return "distant";
  }
  return "unknown regime";
}

LeafGeometry ComputeLeafGeometry(const Eigen::Vector3d& camera_center_world, const Eigen::Vector3d& target_center_world,
                                 const Eigen::Vector3d& leaf_center_world) {
  LeafGeometry geometry;
  if (!camera_center_world.allFinite() || !target_center_world.allFinite() || !leaf_center_world.allFinite()) {
    geometry.status = CriterionStatus::kNonFiniteInput;
    return geometry;
  }
  const Eigen::Vector3d camera_to_target = target_center_world - camera_center_world;
  const double d_m = camera_to_target.norm();
  // norm() of finite vectors can still overflow to +inf (coordinates near
  // 1e154 and beyond); that is not a scene, so it is reported as non-finite.
  if (!std::isfinite(d_m)) {
    geometry.status = CriterionStatus::kNonFiniteInput;
    return geometry;
  }
  if (d_m < kMinCameraDistance_m) {
    geometry.status = CriterionStatus::kCameraAtTarget;
    return geometry;
  }
  geometry.d_m = d_m;
  geometry.u_world = camera_to_target / d_m;
  const Eigen::Vector3d target_to_leaf = leaf_center_world - target_center_world;
  // L = (B - P)·u. The lateral part is taken by subtracting the axial part
  // from the vector itself rather than as sqrt(|P - B|² - L²), which loses
  // all precision for a leaf close to the axis: ΔL is exactly the quantity
  // compared against r_L at the near-axis boundary.
  geometry.L_m = -target_to_leaf.dot(geometry.u_world);
  geometry.delta_L_m = (target_to_leaf + geometry.L_m * geometry.u_world).norm();
  return geometry;
}

bool OnsetDistance(double L_m, double delta_L_m, double target_radius_m, double leaf_radius_m, double* d_star_m) {
  const double denominator = target_radius_m + leaf_radius_m - delta_L_m;
  if (!(denominator > 0.0)) return false;
  // Overflows to +inf only for a denominator near the smallest doubles, the
  // correct limit of d* as ΔL → r_B + r_L.
  *d_star_m = target_radius_m * L_m / denominator;
  return true;
}

SignResult EvaluateApproach(double d_m, double L_m, double delta_L_m, double target_radius_m, double leaf_radius_m) {
  if (!std::isfinite(d_m) || !std::isfinite(L_m) || !std::isfinite(delta_L_m) || !std::isfinite(target_radius_m) ||
      !std::isfinite(leaf_radius_m)) {
    return Invalid(CriterionStatus::kNonFiniteInput);
  }
  if (d_m < kMinCameraDistance_m) return Invalid(CriterionStatus::kCameraAtTarget);
  if (target_radius_m < 0.0 || leaf_radius_m < 0.0) {
    return Invalid(CriterionStatus::kNegativeRadius);
  }
  if (delta_L_m < 0.0) return Invalid(CriterionStatus::kNegativeOffset);

  SignResult result;
  result.status = CriterionStatus::kOk;
  result.has_d_star = false;
  result.d_star_m = kInfinity;
  result.sign = ApproachSign::kNone;
  result.occluded = false;

  // Strict inequalities: a leaf in the target plane or in the camera plane
  // touches the rays' end points only; the shadow homothety (ratio
  // d / (d - L)) is defined only strictly between them.
  if (!(L_m > 0.0 && L_m < d_m)) {
    result.regime = LeafRegime::kNotCandidate;
    return result;
  }

  result.has_d_star = OnsetDistance(L_m, delta_L_m, target_radius_m, leaf_radius_m, &result.d_star_m);
  if (!result.has_d_star) result.d_star_m = kInfinity;

  if (delta_L_m <= leaf_radius_m) {
    // The axis point lies in the closed leaf disk, so the ray to the target
    // centre is blocked at every distance: the shadow grows about a point
    // inside itself. Holds for r_B = 0 too (the target is then that point).
    result.regime = LeafRegime::kNearAxis;
    result.sign = ApproachSign::kHurts;
    result.occluded = true;
    return result;
  }
  if (result.has_d_star) {
    // r_L < ΔL < r_B + r_L. Occluded iff d > d*; at d = d* the shadow only
    // touches the open target's rim, so the target counts as clear there.
    // The sign is decided against the reported d_star_m itself so that
    // callers comparing d with d* never see a contradicting sign.
    result.regime = LeafRegime::kLateral;
    result.occluded = d_m > result.d_star_m;
    result.sign = result.occluded ? ApproachSign::kHelps : ApproachSign::kNone;
    return result;
  }
  result.regime = LeafRegime::kDistant;
  return result;
}

SignResult EvaluateLeaf(const LeafGeometry& geometry, double target_radius_m, double leaf_radius_m) {
  if (geometry.status != CriterionStatus::kOk) return Invalid(geometry.status);
  return EvaluateApproach(geometry.d_m, geometry.L_m, geometry.delta_L_m, target_radius_m, leaf_radius_m);
}

ApproachSign CombineLeafSigns(std::span<const ApproachSign> leaf_signs) {
  ApproachSign view_sign = ApproachSign::kNone;
  for (const ApproachSign sign : leaf_signs) {
    view_sign = CombineSigns(view_sign, sign);
    // No later leaf can undo a hurting one.
    if (view_sign == ApproachSign::kHurts) break;
  }
  return view_sign;
}

}  // namespace seereach
