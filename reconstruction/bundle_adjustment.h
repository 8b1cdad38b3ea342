#pragma once
// Bundle adjustment of triangulated points and, where the session says the
// robot's poses are uncertain, of the camera poses, with Ceres.
//
// Residuals are reprojection errors whitened by each detection's sigma_px,
// under a configurable robust loss. A view whose pose covariance is given
// gets a free pose with a prior residual whitened by that 6x6 covariance,
// in the session's convention (core/session.h): the rotation is
// R = Exp(dtheta) * R_prior with dtheta a world-frame left perturbation, and
// the camera centre C is additive in world coordinates. The pose parameters
// are exactly (dtheta, C), so the prior is linear in them and the covariance
// of the refined pose comes out in the session's convention. Views without
// a covariance (or with a zero one) keep their pose fixed.
//
// Linear solver: DENSE_SCHUR for few free poses, SPARSE_SCHUR with
// SuiteSparse beyond options.dense_schur_max_poses, ITERATIVE_SCHUR beyond
// options.sparse_schur_max_poses, DENSE_QR or SPARSE_NORMAL_CHOLESKY when no
// pose is free (then every point is its own small problem). Each pose is one
// 6-vector block, so Ceres can pick the elimination order itself: points
// when they are the larger independent set (the usual case), poses when
// many views share few points (then the reduced system over points is
// small, where eliminating points would leave a dense pose system).
//
// Ceres is kept out of this header (forward declaration only) so that
// including it stays cheap; covariance.cc reaches the problem through
// BundleAdjuster::problem().

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/session.h"

namespace ceres {
class Problem;
}  // namespace ceres

namespace seereach {

// kSoftL1 is the pseudo-Huber loss, 2 b^2 (sqrt(1 + s / b^2) - 1) of the
// squared residual s at scale b: quadratic near 0 and linear far out like
// Huber, but smooth, so the solver's model of a residual does not jump where
// it crosses the scale.
enum class RobustLoss { kNone, kHuber, kCauchy, kSoftL1 };
std::string RobustLossName(RobustLoss loss);  // "none", "huber", "cauchy", "soft_l1"
std::optional<RobustLoss> RobustLossFromName(const std::string& name);

struct BundleAdjustmentOptions {
  // Soft L1 rather than Huber: with Huber, residuals crossing the scale make
  // the solver's model of them jump between quadratic and linear; 4 of 20
  // fresh sessions took 44-106 iterations per pass, against at most 24
  // under soft L1 at the same accuracy (docs/BENCHMARKS.md).
  RobustLoss loss = RobustLoss::kSoftL1;
  // Scale of the robust loss in whitened units (sigmas): residuals beyond it
  // are down-weighted. Applies to reprojection residuals, never to priors.
  double loss_scale = 3.0;
  bool refine_poses = true;  // false: every pose fixed, whatever its covariance
  int max_num_iterations = 100;
  // Stopping rule. A relative cost change below 1e-7 of a cost of about N/2
  // (N whitened residuals) leaves the estimate about 3e-4 sqrt(N) from the
  // optimum in the Mahalanobis norm of its own covariance (0.1 for 90 000
  // residuals): well inside one standard deviation. At 1e-8 some sessions
  // spent 100 iterations creeping along a flat valley (each step 2e-8 of the
  // cost, trust-region ratio 2, the same accuracy to the reported digits),
  // hitting the iteration limit. Tests that compare solvers set their own.
  double function_tolerance = 1e-7;
  double gradient_tolerance = 1e-12;
  double parameter_tolerance = 1e-10;
  int dense_schur_max_poses = 40;
  // Beyond this many free poses, ITERATIVE_SCHUR (conjugate gradients on
  // the reduced camera system, SCHUR_JACOBI preconditioner) instead of
  // SPARSE_SCHUR: factoring the reduced system of a whole row's poses
  // (~800 views, one component) costs 3x more than the CG steps, for the
  // same solution to the solver's tolerances.
  int sparse_schur_max_poses = 400;
  // Ceres threads. More than one makes the Schur elimination order, and so
  // the last bits of the result, depend on scheduling.
  int num_threads = 1;

  bool IsValid(std::string* error) const;
};

struct BundleAdjustmentSummary {
  double initial_cost = 0;  // Ceres cost: half the sum of squared whitened residuals
  double final_cost = 0;
  int num_iterations = 0;
  std::string termination;  // Ceres termination type, e.g. "CONVERGENCE"
  std::string message;      // Ceres message
  bool usable = false;      // Ceres says the solution is usable
  double time_s = 0;
  int num_points = 0;
  int num_free_poses = 0;
  int num_fixed_poses = 0;
  int num_observations = 0;
  int num_problems = 0;  // independent problems solved (connected components)
  std::string linear_solver;

  // Adds another component's summary (costs, counts and times add up).
  void Accumulate(const BundleAdjustmentSummary& other);
  std::string ToText() const;
};

struct BAView {
  const Camera* camera = nullptr;
  Pose world_from_cam;  // the prior mean
  std::optional<Matrix6d> pose_covariance;
};

struct BAObservation {
  int point = 0;  // index into BAProblem::points
  int view = 0;   // index into BAProblem::views
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  double sigma_px = 1.0;
};

struct BAProblem {
  std::vector<BAView> views;
  std::vector<Eigen::Vector3d> points;  // initial values (from triangulation)
  std::vector<BAObservation> observations;
};

// Whitening matrix W of a covariance: W^T W = pinv-regularised inverse.
// Eigenvalues below 1e-12 of the largest (or 1e-24) are clamped, so a
// direction that the covariance says is exact becomes very stiff instead
// of infinite. Returns nullopt when the covariance is all zero or not
// finite (the pose is then fixed).
std::optional<Matrix6d> PoseWhitening(const Matrix6d& covariance);

class BundleAdjuster {
 public:
  BundleAdjuster(BAProblem problem, const BundleAdjustmentOptions& options);
  ~BundleAdjuster();
  BundleAdjuster(const BundleAdjuster&) = delete;
  BundleAdjuster& operator=(const BundleAdjuster&) = delete;

  BundleAdjustmentSummary Solve();

  const BAProblem& input() const { return problem_; }
  Eigen::Vector3d Point(int index) const;
  bool PoseIsFree(int view) const;
  Pose RefinedPose(int view) const;  // the prior mean for fixed poses
  // Reprojection error (pixels) of each observation at the current
  // estimate; an observation that does not project gets -1.
  std::vector<double> ReprojectionErrorsPx() const;

  // Access for covariance.cc: the problem and its parameter blocks.
  ceres::Problem* problem();
  double* PointBlock(int index);
  // (dtheta, centre), 6 values; nullptr for fixed poses.
  double* PoseBlock(int view);
  // Left Jacobian of SO(3) at the refined dtheta of `view`: maps a change of
  // dtheta to the left perturbation about the refined rotation.
  Eigen::Matrix3d RotationJacobian(int view) const;

 private:
  BAProblem problem_;
  BundleAdjustmentOptions options_;
  // All parameters in one buffer, [points | (dtheta, centre) per view]:
  // ceres::Covariance orders blocks by address, so one fixed layout keeps
  // the results bit-identical from run to run.
  std::vector<double> params_;
  double* point_params_ = nullptr;
  double* pose_params_ = nullptr;
  std::vector<bool> pose_free_;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace seereach
