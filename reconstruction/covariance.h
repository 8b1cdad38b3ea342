#pragma once
// Covariances of bundle-adjusted points and poses, from ceres::Covariance.
//
// The free poses of the bundle adjustment stay free here: the covariance is
// the inverse of the full Gauss-Newton information (reprojections and pose
// priors), so a point's 3x3 block is its marginal covariance including the
// uncertainty of the poses, not the covariance conditioned on the poses.
// Points that share free poses are correlated; groups of points (the
// keypoints of one bunch or leaf) get their joint covariance, which the
// object fits need.
//
// Small problems use DENSE_SVD, large ones SPARSE_QR (SuiteSparse). When
// the information is rank deficient the result falls back to the
// pseudo-inverse (DENSE_SVD dropping the null space), and says so; where no
// finite covariance exists the block is left empty, never NaN.

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/session.h"
#include "reconstruction/bundle_adjustment.h"

namespace seereach {

struct CovarianceOptions {
  // Problems with at most this many parameters use DENSE_SVD directly.
  int max_dense_parameters = 600;
  // The rank-deficient fallback (dense pseudo-inverse) is tried up to this
  // many parameters; beyond, the covariance is reported unavailable.
  int max_fallback_parameters = 3000;
  double min_reciprocal_condition_number = 1e-14;
  // More than one thread changes the last bits of the result with the
  // thread count; the triangulate stage keeps 1 and runs components in parallel.
  int num_threads = 1;

  bool IsValid(std::string* error) const;
};

struct CovarianceResult {
  bool success = false;
  bool rank_deficient = false;  // the pseudo-inverse was used
  std::string method;           // "dense_svd", "sparse_qr", "dense_svd_pseudo_inverse", "none"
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
