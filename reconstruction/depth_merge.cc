#include "reconstruction/depth_merge.h"

#include <map>

namespace seereach {
namespace {

DepthEstimate ToEstimate(const DepthLeaf& l) {
  DepthEstimate d;
  d.centre = l.centre;
  d.centre_covariance = l.covariance.block<3, 3>(0, 0);
  d.normal = l.normal;
  d.radius_m = l.radius_m;
  d.radius_variance_m2 = l.covariance(6, 6);
  d.num_points = l.num_points;
  d.outline = l.outline;
  return d;
}

DepthEstimate ToEstimate(const DepthBunch& b) {
  DepthEstimate d;
  d.centre = b.centre;
  d.centre_covariance = b.centre_covariance;
  d.radius_m = b.radius_m;
  d.radius_variance_m2 = b.radius_variance_m2;
  d.num_points = b.num_points;
  return d;
}

}  // namespace

std::optional<NormalEstimate> CombineNormals(const NormalEstimate& a, const NormalEstimate& b) {
  const Eigen::Vector3d na = a.normal.normalized(), nb = b.normal.normalized();
  const double along = na.dot(nb);
  if (!(along > 1e-6)) return std::nullopt;
  Eigen::Matrix<double, 3, 2> basis;
  basis.col(0) = na.unitOrthogonal();
  basis.col(1) = na.cross(basis.col(0));
  // Tangent coordinates at a: a is 0, b is its central projection onto the
  // plane touching the sphere at a (exact direction, first-order covariance).
  const Eigen::Vector2d b_t = basis.transpose() * nb / along;
  const Eigen::Matrix2d cov_a = basis.transpose() * a.covariance * basis;
  const Eigen::Matrix2d cov_b = basis.transpose() * b.covariance * basis / (along * along);
  const Eigen::LLT<Eigen::Matrix2d> la(cov_a), lb(cov_b);
  if (la.info() != Eigen::Success || lb.info() != Eigen::Success) return std::nullopt;
  const Eigen::Matrix2d info_b = lb.solve(Eigen::Matrix2d::Identity());
  const Eigen::LLT<Eigen::Matrix2d> sum(la.solve(Eigen::Matrix2d::Identity()) + info_b);
  if (sum.info() != Eigen::Success) return std::nullopt;
  Eigen::Matrix2d cov = sum.solve(Eigen::Matrix2d::Identity());
  cov = 0.5 * (cov + cov.transpose());
  const Eigen::Vector2d x = cov * info_b * b_t;
  const Eigen::Vector3d raw = na + basis * x;
  NormalEstimate out;
  out.normal = raw.normalized();
  // Normalising maps the tangent point onto the sphere: J = (I - n n^T) / |raw|.
  const Eigen::Matrix<double, 3, 2> j =
      (Eigen::Matrix3d::Identity() - out.normal * out.normal.transpose()) * basis / raw.norm();
  out.covariance = j * cov * j.transpose();
  return out;
}

DepthMergeSummary MergeDepthEstimates(const DepthFusionResult& depth, Reconstruction* recon) {
  DepthMergeSummary summary;
  std::map<int64_t, const DepthLeaf*> leaves;
  std::map<int64_t, const DepthBunch*> bunches;
  for (const DepthLeaf& l : depth.leaves) leaves[l.instance_id] = &l;
  for (const DepthBunch& b : depth.bunches) bunches[b.instance_id] = &b;

  for (LeafDisk& leaf : recon->leaves) {
    auto it = leaves.find(leaf.instance_id);
    if (it == leaves.end()) continue;
    const DepthLeaf& d = *it->second;
    leaf.depth = ToEstimate(d);
    if (!leaf.covariance) {
      ++summary.skipped_no_covariance;
      continue;
    }
    const Matrix7d& k = *leaf.covariance;
    const auto centre = CombineEstimates(GaussianEstimate3{leaf.centre, k.block<3, 3>(0, 0)},
                                         GaussianEstimate3{d.centre, d.covariance.block<3, 3>(0, 0)});
    const Eigen::Vector3d depth_normal = d.normal.dot(leaf.normal) >= 0 ? d.normal : Eigen::Vector3d(-d.normal);
    const auto normal = CombineNormals(NormalEstimate{leaf.normal, k.block<3, 3>(3, 3)},
                                       NormalEstimate{depth_normal, d.covariance.block<3, 3>(3, 3)});
    const auto radius =
        CombineEstimates(GaussianEstimate1{leaf.radius_m, k(6, 6)}, GaussianEstimate1{d.radius_m, d.covariance(6, 6)});
    if (!centre || !normal || !radius) {
      ++summary.skipped_no_covariance;
      continue;
    }
    Matrix7d fused = Matrix7d::Zero();
    fused.block<3, 3>(0, 0) = centre->covariance;
    fused.block<3, 3>(3, 3) = normal->covariance;
    fused(6, 6) = radius->variance;
    // The fused centre is S (S_k^-1 x_k + S_d^-1 x_d); with the depth
    // estimate independent of the keypoints, its cross-covariance with a
    // bunch point y is S S_k^-1 Cov(x_k, y).
    const Eigen::Matrix3d gain = centre->covariance * k.block<3, 3>(0, 0).inverse();
    for (LeafOcclusion& o : leaf.may_occlude) {
      if (o.cross_covariance_cut_point) o.cross_covariance_cut_point = gain * *o.cross_covariance_cut_point;
      if (o.cross_covariance_centre) o.cross_covariance_centre = gain * *o.cross_covariance_centre;
    }
    leaf.centre = centre->mean;
    leaf.normal = normal->normal;
    leaf.radius_m = radius->mean;
    leaf.covariance = fused;
    leaf.flags.push_back("depth_fused");
    ++summary.leaves_fused;
  }

  std::map<int64_t, Eigen::Matrix3d> centre_gain;  // fused bunch centres: S S_k^-1
  for (BunchGeometry& bunch : recon->bunches) {
    auto it = bunches.find(bunch.instance_id);
    if (it == bunches.end()) continue;
    const DepthBunch& d = *it->second;
    bunch.depth = ToEstimate(d);
    if (!bunch.centre_covariance) {
      ++summary.skipped_no_covariance;
      continue;
    }
    const auto centre = CombineEstimates(GaussianEstimate3{bunch.centre, *bunch.centre_covariance},
                                         GaussianEstimate3{d.centre, d.centre_covariance});
    const auto radius = CombineEstimates(GaussianEstimate1{bunch.radius_m, bunch.radius_variance_m2},
                                         GaussianEstimate1{d.radius_m, d.radius_variance_m2});
    if (!centre || !radius) {
      ++summary.skipped_no_covariance;
      continue;
    }
    centre_gain[bunch.instance_id] = centre->covariance * bunch.centre_covariance->inverse();
    bunch.centre = centre->mean;
    bunch.centre_covariance = centre->covariance;
    bunch.radius_m = radius->mean;
    bunch.radius_variance_m2 = radius->variance;
    bunch.flags.push_back("depth_fused");
    ++summary.bunches_fused;
  }
  for (LeafDisk& leaf : recon->leaves) {
    for (LeafOcclusion& o : leaf.may_occlude) {
      const auto it = centre_gain.find(o.bunch_instance_id);
      if (it != centre_gain.end() && o.cross_covariance_centre) {
        o.cross_covariance_centre = *o.cross_covariance_centre * it->second.transpose();
      }
    }
  }
  return summary;
}

}  // namespace seereach
