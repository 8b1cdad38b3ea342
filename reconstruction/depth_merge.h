#pragma once
// Combines the depth estimates of leaves and bunches (depth_fusion.h) with
// the keypoint estimates of the bundle adjustment (objects.h) according to
// their uncertainties.

#include "reconstruction/depth_fusion.h"
#include "reconstruction/reconstruction_io.h"

namespace seereach {

struct DepthMergeSummary {
  int leaves_fused = 0;
  int bunches_fused = 0;
  int skipped_no_covariance = 0;  // a keypoint estimate without covariance keeps its values
};

// For every object present in both: the centre (3-vector) and radius
// (scalar) are combined by inverse-covariance weighting, the leaf normal
// likewise after aligning the depth normal's sign, then renormalised. The
// fused leaf covariance keeps the combined centre, normal and radius
// blocks; the keypoint estimate's cross-covariances between them are
// dropped (the two estimates' correlations are not known). The leaf-bunch
// cross-covariances of `may_occlude` follow the fused centres (depth
// estimates taken as independent of the keypoints): Cov(x_f, y) =
// S_f S_k^-1 Cov(x_k, y) on each side. Each object keeps its depth
// estimate and gets the flag "depth_fused".
DepthMergeSummary MergeDepthEstimates(const DepthFusionResult& depth, Reconstruction* reconstruction);

}  // namespace seereach
