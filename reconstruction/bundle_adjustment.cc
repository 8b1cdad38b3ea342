#include "reconstruction/bundle_adjustment.h"

#include <algorithm>
#include <cmath>

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <Eigen/Dense>

#include "core/camera_model.h"
#include "core/math.h"

namespace seereach {

std::string RobustLossName(RobustLoss loss) {
  switch (loss) {
    case RobustLoss::kNone: return "none";
    case RobustLoss::kHuber: return "huber";
    case RobustLoss::kCauchy: return "cauchy";
    case RobustLoss::kSoftL1: return "soft_l1";
  }
  return "none";
}

std::optional<RobustLoss> RobustLossFromName(const std::string& name) {
  if (name == "none") return RobustLoss::kNone;
  if (name == "huber") return RobustLoss::kHuber;
  if (name == "cauchy") return RobustLoss::kCauchy;
  if (name == "soft_l1") return RobustLoss::kSoftL1;
  return std::nullopt;
}

bool BundleAdjustmentOptions::IsValid(std::string* error) const {
  if (!(loss_scale > 0 && std::isfinite(loss_scale))) *error = "loss_scale must be positive";
  else if (max_num_iterations < 1) *error = "max_num_iterations must be positive";
  else if (!(function_tolerance >= 0 && gradient_tolerance >= 0 && parameter_tolerance >= 0))
    *error = "tolerances must be non-negative";
  else if (dense_schur_max_poses < 0) *error = "dense_schur_max_poses must be non-negative";
  else if (sparse_schur_max_poses < dense_schur_max_poses)
    *error = "sparse_schur_max_poses must be at least dense_schur_max_poses";
  else if (num_threads < 1) *error = "num_threads must be positive";
  else return true;
  return false;
}

void BundleAdjustmentSummary::Accumulate(const BundleAdjustmentSummary& other) {
  initial_cost += other.initial_cost;
  final_cost += other.final_cost;
  num_iterations = std::max(num_iterations, other.num_iterations);
  // The worst outcome wins: one unusable component makes the whole unusable.
  if (!other.usable || termination.empty()) {
    termination = other.termination;
    message = other.message;
  }
  usable = (num_problems == 0 ? other.usable : usable && other.usable);
  time_s += other.time_s;
  num_points += other.num_points;
  num_free_poses += other.num_free_poses;
  num_fixed_poses += other.num_fixed_poses;
  num_observations += other.num_observations;
  num_problems += other.num_problems;
  if (linear_solver.empty()) linear_solver = other.linear_solver;
  else if (linear_solver != other.linear_solver && other.linear_solver != "none" &&
           linear_solver.find(other.linear_solver) == std::string::npos) {
    linear_solver += "+" + other.linear_solver;
  }
}

std::string BundleAdjustmentSummary::ToText() const {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "BA: %d problem(s), %d points, %d free + %d fixed poses, %d observations, "
                "cost %.6g -> %.6g, %d iterations, %s (%s), %.3f s",
                num_problems, num_points, num_free_poses, num_fixed_poses, num_observations, initial_cost, final_cost,
                num_iterations, termination.c_str(), linear_solver.c_str(), time_s);
  return buf;
}

std::optional<Matrix6d> PoseWhitening(const Matrix6d& covariance) {
  if (!covariance.allFinite()) return std::nullopt;
  const Matrix6d sym = 0.5 * (covariance + covariance.transpose());
  Eigen::SelfAdjointEigenSolver<Matrix6d> eig(sym);
  const Eigen::Matrix<double, 6, 1> values = eig.eigenvalues();
  const double max_value = values.maxCoeff();
  if (!(max_value > 0)) return std::nullopt;
  const double floor = std::max(1e-12 * max_value, 1e-24);
  Matrix6d w;
  for (int i = 0; i < 6; ++i) w.row(i) = eig.eigenvectors().col(i).transpose() / std::sqrt(std::max(values(i), floor));
  return w;
}

namespace {

template <typename T>
bool ProjectAndWhiten(const Camera& camera, const T* point_cam, const Eigen::Vector2d& pixel, double inv_sigma,
                      T* residual) {
  T px[2];
  if (!ProjectCamPoint(camera, point_cam, px)) return false;
  residual[0] = (px[0] - T(pixel.x())) * T(inv_sigma);
  residual[1] = (px[1] - T(pixel.y())) * T(inv_sigma);
  return true;
}

// Reprojection through a fixed pose; only the point is a parameter.
struct FixedPoseReprojection {
  const Camera* camera;
  Eigen::Matrix3d cam_from_world_rotation;
  Eigen::Vector3d cam_from_world_translation;
  Eigen::Vector2d pixel;
  double inv_sigma;

  template <typename T>
  bool operator()(const T* point, T* residual) const {
    T pc[3];
    for (int r = 0; r < 3; ++r) {
      pc[r] = T(cam_from_world_rotation(r, 0)) * point[0] + T(cam_from_world_rotation(r, 1)) * point[1] +
              T(cam_from_world_rotation(r, 2)) * point[2] + T(cam_from_world_translation(r));
    }
    return ProjectAndWhiten(*camera, pc, pixel, inv_sigma, residual);
  }
};

// Reprojection through a free pose (dtheta, centre):
// point_cam = R_prior^T * Exp(-dtheta) * (point - centre).
struct FreePoseReprojection {
  const Camera* camera;
  Eigen::Matrix3d prior_rotation_transpose;
  Eigen::Vector2d pixel;
  double inv_sigma;

  template <typename T>
  bool operator()(const T* point, const T* pose, T* residual) const {
    const T* centre = pose + 3;
    const T d[3] = {point[0] - centre[0], point[1] - centre[1], point[2] - centre[2]};
    const T minus[3] = {-pose[0], -pose[1], -pose[2]};
    T q[3];
    ceres::AngleAxisRotatePoint(minus, d, q);
    T pc[3];
    for (int r = 0; r < 3; ++r) {
      pc[r] = T(prior_rotation_transpose(r, 0)) * q[0] + T(prior_rotation_transpose(r, 1)) * q[1] +
              T(prior_rotation_transpose(r, 2)) * q[2];
    }
    return ProjectAndWhiten(*camera, pc, pixel, inv_sigma, residual);
  }
};

// Linear prior W * (dtheta, centre - centre_prior).
class PosePriorCost : public ceres::SizedCostFunction<6, 6> {
 public:
  PosePriorCost(const Matrix6d& whitening, const Eigen::Vector3d& centre_prior)
      : whitening_(whitening), centre_prior_(centre_prior) {}
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    Eigen::Matrix<double, 6, 1> x;
    const double* p = parameters[0];
    x << p[0], p[1], p[2], p[3] - centre_prior_.x(), p[4] - centre_prior_.y(), p[5] - centre_prior_.z();
    Eigen::Map<Eigen::Matrix<double, 6, 1>> r(residuals);
    r = whitening_ * x;
    if (jacobians && jacobians[0]) {
      Eigen::Map<Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> j(jacobians[0]);
      j = whitening_;
    }
    return true;
  }

 private:
  Matrix6d whitening_;
  Eigen::Vector3d centre_prior_;
};

std::string TerminationName(ceres::TerminationType type) {
  switch (type) {
    case ceres::CONVERGENCE: return "CONVERGENCE";
    case ceres::NO_CONVERGENCE: return "NO_CONVERGENCE";
    case ceres::FAILURE: return "FAILURE";
    case ceres::USER_SUCCESS: return "USER_SUCCESS";
    case ceres::USER_FAILURE: return "USER_FAILURE";
  }
  return "UNKNOWN";
}

}  // namespace

struct BundleAdjuster::Impl {
  ceres::Problem problem;
  std::vector<std::optional<Matrix6d>> whitening;
  Impl() : problem(ceres::Problem::Options{}) {}
};

BundleAdjuster::BundleAdjuster(BAProblem problem, const BundleAdjustmentOptions& options)
    : problem_(std::move(problem)), options_(options), impl_(std::make_unique<Impl>()) {
  const int num_views = static_cast<int>(problem_.views.size());
  params_.assign(3 * problem_.points.size() + 6 * num_views, 0.0);
  point_params_ = params_.data();
  pose_params_ = point_params_ + 3 * problem_.points.size();
  for (size_t i = 0; i < problem_.points.size(); ++i) {
    Eigen::Map<Eigen::Vector3d> x(&point_params_[3 * i]);
    x = problem_.points[i];
  }
  pose_free_.assign(num_views, false);
  impl_->whitening.resize(num_views);
  std::vector<bool> view_used(num_views, false);
  for (const BAObservation& o : problem_.observations) view_used[o.view] = true;
  for (int v = 0; v < num_views; ++v) {
    Eigen::Map<Eigen::Vector3d> c(&pose_params_[6 * v + 3]);
    c = problem_.views[v].world_from_cam.translation;
    if (options_.refine_poses && view_used[v] && problem_.views[v].pose_covariance) {
      impl_->whitening[v] = PoseWhitening(*problem_.views[v].pose_covariance);
      pose_free_[v] = impl_->whitening[v].has_value();
    }
  }

  ceres::Problem& p = impl_->problem;
  for (const BAObservation& o : problem_.observations) {
    const BAView& view = problem_.views[o.view];
    ceres::LossFunction* loss = nullptr;
    if (options_.loss == RobustLoss::kHuber) loss = new ceres::HuberLoss(options_.loss_scale);
    else if (options_.loss == RobustLoss::kCauchy) loss = new ceres::CauchyLoss(options_.loss_scale);
    else if (options_.loss == RobustLoss::kSoftL1) loss = new ceres::SoftLOneLoss(options_.loss_scale);
    const double inv_sigma = 1.0 / o.sigma_px;
    if (pose_free_[o.view]) {
      auto* cost = new ceres::AutoDiffCostFunction<FreePoseReprojection, 2, 3, 6>(new FreePoseReprojection{
          view.camera, view.world_from_cam.rotation.toRotationMatrix().transpose(), o.pixel, inv_sigma});
      p.AddResidualBlock(cost, loss, PointBlock(o.point), PoseBlock(o.view));
    } else {
      const Pose cam_from_world = view.world_from_cam.Inverse();
      auto* cost = new ceres::AutoDiffCostFunction<FixedPoseReprojection, 2, 3>(new FixedPoseReprojection{
          view.camera, cam_from_world.rotation.toRotationMatrix(), cam_from_world.translation, o.pixel, inv_sigma});
      p.AddResidualBlock(cost, loss, PointBlock(o.point));
    }
  }
  for (int v = 0; v < num_views; ++v) {
    if (!pose_free_[v]) continue;
    p.AddResidualBlock(new PosePriorCost(*impl_->whitening[v], problem_.views[v].world_from_cam.translation), nullptr,
                       PoseBlock(v));
  }
}

BundleAdjuster::~BundleAdjuster() = default;

ceres::Problem* BundleAdjuster::problem() { return &impl_->problem; }
double* BundleAdjuster::PointBlock(int index) { return &point_params_[3 * index]; }
double* BundleAdjuster::PoseBlock(int view) { return pose_free_[view] ? &pose_params_[6 * view] : nullptr; }
bool BundleAdjuster::PoseIsFree(int view) const { return pose_free_[view]; }

Eigen::Vector3d BundleAdjuster::Point(int index) const {
  return Eigen::Map<const Eigen::Vector3d>(&point_params_[3 * index]);
}

Pose BundleAdjuster::RefinedPose(int view) const {
  Pose pose = problem_.views[view].world_from_cam;
  if (!pose_free_[view]) return pose;
  const Eigen::Vector3d dtheta(&pose_params_[6 * view]);
  const double angle = dtheta.norm();
  const Eigen::Quaterniond delta =
      angle > 0 ? Eigen::Quaterniond(Eigen::AngleAxisd(angle, dtheta / angle)) : Eigen::Quaterniond::Identity();
  pose.rotation = (delta * pose.rotation).normalized();
  pose.translation = Eigen::Vector3d(&pose_params_[6 * view + 3]);
  return pose;
}

Eigen::Matrix3d BundleAdjuster::RotationJacobian(int view) const {
  if (!pose_free_[view]) return Eigen::Matrix3d::Identity();
  const Eigen::Vector3d phi(&pose_params_[6 * view]);
  const double theta = phi.norm();
  const Eigen::Matrix3d k = Skew(phi);
  if (theta < 1e-8) return Eigen::Matrix3d::Identity() + 0.5 * k;
  return Eigen::Matrix3d::Identity() + (1 - std::cos(theta)) / (theta * theta) * k +
         (theta - std::sin(theta)) / (theta * theta * theta) * k * k;
}

std::vector<double> BundleAdjuster::ReprojectionErrorsPx() const {
  std::vector<double> out;
  out.reserve(problem_.observations.size());
  std::vector<Pose> cam_from_world(problem_.views.size());
  for (size_t v = 0; v < problem_.views.size(); ++v) cam_from_world[v] = RefinedPose(static_cast<int>(v)).Inverse();
  for (const BAObservation& o : problem_.observations) {
    const auto px = ProjectCamPoint(*problem_.views[o.view].camera, cam_from_world[o.view] * Point(o.point));
    const double e = px ? (*px - o.pixel).norm() : -1.0;
    out.push_back(std::isfinite(e) ? e : -1.0);
  }
  return out;
}

BundleAdjustmentSummary BundleAdjuster::Solve() {
  BundleAdjustmentSummary summary;
  summary.num_problems = 1;
  summary.num_points = static_cast<int>(problem_.points.size());
  summary.num_observations = static_cast<int>(problem_.observations.size());
  std::vector<bool> view_used(problem_.views.size(), false);
  for (const BAObservation& o : problem_.observations) view_used[o.view] = true;
  for (size_t v = 0; v < problem_.views.size(); ++v) {
    if (pose_free_[v]) ++summary.num_free_poses;
    else if (view_used[v]) ++summary.num_fixed_poses;
  }
  if (problem_.observations.empty()) {
    summary.termination = "CONVERGENCE";
    summary.message = "nothing to adjust";
    summary.usable = true;
    summary.linear_solver = "none";
    return summary;
  }
  ceres::Solver::Options solver;
  solver.max_num_iterations = options_.max_num_iterations;
  solver.function_tolerance = options_.function_tolerance;
  solver.gradient_tolerance = options_.gradient_tolerance;
  solver.parameter_tolerance = options_.parameter_tolerance;
  solver.num_threads = options_.num_threads;
  solver.logging_type = ceres::SILENT;
  solver.minimizer_progress_to_stdout = false;
  if (summary.num_free_poses == 0) {
    solver.linear_solver_type = summary.num_points <= 8 ? ceres::DENSE_QR : ceres::SPARSE_NORMAL_CHOLESKY;
  } else {
    if (summary.num_free_poses <= options_.dense_schur_max_poses) {
      solver.linear_solver_type = ceres::DENSE_SCHUR;
    } else if (summary.num_free_poses <= options_.sparse_schur_max_poses) {
      solver.linear_solver_type = ceres::SPARSE_SCHUR;
      solver.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
    } else {
      solver.linear_solver_type = ceres::ITERATIVE_SCHUR;
      solver.preconditioner_type = ceres::SCHUR_JACOBI;
    }
  }
  summary.linear_solver = ceres::LinearSolverTypeToString(solver.linear_solver_type);
  ceres::Solver::Summary ceres_summary;
  ceres::Solve(solver, &impl_->problem, &ceres_summary);
  summary.initial_cost = ceres_summary.initial_cost;
  summary.final_cost = ceres_summary.final_cost;
  summary.num_iterations = static_cast<int>(ceres_summary.iterations.size()) - 1;
  summary.termination = TerminationName(ceres_summary.termination_type);
  summary.message = ceres_summary.message;
  summary.usable = ceres_summary.IsSolutionUsable();
  summary.time_s = ceres_summary.total_time_in_seconds;
  return summary;
}

}  // namespace seereach
