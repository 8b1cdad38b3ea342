#pragma once
// Covariances of bundle-adjusted points and poses.
//
// The free poses of the bundle adjustment stay free here: the covariance is
// the inverse of the full Gauss-Newton information H = J^T J + priors
// (reprojections and pose priors), so a point's 3x3 block is its marginal
// covariance including the uncertainty of the poses, not the covariance
// conditioned on the poses. Points that share free poses are correlated;
// groups of points (the keypoints of one bunch or leaf) get their joint
// covariance, which the object fits need.
//
// Two algorithms give the same numbers (to rounding):
//
// - kSchur (default). H is block-arrow structured: 3x3 point blocks and
//   6x6 pose blocks, a point coupled only to the poses that observe it. One
//   side is eliminated exactly, the one that leaves the smaller reduced
//   system: with points eliminated, R = H_yy - H_yx H_xx^-1 H_xy over the
//   poses; with poses eliminated, the same over the points. R is factored
//   once (sparse LDL^T, AMD ordering) and only the blocks of R^-1 on the
//   pattern of its factor are formed (Takahashi's selected inversion), which
//   covers every block needed: a kept block's covariance is R^-1's; an
//   eliminated block e with neighbours N(e) gets
//     Sigma_ee = H_ee^-1 + G_e R^-1[N(e), N(e)] G_e^T,  G_e = H_ee^-1 H_e,N(e),
//   and two eliminated blocks e, f (points of one object) get
//     Sigma_ef = G_e R^-1[N(e), N(f)] G_f^T.
//   The Jacobians are Ceres's own at the solution, after the robust loss's
//   correction, i.e. the Hessian approximation ceres::Covariance uses.
// - kCeres: ceres::Covariance on the whole problem (DENSE_SVD up to
//   max_dense_parameters, SPARSE_QR with SuiteSparse beyond). The reference
//   the Schur path is tested against; slow on large components.
//
// When the information is rank deficient the result falls back to the
// pseudo-inverse (of the reduced system for kSchur, of the whole
// information for kCeres; null space dropped) and says so; where no finite
// covariance exists the block is left empty, never NaN.

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/session.h"
#include "reconstruction/bundle_adjustment.h"

namespace seereach {

enum class CovarianceAlgorithm { kSchur, kCeres };
std::string CovarianceAlgorithmName(CovarianceAlgorithm algorithm);  // "schur", "ceres"
std::optional<CovarianceAlgorithm> CovarianceAlgorithmFromName(const std::string& name);

struct CovarianceOptions {
  CovarianceAlgorithm algorithm = CovarianceAlgorithm::kSchur;
  // kCeres: problems with at most this many parameters use DENSE_SVD.
  int max_dense_parameters = 600;
  // The rank-deficient fallback (dense pseudo-inverse) is tried up to this
  // many parameters (kCeres: all parameters; kSchur: the reduced system);
  // beyond, the covariance is reported unavailable.
  int max_fallback_parameters = 3000;
  // Below this ratio of the smallest to the largest eigenvalue (kCeres,
  // kSchur's eliminated blocks) or LDL^T pivot (kSchur's reduced system),
  // the information counts as rank deficient.
  double min_reciprocal_condition_number = 1e-14;
  // kSchur: threads for the column solves of entries off the factor's
  // pattern (each its own solve: the result is identical for any count).
  // kCeres: more than one thread changes the last bits of the result with
  // the thread count. The triangulate stage runs components in parallel and
  // gives a lone component all its threads, for kSchur only.
  int num_threads = 1;

  bool IsValid(std::string* error) const;
};

struct CovarianceResult {
  bool success = false;
  bool rank_deficient = false;  // the pseudo-inverse was used
  // "schur", "schur_pseudo_inverse", "dense_svd", "sparse_qr",
  // "dense_svd_pseudo_inverse", "none"
  std::string method;
  std::string message;
  std::vector<std::optional<Eigen::Matrix3d>> points;  // per BA point
  std::vector<std::optional<Eigen::MatrixXd>> groups;  // per group: 3k x 3k, in the group's order
  // Per BA view, free poses only: 6x6 over (rotation, centre) as a
  // world-frame left perturbation about the refined rotation and the
  // refined centre (the session's convention).
  std::vector<std::optional<Matrix6d>> poses;
};

CovarianceResult ComputeCovariances(BundleAdjuster* adjuster, const std::vector<std::vector<int>>& point_groups,
                                    const CovarianceOptions& options);

}  // namespace seereach
