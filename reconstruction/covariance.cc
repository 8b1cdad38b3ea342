#include "reconstruction/covariance.h"

#include <algorithm>
#include <cstdint>
#include <memory>
#include <set>
#include <unordered_map>
#include <utility>

#include <ceres/ceres.h>
#include <Eigen/Dense>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>

#include "core/parallel.h"

namespace seereach {

std::string CovarianceAlgorithmName(CovarianceAlgorithm algorithm) {
  return algorithm == CovarianceAlgorithm::kCeres ? "ceres" : "schur";
}

std::optional<CovarianceAlgorithm> CovarianceAlgorithmFromName(const std::string& name) {
  if (name == "schur") return CovarianceAlgorithm::kSchur;
  if (name == "ceres") return CovarianceAlgorithm::kCeres;
  return std::nullopt;
}

bool CovarianceOptions::IsValid(std::string* error) const {
  if (max_dense_parameters < 0 || max_fallback_parameters < 0) *error = "parameter limits must be non-negative";
  else if (!(min_reciprocal_condition_number > 0 && min_reciprocal_condition_number < 1))
    *error = "min_reciprocal_condition_number must be in (0, 1)";
  else if (num_threads < 1) *error = "num_threads must be positive";
  else return true;
  return false;
}

namespace {

using Matrix36d = Eigen::Matrix<double, 3, 6>;

// Which BA points have a residual (the others are not in the problem).
std::vector<bool> PointsInProblem(const BAProblem& input) {
  std::vector<bool> in_problem(input.points.size(), false);
  for (const BAObservation& o : input.observations) in_problem[o.point] = true;
  return in_problem;
}

// Pose covariance over (dtheta, centre) -> left perturbation about the
// refined rotation and the refined centre.
Matrix6d ToSessionConvention(const BundleAdjuster& adjuster, int view, const Matrix6d& block) {
  Matrix6d j = Matrix6d::Identity();
  j.topLeftCorner<3, 3>() = adjuster.RotationJacobian(view);
  const Matrix6d pose = j * block * j.transpose();
  return 0.5 * (pose + pose.transpose());
}

// ---------------------------------------------------------------- ceres

using BlockPair = std::pair<const double*, const double*>;

template <int R, int C>
std::optional<Eigen::Matrix<double, R, C>> GetBlock(const ceres::Covariance& covariance, const double* a,
                                                    const double* b) {
  Eigen::Matrix<double, R, C, Eigen::RowMajor> m;
  if (!covariance.GetCovarianceBlock(a, b, m.data())) return std::nullopt;
  if (!m.allFinite()) return std::nullopt;
  return Eigen::Matrix<double, R, C>(m);
}

CovarianceResult CeresCovariances(BundleAdjuster* adjuster, const std::vector<std::vector<int>>& point_groups,
                                  const CovarianceOptions& options) {
  const BAProblem& input = adjuster->input();
  const int num_points = static_cast<int>(input.points.size());
  const int num_views = static_cast<int>(input.views.size());
  CovarianceResult result;
  result.points.resize(num_points);
  result.groups.resize(point_groups.size());
  result.poses.resize(num_views);

  // Request every point's own block, the cross blocks within each group,
  // and the pose blocks.
  const std::vector<bool> in_problem = PointsInProblem(input);
  std::set<std::pair<int, int>> point_pairs;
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
    if (block) result.poses[v] = ToSessionConvention(*adjuster, v, *block);
  }
  return result;
}

// ---------------------------------------------------------------- schur

// The information H = J^T J + priors of the problem, by blocks: points
// (compact index over the points in the problem) and free poses (compact
// index over the free views), and the point-pose cross blocks.
struct Information {
  std::vector<Eigen::Matrix3d> point;
  std::vector<Matrix6d> pose;
  std::vector<std::vector<std::pair<int, Matrix36d>>> point_pose;  // per point, by ascending pose
};

// Evaluates every residual block's Jacobian at the current parameters, with
// the loss function's correction (what ceres::Covariance differentiates).
bool BuildInformation(BundleAdjuster* adjuster, const std::vector<int>& point_of_compact,
                      const std::vector<int>& pose_of_compact, Information* info, std::string* error) {
  const ceres::Problem& problem = *adjuster->problem();
  std::unordered_map<const double*, int> point_index, pose_index;
  for (size_t i = 0; i < point_of_compact.size(); ++i)
    point_index[adjuster->PointBlock(point_of_compact[i])] = static_cast<int>(i);
  for (size_t v = 0; v < pose_of_compact.size(); ++v)
    pose_index[adjuster->PoseBlock(pose_of_compact[v])] = static_cast<int>(v);
  info->point.assign(point_of_compact.size(), Eigen::Matrix3d::Zero());
  info->pose.assign(pose_of_compact.size(), Matrix6d::Zero());
  info->point_pose.assign(point_of_compact.size(), {});

  std::vector<ceres::ResidualBlockId> residual_blocks;
  problem.GetResidualBlocks(&residual_blocks);
  std::vector<double*> parameters;
  std::vector<double> residuals, jacobian_point, jacobian_pose;
  for (ceres::ResidualBlockId id : residual_blocks) {
    problem.GetParameterBlocksForResidualBlock(id, &parameters);
    const int rows = problem.GetCostFunctionForResidualBlock(id)->num_residuals();
    int point = -1, pose = -1;
    double* jacobians[2] = {nullptr, nullptr};
    residuals.resize(rows);
    jacobian_point.resize(3 * rows);
    jacobian_pose.resize(6 * rows);
    for (size_t b = 0; b < parameters.size(); ++b) {
      if (const auto it = point_index.find(parameters[b]); it != point_index.end()) {
        point = it->second;
        jacobians[b] = jacobian_point.data();
      } else if (const auto jt = pose_index.find(parameters[b]); jt != pose_index.end()) {
        pose = jt->second;
        jacobians[b] = jacobian_pose.data();
      } else {
        *error = "a residual depends on a parameter block that is neither a point nor a free pose";
        return false;
      }
    }
    double cost = 0;
    if (!problem.EvaluateResidualBlock(id, /*apply_loss_function=*/true, &cost, residuals.data(), jacobians)) {
      *error = "a residual could not be evaluated at the solution (a point behind a camera?)";
      return false;
    }
    using RowMajorX3 = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
    using RowMajorX6 = Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor>;
    const Eigen::Map<const RowMajorX3> jx(jacobian_point.data(), rows, 3);
    const Eigen::Map<const RowMajorX6> jy(jacobian_pose.data(), rows, 6);
    if (point >= 0) info->point[point] += jx.transpose() * jx;
    if (pose >= 0) info->pose[pose] += jy.transpose() * jy;
    if (point >= 0 && pose >= 0) info->point_pose[point].emplace_back(pose, jx.transpose() * jy);
  }
  for (auto& row : info->point_pose) {
    std::stable_sort(row.begin(), row.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    // A point seen twice through one pose: its blocks add up.
    std::vector<std::pair<int, Matrix36d>> merged;
    for (const auto& [v, block] : row) {
      if (!merged.empty() && merged.back().first == v) merged.back().second += block;
      else merged.emplace_back(v, block);
    }
    row = std::move(merged);
  }
  return true;
}

// Inverse of a symmetric block; false when it is not positive definite
// within `min_rcond` (ratio of its extreme eigenvalues).
template <int N>
bool InvertSymmetric(const Eigen::Matrix<double, N, N>& m, double min_rcond, Eigen::Matrix<double, N, N>* inverse) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, N, N>> eig(m);
  const auto& values = eig.eigenvalues();
  if (eig.info() != Eigen::Success || !(values(N - 1) > 0) || !(values(0) > min_rcond * values(N - 1))) return false;
  *inverse = eig.eigenvectors() * values.cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
  return inverse->allFinite();
}

// The inverse of the reduced system, entry by entry: Takahashi's selected
// inversion on the pattern of the sparse LDL^T factor, an exact solve for
// the (rare) entries outside it; or, when the system is rank deficient,
// the dense pseudo-inverse.
class ReducedInverse {
 public:
  // Returns false when the system is singular and larger than
  // `max_dense` (then nothing is available).
  bool Compute(const Eigen::SparseMatrix<double>& lower, double min_rcond, int max_dense) {
    const int n = static_cast<int>(lower.rows());
    if (n == 0) return true;
    ldlt_.compute(lower);
    bool factored = ldlt_.info() == Eigen::Success;
    if (factored) {
      const Eigen::VectorXd& d = ldlt_.vectorD();
      factored = d.allFinite() && d.minCoeff() > min_rcond * d.maxCoeff();
    }
    if (factored) {
      SelectedInversion();
      return true;
    }
    pseudo_inverse_ = true;
    if (n > max_dense) return false;
    // The eigensolver reads the lower triangle only.
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(lower.toDense());
    if (eig.info() != Eigen::Success) return false;
    const Eigen::VectorXd& values = eig.eigenvalues();
    const double floor = min_rcond * std::max(values.maxCoeff(), 0.0);
    Eigen::VectorXd inverse_values(n);
    for (int i = 0; i < n; ++i) inverse_values(i) = values(i) > floor && values(i) > 0 ? 1.0 / values(i) : 0.0;
    dense_ = eig.eigenvectors() * inverse_values.asDiagonal() * eig.eigenvectors().transpose();
    return dense_.allFinite();
  }

  bool pseudo_inverse() const { return pseudo_inverse_; }

  // Whether (r, c) of the inverse needs a column solve (is off the factor's pattern).
  bool NeedsSolve(int r, int c) const {
    if (pseudo_inverse_) return false;
    const int i = perm_[r], j = perm_[c];
    return i != j && Find(std::max(i, j), std::min(i, j)) == nullptr;
  }

  // Solves for the given columns ahead of operator(), `threads` at a time:
  // each column is its own solve, so the values do not depend on `threads`.
  void SolveColumns(std::vector<int> columns, int threads) {
    std::sort(columns.begin(), columns.end());
    columns.erase(std::unique(columns.begin(), columns.end()), columns.end());
    std::erase_if(columns, [&](int c) { return columns_.count(c) > 0; });
    std::vector<Eigen::VectorXd> solved(columns.size());
    const int n = static_cast<int>(z_diag_.size());
    ParallelFor(static_cast<int>(columns.size()), threads, [&](int i) {
      Eigen::VectorXd unit = Eigen::VectorXd::Zero(n);
      unit(columns[i]) = 1.0;
      solved[i] = ldlt_.solve(unit);
    });
    for (size_t i = 0; i < columns.size(); ++i) columns_.emplace(columns[i], std::move(solved[i]));
  }

  double operator()(int r, int c) {
    if (pseudo_inverse_) return dense_(r, c);
    const int i = perm_[r], j = perm_[c];
    if (i == j) return z_diag_[i];
    if (const double* z = Find(std::max(i, j), std::min(i, j))) return *z;
    auto it = columns_.find(c);
    if (it == columns_.end()) {
      Eigen::VectorXd unit = Eigen::VectorXd::Zero(static_cast<int>(z_diag_.size()));
      unit(c) = 1.0;
      it = columns_.emplace(c, ldlt_.solve(unit)).first;
    }
    return it->second(r);
  }

 private:
  using Ldlt = Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::AMDOrdering<int>>;

  // Z = (P A P^T)^-1 on the pattern of L, from the last column back:
  //   Z_ij = -sum_{k in L_:j} L_kj Z_ik  (i in L_:j),
  //   Z_jj = 1/D_j - sum_{k in L_:j} L_kj Z_kj.
  // Every Z_ik needed (i, k in the pattern of column j) lies in the
  // pattern of column min(i, k) > j, already computed: walking that column
  // against a scatter of column j's rows visits each pair once.
  void SelectedInversion() {
    const auto& l = ldlt_.matrixL().nestedExpression();
    const int n = static_cast<int>(l.rows());
    outer_ = l.outerIndexPtr();
    inner_ = l.innerIndexPtr();
    const double* lx = l.valuePtr();
    z_.assign(outer_[n], 0.0);
    z_diag_.assign(n, 0.0);
    const Eigen::VectorXd& d = ldlt_.vectorD();
    const auto& indices = ldlt_.permutationP().indices();
    perm_.assign(indices.data(), indices.data() + n);
    std::vector<int> position(n, -1);  // row -> offset in the current column
    std::vector<double> sum;
    for (int j = n - 1; j >= 0; --j) {
      const int begin = outer_[j], end = outer_[j + 1];
      sum.assign(end - begin, 0.0);
      for (int p = begin; p < end; ++p) position[inner_[p]] = p - begin;
      for (int q = begin; q < end; ++q) {
        const int k = inner_[q];
        const double lkj = lx[q];
        double& sum_k = sum[q - begin];
        sum_k += z_diag_[k] * lkj;
        for (int r = outer_[k]; r < outer_[k + 1]; ++r) {
          const int offset = position[inner_[r]];
          if (offset < 0) continue;
          // Row i = inner_[r] > k of column j: Z_ik L_kj for row i, Z_ki L_ij for row k.
          sum[offset] += z_[r] * lkj;
          sum_k += z_[r] * lx[begin + offset];
        }
      }
      double diag = 1.0 / d(j);
      for (int p = begin; p < end; ++p) {
        z_[p] = -sum[p - begin];
        diag -= lx[p] * z_[p];
        position[inner_[p]] = -1;
      }
      z_diag_[j] = diag;
    }
  }

  // Z(i, j), i > j, when (i, j) is in the pattern of L.
  const double* Find(int i, int j) const {
    const int* begin = inner_ + outer_[j];
    const int* end = inner_ + outer_[j + 1];
    const int* it = std::lower_bound(begin, end, i);
    return it != end && *it == i ? &z_[it - inner_] : nullptr;
  }

  Ldlt ldlt_;
  const int* outer_ = nullptr;
  const int* inner_ = nullptr;
  std::vector<double> z_, z_diag_;
  std::vector<int> perm_;
  std::unordered_map<int, Eigen::VectorXd> columns_;
  bool pseudo_inverse_ = false;
  Eigen::MatrixXd dense_;
};

// The arrow system with blocks of size E eliminated and of size K kept.
template <int E, int K>
struct Arrow {
  using MatE = Eigen::Matrix<double, E, E>;
  using MatK = Eigen::Matrix<double, K, K>;
  using MatEK = Eigen::Matrix<double, E, K>;
  std::vector<MatE> ee;
  std::vector<MatK> kk;
  std::vector<std::vector<std::pair<int, MatEK>>> ek;  // per eliminated block, by ascending kept block
};

struct ArrowCovariance {
  bool available = false;
  bool pseudo_inverse = false;
  std::string message;
  std::vector<Eigen::MatrixXd> eliminated;        // per eliminated block
  std::vector<Eigen::MatrixXd> kept;              // per kept block
  std::vector<Eigen::MatrixXd> eliminated_pairs;  // per requested pair (e, f), Sigma_ef
  std::vector<Eigen::MatrixXd> kept_pairs;        // per requested pair (k, l), Sigma_kl
};

// Returns nullopt when an eliminated block is singular (the other side
// must be eliminated instead).
template <int E, int K>
std::optional<ArrowCovariance> SolveArrow(const Arrow<E, K>& arrow,
                                          const std::vector<std::pair<int, int>>& eliminated_pairs,
                                          const std::vector<std::pair<int, int>>& kept_pairs,
                                          const CovarianceOptions& options) {
  using MatE = typename Arrow<E, K>::MatE;
  using MatK = typename Arrow<E, K>::MatK;
  using MatEK = typename Arrow<E, K>::MatEK;
  const double min_rcond = options.min_reciprocal_condition_number;
  const int ne = static_cast<int>(arrow.ee.size());
  const int nk = static_cast<int>(arrow.kk.size());

  // G_e = H_ee^-1 H_e,N(e) and the reduced system R = H_kk - sum_e H_ke G_e.
  std::vector<MatE> ee_inverse(ne);
  std::vector<std::vector<MatEK>> gain(ne);
  std::vector<MatK> r_diag = arrow.kk;
  std::unordered_map<int64_t, int> pair_index;  // k * nk + l (k < l) -> R block
  std::vector<std::pair<int, int>> r_pairs;
  std::vector<MatK> r_off;  // R_kl, k < l
  auto index_of = [&](int k, int l) {
    const auto [it, inserted] = pair_index.emplace(static_cast<int64_t>(k) * nk + l, static_cast<int>(r_pairs.size()));
    if (inserted) {
      r_pairs.emplace_back(k, l);
      r_off.push_back(MatK::Zero());
    }
    return it->second;
  };
  for (int e = 0; e < ne; ++e) {
    if (!InvertSymmetric<E>(arrow.ee[e], min_rcond, &ee_inverse[e])) return std::nullopt;
    const auto& row = arrow.ek[e];
    gain[e].reserve(row.size());
    for (const auto& [k, h] : row) gain[e].push_back(ee_inverse[e] * h);
    for (size_t a = 0; a < row.size(); ++a) {
      const auto& ha = row[a].second;
      r_diag[row[a].first].noalias() -= ha.transpose() * gain[e][a];
      for (size_t b = a + 1; b < row.size(); ++b) {
        r_off[index_of(row[a].first, row[b].first)].noalias() -= ha.transpose() * gain[e][b];
      }
    }
  }

  ArrowCovariance out;
  ReducedInverse inverse;
  {
    std::vector<Eigen::Triplet<double>> triplets;
    triplets.reserve(static_cast<size_t>(nk) * K * (K + 1) / 2 + r_pairs.size() * K * K);
    for (int k = 0; k < nk; ++k) {
      for (int b = 0; b < K; ++b)
        for (int a = b; a < K; ++a) triplets.emplace_back(K * k + a, K * k + b, r_diag[k](a, b));
    }
    for (size_t p = 0; p < r_pairs.size(); ++p) {
      const auto [k, l] = r_pairs[p];  // R_lk = R_kl^T lies in the lower triangle
      for (int a = 0; a < K; ++a)
        for (int b = 0; b < K; ++b) triplets.emplace_back(K * l + a, K * k + b, r_off[p](b, a));
    }
    Eigen::SparseMatrix<double> lower(K * nk, K * nk);
    lower.setFromTriplets(triplets.begin(), triplets.end());
    const bool ok = inverse.Compute(lower, min_rcond, options.max_fallback_parameters);
    out.pseudo_inverse = inverse.pseudo_inverse();
    if (!ok) {
      out.message = "the information matrix is rank deficient and its reduced system (" + std::to_string(K * nk) +
                    " parameters) is too large for the dense pseudo-inverse";
      return out;
    }
  }
  auto scalar_block = [&](int k, int l) {
    MatK m;
    for (int a = 0; a < K; ++a)
      for (int b = 0; b < K; ++b) m(a, b) = inverse(K * k + a, K * l + b);
    return m;
  };

  out.kept.resize(nk);
  std::vector<MatK> kept_sigma(nk);
  for (int k = 0; k < nk; ++k) kept_sigma[k] = scalar_block(k, k);
  std::vector<MatK> sigma_off(r_pairs.size());
  for (size_t p = 0; p < r_pairs.size(); ++p) sigma_off[p] = scalar_block(r_pairs[p].first, r_pairs[p].second);
  // Sigma_kl by blocks: R's pattern (every neighbour pair of one eliminated
  // block) is at hand, other pairs are formed once.
  std::unordered_map<int64_t, MatK> other;
  auto sigma_kk = [&](int k, int l) -> MatK {
    if (k == l) return kept_sigma[k];
    const int lo = std::min(k, l), hi = std::max(k, l);
    const int64_t key = static_cast<int64_t>(lo) * nk + hi;
    const MatK* block = nullptr;
    if (const auto it = pair_index.find(key); it != pair_index.end()) {
      block = &sigma_off[it->second];
    } else {
      auto jt = other.find(key);
      if (jt == other.end()) jt = other.emplace(key, scalar_block(lo, hi)).first;
      block = &jt->second;
    }
    return k < l ? *block : MatK(block->transpose());
  };

  // The blocks off R's pattern that the pairs below need, and among their
  // entries those off the factor's pattern: solved for in one parallel batch.
  {
    std::vector<int> columns;
    auto want = [&](int k, int l) {
      const int lo = std::min(k, l), hi = std::max(k, l);
      if (lo == hi || pair_index.count(static_cast<int64_t>(lo) * nk + hi)) return;
      for (int a = 0; a < K; ++a)
        for (int b = 0; b < K; ++b)
          if (inverse.NeedsSolve(K * lo + a, K * hi + b)) columns.push_back(K * hi + b);
    };
    for (const auto& [e, f] : eliminated_pairs) {
      for (const auto& [k, hk] : arrow.ek[e])
        for (const auto& [l, hl] : arrow.ek[f]) want(k, l);
    }
    for (const auto& [k, l] : kept_pairs) want(k, l);
    inverse.SolveColumns(std::move(columns), options.num_threads);
  }

  out.eliminated.resize(ne);
  for (int e = 0; e < ne; ++e) {
    const auto& row = arrow.ek[e];
    MatE sigma = ee_inverse[e];
    for (size_t a = 0; a < row.size(); ++a) {
      Eigen::Matrix<double, K, E> t = Eigen::Matrix<double, K, E>::Zero();
      for (size_t b = 0; b < row.size(); ++b)
        t.noalias() += sigma_kk(row[a].first, row[b].first) * gain[e][b].transpose();
      sigma.noalias() += gain[e][a] * t;
    }
    out.eliminated[e] = 0.5 * (sigma + sigma.transpose());
  }
  for (int k = 0; k < nk; ++k) out.kept[k] = kept_sigma[k];
  for (const auto& [e, f] : eliminated_pairs) {
    MatE sigma = e == f ? ee_inverse[e] : MatE::Zero();
    const auto& row_e = arrow.ek[e];
    const auto& row_f = arrow.ek[f];
    for (size_t a = 0; a < row_e.size(); ++a) {
      Eigen::Matrix<double, K, E> t = Eigen::Matrix<double, K, E>::Zero();
      for (size_t b = 0; b < row_f.size(); ++b)
        t.noalias() += sigma_kk(row_e[a].first, row_f[b].first) * gain[f][b].transpose();
      sigma.noalias() += gain[e][a] * t;
    }
    out.eliminated_pairs.push_back(sigma);
  }
  for (const auto& [k, l] : kept_pairs) out.kept_pairs.push_back(sigma_kk(k, l));
  out.available = true;
  return out;
}

CovarianceResult SchurCovariances(BundleAdjuster* adjuster, const std::vector<std::vector<int>>& point_groups,
                                  const CovarianceOptions& options) {
  const BAProblem& input = adjuster->input();
  const int num_points = static_cast<int>(input.points.size());
  const int num_views = static_cast<int>(input.views.size());
  CovarianceResult result;
  result.points.resize(num_points);
  result.groups.resize(point_groups.size());
  result.poses.resize(num_views);

  const std::vector<bool> in_problem = PointsInProblem(input);
  std::vector<int> compact_point(num_points, -1), point_of_compact, pose_of_compact;
  for (int i = 0; i < num_points; ++i) {
    if (!in_problem[i]) continue;
    compact_point[i] = static_cast<int>(point_of_compact.size());
    point_of_compact.push_back(i);
  }
  for (int v = 0; v < num_views; ++v) {
    if (adjuster->PoseIsFree(v)) pose_of_compact.push_back(v);
  }
  const int m = static_cast<int>(point_of_compact.size());
  const int n = static_cast<int>(pose_of_compact.size());
  if (m == 0 && n == 0) {
    result.success = true;
    result.method = "none";
    return result;
  }
  Information info;
  if (!BuildInformation(adjuster, point_of_compact, pose_of_compact, &info, &result.message)) {
    result.method = "none";
    return result;
  }

  // Cross blocks wanted: pairs of distinct points of one group, as compact indices.
  std::vector<std::pair<int, int>> point_pairs;
  for (const auto& group : point_groups) {
    for (size_t a = 0; a < group.size(); ++a) {
      for (size_t b = a + 1; b < group.size(); ++b) {
        if (in_problem[group[a]] && in_problem[group[b]])
          point_pairs.emplace_back(compact_point[group[a]], compact_point[group[b]]);
      }
    }
  }

  // Eliminate the points: reduced system over the poses.
  auto eliminate_points = [&]() -> std::optional<ArrowCovariance> {
    Arrow<3, 6> arrow{info.point, info.pose, info.point_pose};
    return SolveArrow<3, 6>(arrow, point_pairs, {}, options);
  };
  // Eliminate the poses: reduced system over the points.
  auto eliminate_poses = [&]() -> std::optional<ArrowCovariance> {
    Arrow<6, 3> arrow{info.pose, info.point, {}};
    arrow.ek.resize(n);
    for (int i = 0; i < m; ++i) {
      for (const auto& [v, h] : info.point_pose[i]) arrow.ek[v].emplace_back(i, h.transpose());
    }
    return SolveArrow<6, 3>(arrow, {}, point_pairs, options);
  };
  // The smaller reduced system first; the other when a block to eliminate
  // is singular (a point whose own views leave a direction free).
  const bool points_first = n == 0 || 6 * n < 3 * m;
  std::optional<ArrowCovariance> solved = points_first ? eliminate_points() : eliminate_poses();
  bool eliminated_points = points_first;
  if (!solved) {
    solved = points_first ? eliminate_poses() : eliminate_points();
    eliminated_points = !points_first;
  }
  if (!solved) {
    result.method = "none";
    result.message = "no block of the information can be eliminated (singular point and pose blocks)";
    return result;
  }
  result.rank_deficient = solved->pseudo_inverse;
  if (!solved->available) {
    result.method = "none";
    result.message = solved->message;
    return result;
  }
  const std::vector<Eigen::MatrixXd>& points = eliminated_points ? solved->eliminated : solved->kept;
  const std::vector<Eigen::MatrixXd>& poses = eliminated_points ? solved->kept : solved->eliminated;
  const std::vector<Eigen::MatrixXd>& pairs = eliminated_points ? solved->eliminated_pairs : solved->kept_pairs;

  result.success = true;
  result.method = result.rank_deficient ? "schur_pseudo_inverse" : "schur";
  if (result.rank_deficient) result.message = "rank-deficient information: pseudo-inverse, null space dropped";
  auto finite = [](const Eigen::MatrixXd& x) { return x.allFinite(); };
  for (int c = 0; c < m; ++c) {
    if (finite(points[c])) result.points[point_of_compact[c]] = Eigen::Matrix3d(points[c]);
  }
  for (int c = 0; c < n; ++c) {
    if (finite(poses[c]))
      result.poses[pose_of_compact[c]] = ToSessionConvention(*adjuster, pose_of_compact[c], poses[c]);
  }
  size_t next_pair = 0;
  for (size_t g = 0; g < point_groups.size(); ++g) {
    const auto& group = point_groups[g];
    const int k = static_cast<int>(group.size());
    const bool all_in = std::all_of(group.begin(), group.end(), [&](int p) { return in_problem[p]; });
    Eigen::MatrixXd joint(3 * k, 3 * k);
    bool ok = all_in;
    for (int a = 0; a < k; ++a) {
      if (all_in) ok = ok && result.points[group[a]].has_value();
      if (ok) joint.block<3, 3>(3 * a, 3 * a) = *result.points[group[a]];
      for (int b = a + 1; b < k; ++b) {
        if (!in_problem[group[a]] || !in_problem[group[b]]) continue;
        const Eigen::MatrixXd& block = pairs[next_pair++];
        ok = ok && finite(block);
        if (!ok) continue;
        joint.block<3, 3>(3 * a, 3 * b) = block;
        joint.block<3, 3>(3 * b, 3 * a) = block.transpose();
      }
    }
    if (ok) result.groups[g] = joint;
  }
  return result;
}

}  // namespace

CovarianceResult ComputeCovariances(BundleAdjuster* adjuster, const std::vector<std::vector<int>>& point_groups,
                                    const CovarianceOptions& options) {
  return options.algorithm == CovarianceAlgorithm::kCeres ? CeresCovariances(adjuster, point_groups, options)
                                                          : SchurCovariances(adjuster, point_groups, options);
}

}  // namespace seereach
