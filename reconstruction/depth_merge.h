#pragma once
// Combines the depth estimates of leaves and bunches (depth_fusion.h) with
// the keypoint estimates of the bundle adjustment (objects.h) according to
// their uncertainties.

#include <optional>

#include <Eigen/Core>

#include "reconstruction/depth_fusion.h"
#include "reconstruction/reconstruction_io.h"

namespace seereach {

struct DepthMergeSummary {
  int leaves_fused = 0;
  int bunches_fused = 0;
  int skipped_no_covariance = 0;  // a keypoint estimate without covariance keeps its values
};

// Two independent estimates of one unit normal with covariances tangent to
// it (rank 2), combined by inverse-covariance weighting in the tangent
// plane of `a` (b is taken there by central projection): combining the
// 3-vectors directly would divide by their near-zero radial variances, and
// two such near-singular estimates can then fuse to a normal far from both.
// Returns the unit fused normal and its (tangent, rank 2) covariance;
// nullopt when the normals are 90 degrees or more apart or a tangent
// covariance is not positive definite.
struct NormalEstimate {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
};
std::optional<NormalEstimate> CombineNormals(const NormalEstimate& a, const NormalEstimate& b);

// For every object present in both: the centre (3-vector) and radius
// (scalar) are combined by inverse-covariance weighting, the leaf normal
// with CombineNormals after aligning the depth normal's sign. The
// fused leaf covariance keeps the combined centre, normal and radius
// blocks; the keypoint estimate's cross-covariances between them are
// dropped (the two estimates' correlations are not known). The leaf-bunch
// cross-covariances of `may_occlude` follow the fused centres (depth
// estimates taken as independent of the keypoints): Cov(x_f, y) =
// S_f S_k^-1 Cov(x_k, y) on each side. Each object keeps its depth
// estimate and gets the flag "depth_fused".
DepthMergeSummary MergeDepthEstimates(const DepthFusionResult& depth, Reconstruction* reconstruction);

}  // namespace seereach
