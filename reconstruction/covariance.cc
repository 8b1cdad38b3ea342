#include "reconstruction/covariance.h"

#include <algorithm>
#include <set>
#include <utility>

#include <ceres/ceres.h>

namespace seereach {

bool CovarianceOptions::IsValid(std::string* error) const {
  if (max_dense_parameters < 0 || max_fallback_parameters < 0) *error = "parameter limits must be non-negative";
  else if (!(min_reciprocal_condition_number > 0 && min_reciprocal_condition_number < 1)) *error = "min_reciprocal_condition_number must be in (0, 1)";
  else if (num_threads < 1) *error = "num_threads must be positive";
  else return true;
  return false;
}

namespace {

using BlockPair = std::pair<const double*, const double*>;

template <int R, int C>
std::optional<Eigen::Matrix<double, R, C>> GetBlock(const ceres::Covariance& covariance, const double* a,
                                                    const double* b) {
  Eigen::Matrix<double, R, C, Eigen::RowMajor> m;
  if (!covariance.GetCovarianceBlock(a, b, m.data())) return std::nullopt;
  if (!m.allFinite()) return std::nullopt;
  return Eigen::Matrix<double, R, C>(m);
}

}  // namespace

CovarianceResult ComputeCovariances(BundleAdjuster* adjuster, const std::vector<std::vector<int>>& point_groups,
                                    const CovarianceOptions& options) {
  const BAProblem& input = adjuster->input();
  const int num_points = static_cast<int>(input.points.size());
  const int num_views = static_cast<int>(input.views.size());
  CovarianceResult result;
  result.points.resize(num_points);
  result.groups.resize(point_groups.size());
  result.poses.resize(num_views);

  // Every point with a residual is in the problem; request its own block,
  // the cross blocks within each group, and the pose blocks.
  std::set<std::pair<int, int>> point_pairs;
  std::vector<bool> in_problem(num_points, false);
  for (const BAObservation& o : input.observations) in_problem[o.point] = true;
  for (int i = 0; i < num_points; ++i) {
    if (in_problem[i]) point_pairs.emplace(i, i);
  }
  for (const auto& group : point_groups) {
    for (size_t a = 0; a < group.size(); ++a) {
      for (size_t b = a; b < group.size(); ++b) {
        if (in_problem[group[a]] && in_problem[group[b]]) {
          point_pairs.emplace(std::min(group[a], group[b]), std::max(group[a], group[b]));
        }
      }
    }
  }
  std::vector<BlockPair> blocks;
  for (const auto& [a, b] : point_pairs) blocks.emplace_back(adjuster->PointBlock(a), adjuster->PointBlock(b));
  int num_parameters = 3 * static_cast<int>(std::count(in_problem.begin(), in_problem.end(), true));
  for (int v = 0; v < num_views; ++v) {
    if (!adjuster->PoseIsFree(v)) continue;
    num_parameters += 6;
    blocks.emplace_back(adjuster->PoseBlock(v), adjuster->PoseBlock(v));
  }
  if (blocks.empty()) {
    result.success = true;
    result.method = "none";
    return result;
  }

  ceres::Covariance::Options base;
  base.num_threads = options.num_threads;
  base.min_reciprocal_condition_number = options.min_reciprocal_condition_number;
  base.apply_loss_function = true;
  auto attempt = [&](ceres::CovarianceAlgorithmType type, int null_space_rank) {
    ceres::Covariance::Options o = base;
    o.algorithm_type = type;
    o.null_space_rank = null_space_rank;
    if (type == ceres::SPARSE_QR) o.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
    auto covariance = std::make_unique<ceres::Covariance>(o);
    if (!covariance->Compute(blocks, adjuster->problem())) covariance.reset();
    return covariance;
  };

  std::unique_ptr<ceres::Covariance> covariance;
  if (num_parameters <= options.max_dense_parameters) {
    covariance = attempt(ceres::DENSE_SVD, 0);
    result.method = "dense_svd";
  } else {
    covariance = attempt(ceres::SPARSE_QR, 0);
    result.method = "sparse_qr";
  }
  if (!covariance) {
    result.rank_deficient = true;
    if (num_parameters <= options.max_fallback_parameters) {
      covariance = attempt(ceres::DENSE_SVD, -1);
      result.method = "dense_svd_pseudo_inverse";
    }
  }
  if (!covariance) {
    result.method = "none";
    result.message = "the information matrix is rank deficient and too large (" + std::to_string(num_parameters) +
                     " parameters) for the dense pseudo-inverse";
    return result;
  }
  result.success = true;
  if (result.rank_deficient) {
    result.message = "rank-deficient information: pseudo-inverse, null space dropped";
  }

  for (int i = 0; i < num_points; ++i) {
    if (!in_problem[i]) continue;
    result.points[i] = GetBlock<3, 3>(*covariance, adjuster->PointBlock(i), adjuster->PointBlock(i));
  }
  for (size_t g = 0; g < point_groups.size(); ++g) {
    const auto& group = point_groups[g];
    const int k = static_cast<int>(group.size());
    Eigen::MatrixXd joint(3 * k, 3 * k);
    bool ok = true;
    for (int a = 0; a < k && ok; ++a) {
      for (int b = a; b < k && ok; ++b) {
        if (!in_problem[group[a]] || !in_problem[group[b]]) {
          ok = false;
          break;
        }
        const auto block = GetBlock<3, 3>(*covariance, adjuster->PointBlock(group[a]), adjuster->PointBlock(group[b]));
        if (!block) {
          ok = false;
          break;
        }
        joint.block<3, 3>(3 * a, 3 * b) = *block;
        joint.block<3, 3>(3 * b, 3 * a) = block->transpose();
      }
    }
    if (ok) result.groups[g] = joint;
  }
  for (int v = 0; v < num_views; ++v) {
    if (!adjuster->PoseIsFree(v)) continue;
    const auto block = GetBlock<6, 6>(*covariance, adjuster->PoseBlock(v), adjuster->PoseBlock(v));
    if (!block) continue;
    // dtheta -> left perturbation about the refined rotation.
    Matrix6d j = Matrix6d::Identity();
    j.topLeftCorner<3, 3>() = adjuster->RotationJacobian(v);
    const Matrix6d pose = j * *block * j.transpose();
    result.poses[v] = 0.5 * (pose + pose.transpose());
  }
  return result;
}

}  // namespace seereach
