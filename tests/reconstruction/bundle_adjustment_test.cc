// Bundle adjustment with pose priors, and its covariances, against the
// Fisher information computed independently (numeric Jacobians).

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "core/rng.h"
#include "reconstruction/bundle_adjustment.h"
#include "reconstruction/covariance.h"
#include "test_sessions.h"

namespace seereach {
namespace {

using testing::FisherObservation;

// Solver comparisons need both solvers at the optimum to far more digits
// than the default stopping rule gives.
BundleAdjustmentOptions TightTolerances() {
  BundleAdjustmentOptions o;
  o.function_tolerance = 1e-12;
  o.gradient_tolerance = 1e-14;
  o.parameter_tolerance = 1e-12;
  return o;
}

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
  for (const Track& t : BuildTracksFromIdentity(session, 1.0, 0.0, nullptr, nullptr)) {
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
  BundleAdjustmentOptions options = TightTolerances();
  options.dense_schur_max_poses = 4;
  BundleAdjuster ba(s.problem, options);
  const auto summary = ba.Solve();
  EXPECT_EQ(summary.linear_solver, "SPARSE_SCHUR");
  EXPECT_LT(summary.final_cost, 1e-16);
}

// The iterative solver for very many poses reaches the sparse direct
// solver's solution (noisy pixels, poor start).
TEST(BundleAdjustment, IterativeSchurReachesTheSparseSchurSolution) {
  Scene s = MakeScene(24, true);
  Rng rng(3, 0);
  for (BAObservation& o : s.problem.observations) {
    // One draw per statement, in GCC's order (core/rng.h).
    const double dy = rng.Normal();
    o.pixel += Eigen::Vector2d(rng.Normal(), dy);
  }
  BundleAdjustmentOptions sparse = TightTolerances(), iterative = TightTolerances();
  sparse.dense_schur_max_poses = iterative.dense_schur_max_poses = 4;
  iterative.sparse_schur_max_poses = 8;
  BundleAdjuster a(s.problem, sparse), b(s.problem, iterative);
  const BundleAdjustmentSummary sa = a.Solve(), sb = b.Solve();
  EXPECT_EQ(sa.linear_solver, "SPARSE_SCHUR");
  EXPECT_EQ(sb.linear_solver, "ITERATIVE_SCHUR");
  ASSERT_TRUE(sa.usable && sb.usable);
  EXPECT_NEAR(sb.final_cost, sa.final_cost, 1e-9 * sa.final_cost);
  // Points to 0.1 um: a cost equal to 1e-9 leaves them free along the flat
  // directions by about 1e-8 m, and the rounding of the compiler decides where
  // (GCC's builds agree to below 1e-8 m, clang 14's differ by up to 1.2e-8 m).
  for (size_t p = 0; p < s.truth.size(); ++p)
    EXPECT_LT((a.Point(static_cast<int>(p)) - b.Point(static_cast<int>(p))).norm(), 1e-7);
  for (int v = 0; v < 24; ++v) {
    EXPECT_LT((a.RefinedPose(v).translation - b.RefinedPose(v).translation).norm(), 1e-8);
    EXPECT_LT(a.RefinedPose(v).rotation.angularDistance(b.RefinedPose(v).rotation), 1e-8);
  }
}

TEST(Covariance, MatchesTheInverseFisherInformationIncludingPoses) {
  // Schur path eliminating poses (8 views: 48 pose vs 48 point parameters)
  // and points (3 views), ceres::Covariance dense and sparse.
  struct Case {
    int num_views;
    CovarianceAlgorithm algorithm;
    int max_dense_parameters;
    std::string method;
  };
  for (const Case& c :
       {Case{8, CovarianceAlgorithm::kSchur, 600, "schur"}, Case{3, CovarianceAlgorithm::kSchur, 600, "schur"},
        Case{8, CovarianceAlgorithm::kCeres, 10000, "dense_svd"},
        Case{8, CovarianceAlgorithm::kCeres, 0, "sparse_qr"}}) {
    SCOPED_TRACE(c.method + " " + std::to_string(c.num_views) + " views");
    const int num_views = c.num_views;
    Scene s = MakeScene(num_views, true);
    BundleAdjuster ba(s.problem, BundleAdjustmentOptions{});
    ba.Solve();
    CovarianceOptions options;
    options.algorithm = c.algorithm;
    options.max_dense_parameters = c.max_dense_parameters;
    const CovarianceResult cov = ComputeCovariances(&ba, {{0, 1, 2}}, options);
    ASSERT_TRUE(cov.success) << cov.message;
    EXPECT_EQ(cov.method, c.method);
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
    for (int v = 0; v < num_views; ++v) {
      ASSERT_TRUE(cov.poses[v].has_value());
      const Matrix6d e = expected.block<6, 6>(3 * np + 6 * v, 3 * np + 6 * v);
      EXPECT_LT((*cov.poses[v] - e).norm(), 1e-5 * e.norm()) << "view " << v;
      // The data make each pose more certain than its prior.
      EXPECT_LT(cov.poses[v]->trace(), s.problem.views[v].pose_covariance->trace());
    }
    // Marginal, not conditional: freeing the poses widens every point.
    Scene fixed = MakeScene(num_views, false);
    BundleAdjuster ba_fixed(fixed.problem, BundleAdjustmentOptions{});
    ba_fixed.Solve();
    const CovarianceResult cov_fixed = ComputeCovariances(&ba_fixed, {}, options);
    for (int p = 0; p < np; ++p) {
      if (cov.points[p] && cov_fixed.points[p]) {
        EXPECT_GT(cov.points[p]->trace(), 1.2 * cov_fixed.points[p]->trace());
      }
    }
  }
}

// The Schur path against ceres::Covariance on the same problem, away from
// the truth (noisy pixels, one gross outlier per point inside the Huber,
// soft L1 or Cauchy tail, so the loss's correction matters): points, the joint blocks
// of groups, poses, on both elimination sides.
TEST(Covariance, SchurMatchesCeresCovarianceWithARobustLoss) {
  for (const RobustLoss loss : {RobustLoss::kHuber, RobustLoss::kSoftL1, RobustLoss::kCauchy}) {
    for (const int num_views : {3, 8}) {
      SCOPED_TRACE(RobustLossName(loss) + " " + std::to_string(num_views) + " views");
      Scene s = MakeScene(num_views, true);
      Rng rng(7, static_cast<uint64_t>(num_views));
      std::vector<bool> outlier_added(s.problem.points.size(), false);
      for (BAObservation& o : s.problem.observations) {
        // One draw per statement, in GCC's order (core/rng.h).
        const double dy = rng.Normal();
        o.pixel += Eigen::Vector2d(rng.Normal(), dy);
        if (!outlier_added[o.point]) {
          o.pixel.x() += 8.0;  // whitened residual ~8 > loss scale 3
          outlier_added[o.point] = true;
        }
      }
      BundleAdjustmentOptions ba_options;
      ba_options.loss = loss;
      BundleAdjuster ba(s.problem, ba_options);
      ASSERT_TRUE(ba.Solve().usable);
      const std::vector<std::vector<int>> groups = {{0, 1, 2}, {3, 4, 5, 6, 7}, {8, 10}};
      CovarianceOptions schur_options, ceres_options;
      ceres_options.algorithm = CovarianceAlgorithm::kCeres;
      const CovarianceResult schur = ComputeCovariances(&ba, groups, schur_options);
      const CovarianceResult ceres = ComputeCovariances(&ba, groups, ceres_options);
      ASSERT_TRUE(schur.success) << schur.message;
      ASSERT_TRUE(ceres.success) << ceres.message;
      EXPECT_EQ(schur.method, "schur");
      EXPECT_EQ(ceres.method, "dense_svd");
      auto expect_close = [](const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, const std::string& what) {
        EXPECT_LT((a - b).norm(), 1e-8 * b.norm()) << what << "\n" << a << "\nvs\n" << b;
      };
      for (size_t p = 0; p < s.problem.points.size(); ++p) {
        ASSERT_TRUE(schur.points[p] && ceres.points[p]);
        expect_close(*schur.points[p], *ceres.points[p], "point " + std::to_string(p));
      }
      for (size_t g = 0; g < groups.size(); ++g) {
        ASSERT_TRUE(schur.groups[g] && ceres.groups[g]);
        expect_close(*schur.groups[g], *ceres.groups[g], "group " + std::to_string(g));
      }
      for (int v = 0; v < num_views; ++v) {
        ASSERT_TRUE(schur.poses[v] && ceres.poses[v]);
        expect_close(*schur.poses[v], *ceres.poses[v], "view " + std::to_string(v));
      }
    }
  }
}

// Points that share no view but are one object (joint blocks outside the
// pattern of the reduced system's factor), with free poses chained
// through other points: the Schur path against ceres::Covariance.
TEST(Covariance, SchurJointBlocksOfPointsWithoutSharedViews) {
  Scene s = MakeScene(6, true);
  BAProblem problem;
  problem.views = s.problem.views;
  problem.points = s.truth;
  // Point p is seen by views p % 6 and (p + 1) % 6 only: a ring of poses.
  const int np = static_cast<int>(s.truth.size());
  for (int p = 0; p < np; ++p) {
    for (int v : {p % 6, (p + 1) % 6}) {
      const auto px = ProjectWorldPoint(*problem.views[v].camera, problem.views[v].world_from_cam, s.truth[p]);
      ASSERT_TRUE(px.has_value());
      problem.observations.push_back(BAObservation{p, v, *px, 1.0});
    }
  }
  BundleAdjuster ba(problem, BundleAdjustmentOptions{});
  ba.Solve();
  const std::vector<std::vector<int>> groups = {{0, 3}, {1, 4, 8}, {2, 5, 9, 12}};
  CovarianceOptions ceres_options;
  ceres_options.algorithm = CovarianceAlgorithm::kCeres;
  const CovarianceResult ceres = ComputeCovariances(&ba, groups, ceres_options);
  ASSERT_TRUE(ceres.success);
  // 16 points (48) vs 6 poses (36): points are eliminated.
  const CovarianceResult schur = ComputeCovariances(&ba, groups, CovarianceOptions{});
  ASSERT_TRUE(schur.success) << schur.message;
  for (size_t g = 0; g < groups.size(); ++g) {
    ASSERT_TRUE(schur.groups[g] && ceres.groups[g]);
    EXPECT_LT((*schur.groups[g] - *ceres.groups[g]).norm(), 1e-8 * ceres.groups[g]->norm()) << "group " << g;
    // The cross block of the first two points (no view in common) is not
    // zero, the poses correlate them, and it matches on its own scale.
    const Eigen::MatrixXd cross = schur.groups[g]->block(0, 3, 3, 3);
    const Eigen::MatrixXd expected_cross = ceres.groups[g]->block(0, 3, 3, 3);
    EXPECT_GT(expected_cross.norm(), 0);
    EXPECT_LT((cross - expected_cross).norm(), 1e-6 * expected_cross.norm()) << "group " << g;
  }
  for (int p = 0; p < np; ++p) {
    ASSERT_TRUE(schur.points[p] && ceres.points[p]);
    EXPECT_LT((*schur.points[p] - *ceres.points[p]).norm(), 1e-8 * ceres.points[p]->norm()) << "point " << p;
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
  for (const CovarianceAlgorithm algorithm : {CovarianceAlgorithm::kSchur, CovarianceAlgorithm::kCeres}) {
    CovarianceOptions options;
    options.algorithm = algorithm;
    const CovarianceResult cov = ComputeCovariances(&ba, {}, options);
    EXPECT_TRUE(cov.rank_deficient);
    EXPECT_EQ(cov.method,
              algorithm == CovarianceAlgorithm::kSchur ? "schur_pseudo_inverse" : "dense_svd_pseudo_inverse");
    ASSERT_TRUE(cov.points[0].has_value());
    EXPECT_TRUE(cov.points[0]->allFinite());
    // The observable directions keep their variance: the pseudo-inverse
    // is not zero.
    EXPECT_GT(cov.points[0]->trace(), 0);
  }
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
  for (RobustLoss l : {RobustLoss::kNone, RobustLoss::kHuber, RobustLoss::kCauchy, RobustLoss::kSoftL1}) {
    EXPECT_EQ(RobustLossFromName(RobustLossName(l)), l);
  }
  EXPECT_FALSE(RobustLossFromName("l2").has_value());
}

}  // namespace
}  // namespace seereach
