// Bundle adjustment with pose priors, and its covariances, against the
// Fisher information computed independently (numeric Jacobians).

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "reconstruction/bundle_adjustment.h"
#include "reconstruction/covariance.h"
#include "test_sessions.h"

namespace seereach {
namespace {

using testing::FisherObservation;

struct Scene {
  SyntheticSession synthetic;
  BAProblem problem;
  std::vector<Eigen::Vector3d> truth;
  std::vector<FisherObservation> fisher;
};

// Every point track of a synthetic session as a BA problem at the truth.
Scene MakeScene(int num_views, bool with_pose_covariance) {
  SyntheticSessionOptions o;
  o.num_views = num_views;
  o.with_pose_covariance = with_pose_covariance;
  Scene s;
  s.synthetic = MakeSyntheticSession(o);
  const Session& session = s.synthetic.session;
  for (const View& v : session.views) {
    s.problem.views.push_back(BAView{&session.cameras.front(), v.world_from_cam, v.pose_covariance});
  }
  for (const Track& t : BuildTracksFromIdentity(session, 1.0, nullptr, nullptr)) {
    const int p = static_cast<int>(s.problem.points.size());
    s.truth.push_back(testing::TruePoint(s.synthetic, t.key));
    s.problem.points.push_back(s.truth.back() + Eigen::Vector3d(0.004, -0.003, 0.005));  // a poor start
    for (const TrackObservation& obs : t.observations) {
      const int v = static_cast<int>(obs.view_id - 1);
      s.problem.observations.push_back(BAObservation{p, v, obs.pixel, obs.sigma_px});
      s.fisher.push_back(FisherObservation{p, v, obs.sigma_px});
    }
  }
  return s;
}

TEST(BundleAdjustment, ConvergesToTheTruthWithExactData) {
  for (bool free_poses : {false, true}) {
    Scene s = MakeScene(6, free_poses);
    BundleAdjuster ba(s.problem, BundleAdjustmentOptions{});
    const BundleAdjustmentSummary summary = ba.Solve();
    EXPECT_TRUE(summary.usable) << summary.message;
    EXPECT_LT(summary.final_cost, 1e-16);
    EXPECT_GT(summary.initial_cost, 1.0);
    EXPECT_EQ(summary.num_free_poses, free_poses ? 6 : 0);
    EXPECT_EQ(summary.linear_solver, free_poses ? "DENSE_SCHUR" : "SPARSE_NORMAL_CHOLESKY");
    for (size_t p = 0; p < s.truth.size(); ++p) EXPECT_LT((ba.Point(static_cast<int>(p)) - s.truth[p]).norm(), 1e-9);
    for (int v = 0; v < 6; ++v) {
      EXPECT_LT((ba.RefinedPose(v).translation - s.problem.views[v].world_from_cam.translation).norm(), 1e-9);
    }
  }
}

TEST(BundleAdjustment, SparseSchurForManyFreePoses) {
  Scene s = MakeScene(12, true);
  BundleAdjustmentOptions options;
  options.dense_schur_max_poses = 4;
  BundleAdjuster ba(s.problem, options);
  const auto summary = ba.Solve();
  EXPECT_EQ(summary.linear_solver, "SPARSE_SCHUR");
  EXPECT_LT(summary.final_cost, 1e-16);
}

TEST(Covariance, MatchesTheInverseFisherInformationIncludingPoses) {
  for (bool sparse : {false, true}) {
    Scene s = MakeScene(8, true);
    BundleAdjuster ba(s.problem, BundleAdjustmentOptions{});
    ba.Solve();
    CovarianceOptions options;
    options.max_dense_parameters = sparse ? 0 : 10000;
    const CovarianceResult cov = ComputeCovariances(&ba, {{0, 1, 2}}, options);
    ASSERT_TRUE(cov.success) << cov.message;
    EXPECT_EQ(cov.method, sparse ? "sparse_qr" : "dense_svd");
    EXPECT_FALSE(cov.rank_deficient);

    std::vector<Pose> poses;
    std::vector<std::optional<Matrix6d>> priors;
    for (const auto& v : s.problem.views) {
      poses.push_back(v.world_from_cam);
      priors.push_back(v.pose_covariance);
    }
    const Eigen::MatrixXd expected =
        testing::FisherInformation(*s.problem.views[0].camera, poses, priors, s.truth, s.fisher).inverse();
    const int np = static_cast<int>(s.truth.size());
    for (int p = 0; p < np; ++p) {
      ASSERT_TRUE(cov.points[p].has_value());
      const Eigen::Matrix3d e = expected.block<3, 3>(3 * p, 3 * p);
      EXPECT_LT((*cov.points[p] - e).norm(), 1e-5 * e.norm()) << "point " << p;
    }
    ASSERT_TRUE(cov.groups[0].has_value());
    EXPECT_LT((*cov.groups[0] - expected.block(0, 0, 9, 9)).norm(), 1e-5 * expected.block(0, 0, 9, 9).norm());
    for (int v = 0; v < 8; ++v) {
      ASSERT_TRUE(cov.poses[v].has_value());
      const Matrix6d e = expected.block<6, 6>(3 * np + 6 * v, 3 * np + 6 * v);
      EXPECT_LT((*cov.poses[v] - e).norm(), 1e-5 * e.norm()) << "view " << v;
      // The data make each pose more certain than its prior.
      EXPECT_LT(cov.poses[v]->trace(), s.problem.views[v].pose_covariance->trace());
    }
    // Marginal, not conditional: freeing the poses widens every point.
    Scene fixed = MakeScene(8, false);
    BundleAdjuster ba_fixed(fixed.problem, BundleAdjustmentOptions{});
    ba_fixed.Solve();
    const CovarianceResult cov_fixed = ComputeCovariances(&ba_fixed, {}, CovarianceOptions{});
    for (int p = 0; p < np; ++p) EXPECT_GT(cov.points[p]->trace(), 1.2 * cov_fixed.points[p]->trace());
  }
}

TEST(Covariance, RankDeficientFallsBackToThePseudoInverseAndStaysFinite) {
  // Two views from the same centre: the depth of the point is unobservable.
  Scene s = MakeScene(2, false);
  s.problem.views[1].world_from_cam.translation = s.problem.views[0].world_from_cam.translation;
  BAProblem problem;
  problem.views = s.problem.views;
  const Eigen::Vector3d x = s.truth[0];
  problem.points = {x};
  for (int v = 0; v < 2; ++v) {
    problem.observations.push_back(
        BAObservation{0, v, *ProjectWorldPoint(*problem.views[v].camera, problem.views[v].world_from_cam, x), 1.0});
  }
  BundleAdjuster ba(problem, BundleAdjustmentOptions{});
  ba.Solve();
  const CovarianceResult cov = ComputeCovariances(&ba, {}, CovarianceOptions{});
  EXPECT_TRUE(cov.rank_deficient);
  EXPECT_EQ(cov.method, "dense_svd_pseudo_inverse");
  ASSERT_TRUE(cov.points[0].has_value());
  EXPECT_TRUE(cov.points[0]->allFinite());
}

TEST(BundleAdjustment, PoseWhiteningHandlesSingularCovariances) {
  Matrix6d cov = Matrix6d::Zero();
  EXPECT_FALSE(PoseWhitening(cov).has_value());
  cov(3, 3) = cov(4, 4) = cov(5, 5) = 1e-6;  // rotation "exact"
  const auto w = PoseWhitening(cov);
  ASSERT_TRUE(w.has_value());
  EXPECT_TRUE(w->allFinite());
  Matrix6d diag = Matrix6d::Identity() * 4e-6;
  const auto wd = PoseWhitening(diag);
  EXPECT_LT((wd->transpose() * *wd - diag.inverse()).norm(), 1e-6 * diag.inverse().norm());
}

TEST(BundleAdjustment, OptionsAndLossNames) {
  std::string error;
  BundleAdjustmentOptions o;
  EXPECT_TRUE(o.IsValid(&error));
  o.loss_scale = 0;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_FALSE(error.empty());
  for (RobustLoss l : {RobustLoss::kNone, RobustLoss::kHuber, RobustLoss::kCauchy}) {
    EXPECT_EQ(RobustLossFromName(RobustLossName(l)), l);
  }
  EXPECT_FALSE(RobustLossFromName("l2").has_value());
}

}  // namespace
}  // namespace seereach
