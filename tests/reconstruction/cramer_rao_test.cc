// The Cramér–Rao bound of reconstruction/cramer_rao.h against the dense
// inverse of an independently built (numerically differentiated) Fisher
// information, and the efficiency figure built from it.

#include <gtest/gtest.h>

#include <map>

#include <Eigen/Dense>

#include "core/error.h"
#include "reconstruction/cramer_rao.h"
#include "reconstruction/evaluation.h"
#include "reconstruction/triangulate.h"
#include "test_sessions.h"

namespace seereach {
namespace {

struct Fixture {
  testing::NoisySession ns;
  Reconstruction recon;
  std::map<int64_t, Pose> true_poses;
  std::map<TrackKey, Eigen::Vector3d> true_points;
};

Fixture MakeFixture(bool pose_covariance) {
  SyntheticSessionOptions so;
  so.num_views = 8;
  so.seed = 123;
  Fixture f{testing::MakeNoisySession(so, 1.0, true, 0.0, 4567), {}, {}, {}};
  if (!pose_covariance) {
    for (View& v : f.ns.session.views) v.pose_covariance.reset();
  }
  TriangulateOptions o;
  o.show_progress = false;
  f.recon = ReconstructSession(f.ns.session, o, nullptr);
  for (const View& v : f.ns.truth.session.views) f.true_poses[v.id] = v.world_from_cam;
  for (const TrackRecord& t : f.recon.tracks) f.true_points[t.key] = testing::TruePoint(f.ns.truth, t.key);
  return f;
}

Eigen::MatrixXd DenseBound(const Fixture& f, double sigma_px) {
  std::vector<Pose> poses;
  std::vector<std::optional<Matrix6d>> priors;
  for (const View& v : f.ns.session.views) {
    poses.push_back(f.true_poses.at(v.id));
    priors.push_back(v.pose_covariance);
  }
  std::vector<Eigen::Vector3d> points;
  std::vector<testing::FisherObservation> obs;
  for (const TrackRecord& t : f.recon.tracks) {
    const int p = static_cast<int>(points.size());
    points.push_back(f.true_points.at(t.key));
    for (int64_t v : t.view_ids) obs.push_back({p, static_cast<int>(v - 1), sigma_px});
  }
  return testing::FisherInformation(f.ns.session.cameras.front(), poses, priors, points, obs).inverse();
}

void ExpectBoundsMatch(const Fixture& f, double sigma_px) {
  CramerRaoOptions options;
  options.sigma_px = sigma_px;
  const CramerRaoResult bound = ComputeCramerRaoBound(f.ns.session, f.recon, f.true_poses, f.true_points, options);
  ASSERT_TRUE(bound.success) << bound.message;
  EXPECT_EQ(bound.num_points, static_cast<int>(f.recon.tracks.size()));
  EXPECT_EQ(bound.num_points_at_truth, bound.num_points);
  const Eigen::MatrixXd dense = DenseBound(f, sigma_px);
  ASSERT_EQ(bound.point_bounds.size(), f.recon.tracks.size());
  for (size_t p = 0; p < f.recon.tracks.size(); ++p) {
    const Eigen::Matrix3d expected = dense.block<3, 3>(3 * p, 3 * p);
    const Eigen::Matrix3d& got = bound.point_bounds.at(f.recon.tracks[p].key);
    EXPECT_LT((got - expected).norm(), 1e-5 * expected.norm()) << f.recon.tracks[p].key.ToString();
  }
}

TEST(CramerRao, BoundIsTheInverseFisherInformationWithPosesMarginalised) {
  const Fixture f = MakeFixture(true);
  ASSERT_FALSE(f.recon.tracks.empty());
  ExpectBoundsMatch(f, 1.0);
  ExpectBoundsMatch(f, 2.5);
}

TEST(CramerRao, WithFixedPosesTheBoundScalesWithTheSquareOfSigma) {
  const Fixture f = MakeFixture(false);
  ExpectBoundsMatch(f, 1.0);
  CramerRaoOptions one, three;
  three.sigma_px = 3.0;
  const CramerRaoResult a = ComputeCramerRaoBound(f.ns.session, f.recon, f.true_poses, f.true_points, one);
  const CramerRaoResult b = ComputeCramerRaoBound(f.ns.session, f.recon, f.true_poses, f.true_points, three);
  EXPECT_EQ(a.num_free_poses, 0);
  for (const auto& [key, bound] : a.point_bounds) {
    EXPECT_LT((b.point_bounds.at(key) - 9.0 * bound).norm(), 1e-9 * bound.norm()) << key.ToString();
  }
}

TEST(CramerRao, PoseUncertaintyRaisesTheBound) {
  const Fixture free = MakeFixture(true);
  const Fixture fixed = MakeFixture(false);
  const CramerRaoResult a = ComputeCramerRaoBound(free.ns.session, free.recon, free.true_poses, free.true_points, {});
  const CramerRaoResult b = ComputeCramerRaoBound(fixed.ns.session, free.recon, fixed.true_poses, free.true_points, {});
  ASSERT_TRUE(a.success && b.success);
  for (const auto& [key, bound] : a.point_bounds)
    EXPECT_GT(bound.trace(), b.point_bounds.at(key).trace()) << key.ToString();
}

TEST(CramerRao, AViewWithoutATruePoseIsNamed) {
  Fixture f = MakeFixture(true);
  const int64_t missing = f.recon.tracks.front().view_ids.front();
  f.true_poses.erase(missing);
  try {
    ComputeCramerRaoBound(f.ns.session, f.recon, f.true_poses, f.true_points, {});
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("view " + std::to_string(missing)), std::string::npos) << e.what();
  }
  CramerRaoOptions bad;
  bad.sigma_px = 0;
  EXPECT_THROW(ComputeCramerRaoBound(f.ns.session, f.recon, f.true_poses, f.true_points, bad), UsageError);
}

TEST(CramerRao, EfficiencyIsTheRatioOfErrorToBoundOverTheBunchesThatHaveOne) {
  EvaluationReport r;
  r.bunch_ids = {1, 2, 3};
  r.cut_point_errors_m = {3e-3, 4e-3, 100e-3};
  const std::map<int64_t, Eigen::Matrix3d> bounds = {{1, Eigen::Matrix3d::Identity() * 1e-6},
                                                     {2, Eigen::Matrix3d::Identity() * 1e-6}};
  AddCutPointBounds(bounds, "test", &r);
  EXPECT_TRUE(r.crlb_computed);
  EXPECT_EQ(r.num_cut_points_with_crlb, 2);
  EXPECT_NEAR(r.cut_point_crlb_rmse_m, std::sqrt(3e-6), 1e-15);
  EXPECT_NEAR(r.cut_point_rmse_over_crlb, std::sqrt(25.0 / 6.0), 1e-12);
  EvaluationReport none;
  AddCutPointBounds({}, "no truth", &none);
  EXPECT_FALSE(none.crlb_computed);
  EXPECT_NE(none.ToText().find("not computed (no truth)"), std::string::npos);
}

}  // namespace
}  // namespace seereach
