// Robust triangulation: exact points, outliers, degenerate geometry.

#include <gtest/gtest.h>

#include <cmath>

#include "core/camera_model.h"
#include "core/keypoints.h"
#include "core/rng.h"
#include "reconstruction/triangulation.h"
#include "test_sessions.h"

namespace seereach {
namespace {

struct Rig {
  Camera camera;
  std::vector<Pose> world_from_cam;
};

// Cameras on an arc around the origin at `radius`, looking at the origin.
Rig MakeRig(int n, double radius, double arc_rad) {
  Rig rig;
  rig.camera.model = CameraModelType::kOpenCV;
  rig.camera.width = 640;
  rig.camera.height = 480;
  rig.camera.fx = rig.camera.fy = 500;
  rig.camera.cx = 320;
  rig.camera.cy = 240;
  rig.camera.distortion = {-0.05, 0.01, 0.0002, -0.0001, 0};
  for (int i = 0; i < n; ++i) {
    const double a = n > 1 ? -0.5 * arc_rad + arc_rad * i / (n - 1) : 0.0;
    const Eigen::Vector3d centre(radius * std::sin(a), 0.1 * std::cos(3.0 * i), -radius * std::cos(a));
    const Eigen::Vector3d z = (-centre).normalized();
    const Eigen::Vector3d x = Eigen::Vector3d::UnitY().cross(z).normalized();
    Eigen::Matrix3d r;
    r.col(0) = x;
    r.col(1) = z.cross(x);
    r.col(2) = z;
    Pose p;
    p.rotation = Eigen::Quaterniond(r);
    p.translation = centre;
    rig.world_from_cam.push_back(p);
  }
  return rig;
}

std::vector<TriangulationObservation> Observe(const Rig& rig, const Eigen::Vector3d& point) {
  std::vector<TriangulationObservation> obs;
  for (const Pose& p : rig.world_from_cam) {
    const auto px = ProjectWorldPoint(rig.camera, p, point);
    obs.push_back(TriangulationObservation{&rig.camera, p, px.value_or(Eigen::Vector2d::Zero()), std::nullopt, 0.0});
  }
  return obs;
}

TEST(Triangulation, DltIsExactWithoutNoise) {
  const Rig rig = MakeRig(5, 1.0, 0.6);
  const Eigen::Vector3d point(0.05, -0.03, 0.02);
  std::vector<Pose> cam_from_world;
  std::vector<Eigen::Vector2d> normalized;
  for (const Pose& p : rig.world_from_cam) {
    cam_from_world.push_back(p.Inverse());
    const Eigen::Vector3d pc = p.Inverse() * point;
    normalized.emplace_back(pc.x() / pc.z(), pc.y() / pc.z());
  }
  const auto x = TriangulateDlt(cam_from_world, normalized);
  ASSERT_TRUE(x.has_value());
  EXPECT_LT((*x - point).norm(), 1e-12);
}

TEST(Triangulation, RobustIsExactWithoutNoiseAndReportsTheAngle) {
  const Rig rig = MakeRig(6, 1.0, 0.6);
  const Eigen::Vector3d point(0.05, -0.03, 0.02);
  const auto result = TriangulateRobust(Observe(rig, point), TriangulationOptions{}, 1);
  ASSERT_TRUE(result.ok()) << result.message;
  EXPECT_LT((result.point_world - point).norm(), 1e-9);
  EXPECT_EQ(result.inliers.size(), 6u);
  // The widest pair is the two ends of the arc.
  const double expected =
      TriangulationAngle(rig.world_from_cam.front().translation, rig.world_from_cam.back().translation, point) * 180 /
      M_PI;
  EXPECT_NEAR(result.triangulation_angle_deg, expected, 1e-9);
}

TEST(Triangulation, RejectsOutliersByConsensus) {
  const Rig rig = MakeRig(10, 1.0, 0.8);
  const Eigen::Vector3d point(0.02, 0.01, -0.04);
  auto obs = Observe(rig, point);
  Rng rng(3);
  for (auto& o : obs) {
    // One draw per statement, in GCC's order (core/rng.h).
    const double dy = rng.Normal();
    o.pixel += Eigen::Vector2d(rng.Normal(), dy);
  }
  obs[2].pixel += Eigen::Vector2d(60, -20);
  obs[7].pixel += Eigen::Vector2d(-15, 35);
  const auto result = TriangulateRobust(obs, TriangulationOptions{}, 5);
  ASSERT_TRUE(result.ok()) << result.message;
  EXPECT_EQ(result.inliers, (std::vector<int>{0, 1, 3, 4, 5, 6, 8, 9}));
  EXPECT_LT((result.point_world - point).norm(), 5e-3);
  EXPECT_GT(result.residuals_px[2], 10.0);
}

TEST(Triangulation, RandomPairsAreSeededAndDeterministic) {
  const Rig rig = MakeRig(40, 1.0, 0.8);  // 780 pairs > max_ransac_trials
  auto obs = Observe(rig, Eigen::Vector3d(0.01, 0.0, 0.0));
  Rng rng(4);
  for (auto& o : obs) {
    // One draw per statement, in GCC's order (core/rng.h).
    const double dy = rng.Normal();
    o.pixel += Eigen::Vector2d(rng.Normal(), dy);
  }
  const auto a = TriangulateRobust(obs, TriangulationOptions{}, 9);
  const auto b = TriangulateRobust(obs, TriangulationOptions{}, 9);
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a.num_trials, TriangulationOptions{}.max_ransac_trials);
  EXPECT_EQ(a.point_world, b.point_world);
  EXPECT_EQ(a.inliers, b.inliers);
}

TEST(Triangulation, FewerThanTwoViewsIsRejected) {
  const Rig rig = MakeRig(1, 1.0, 0.0);
  const auto result = TriangulateRobust(Observe(rig, Eigen::Vector3d::Zero()), TriangulationOptions{}, 1);
  EXPECT_EQ(result.status, TriangulationStatus::kTooFewViews);
  EXPECT_FALSE(result.message.empty());
}

TEST(Triangulation, NoBaselineIsRejectedForItsAngle) {
  Rig rig = MakeRig(4, 1.0, 0.0);
  for (auto& p : rig.world_from_cam) p.translation = Eigen::Vector3d(0, 0, -1.0);  // one centre
  for (size_t i = 0; i < rig.world_from_cam.size(); ++i) rig.world_from_cam[i].translation.x() += 1e-7 * i;
  const auto result = TriangulateRobust(Observe(rig, Eigen::Vector3d(0.01, 0.02, 0)), TriangulationOptions{}, 1);
  EXPECT_EQ(result.status, TriangulationStatus::kSmallAngle) << result.message;
}

TEST(Triangulation, PointBehindTheCamerasIsRejected) {
  const Rig rig = MakeRig(5, 1.0, 0.6);
  // Rays through a point behind every camera: project its mirror image.
  const Eigen::Vector3d behind(0.0, 0.0, -3.0);
  std::vector<TriangulationObservation> obs;
  for (const Pose& p : rig.world_from_cam) {
    const Eigen::Vector3d pc = p.Inverse() * behind;
    ASSERT_LT(pc.z(), 0);
    const auto px = ProjectCamPoint(rig.camera, Eigen::Vector3d(-pc));
    obs.push_back(TriangulationObservation{&rig.camera, p, *px, std::nullopt, 0.0});
  }
  const auto result = TriangulateRobust(obs, TriangulationOptions{}, 1);
  EXPECT_EQ(result.status, TriangulationStatus::kBehindCameras) << result.message;
}

TEST(Triangulation, OnlyOutliersIsRejected) {
  const Rig rig = MakeRig(8, 1.0, 0.8);
  std::vector<TriangulationObservation> obs;
  Rng rng(11);
  for (const Pose& p : rig.world_from_cam) {
    // One draw per statement, in GCC's order (core/rng.h).
    const double y = rng.Uniform(0, 480);
    obs.push_back(TriangulationObservation{&rig.camera, p, Eigen::Vector2d(rng.Uniform(0, 640), y), std::nullopt, 0.0});
  }
  const auto result = TriangulateRobust(obs, TriangulationOptions{}, 1);
  EXPECT_FALSE(result.ok());
  EXPECT_TRUE(std::isfinite(result.point_world.norm()));
}

TEST(Triangulation, AbsurdPosesStayFinite) {
  Rig rig = MakeRig(3, 1.0, 0.6);
  auto obs = Observe(rig, Eigen::Vector3d::Zero());
  obs[1].world_from_cam.translation = Eigen::Vector3d(1e12, -3e11, 7e11);
  obs[2].world_from_cam.translation = Eigen::Vector3d(-1e12, 2e12, 1e9);
  const auto result = TriangulateRobust(obs, TriangulationOptions{}, 1);
  EXPECT_FALSE(result.ok());
  EXPECT_TRUE(result.point_world.allFinite());
  for (double r : result.residuals_px) EXPECT_TRUE(std::isfinite(r));
}

TEST(Tracks, FromIdentityKeepsPointKeypointsOnly) {
  SyntheticSessionOptions o;
  o.num_views = 4;
  const SyntheticSession s = MakeSyntheticSession(o);
  const auto tracks = BuildTracksFromIdentity(s.session, 1.5, 0.0, nullptr, nullptr);
  // 2 bunches x 3 point keypoints + 2 leaves x 5.
  ASSERT_EQ(tracks.size(), 16u);
  for (const Track& t : tracks) {
    EXPECT_FALSE(IsRimKeypoint(t.key.category, t.key.keypoint));
    EXPECT_GE(t.observations.size(), 2u);
    for (const auto& obs : t.observations) EXPECT_EQ(obs.sigma_px, 1.5);
    EXPECT_TRUE(std::is_sorted(t.observations.begin(), t.observations.end(),
                               [](auto& a, auto& b) { return a.view_id < b.view_id; }));
  }
  EXPECT_TRUE(IsRimKeypoint(ObjectCategory::kBunch, "rim_left"));
}

// The completion threshold follows the pose covariance: a detection 6 px
// off (about what 0.7 degrees of rotation error does at f = 500 px) is an
// outlier for the fixed 4 px, an inlier when its view says its pose is
// 0.3 degrees uncertain (3 sigma ~ 8-9 px).
TEST(Triangulation, CompletionThresholdWidensWithThePoseCovariance) {
  const Rig rig = MakeRig(8, 0.8, 0.8);
  const Eigen::Vector3d point(0.02, 0.01, -0.03);
  std::vector<TriangulationObservation> obs = Observe(rig, point);
  obs[0].pixel += Eigen::Vector2d(6.0, 0.0);
  const TriangulationOptions options;
  const TriangulationResult fixed = TriangulateRobust(obs, options, 1);
  ASSERT_TRUE(fixed.ok()) << fixed.message;
  EXPECT_EQ(fixed.inliers, (std::vector<int>{1, 2, 3, 4, 5, 6, 7}));
  Matrix6d cov = Matrix6d::Zero();
  const double sigma_rad = 0.3 * M_PI / 180.0;
  cov.diagonal() << sigma_rad * sigma_rad, sigma_rad * sigma_rad, sigma_rad * sigma_rad, 1e-6, 1e-6, 1e-6;
  for (TriangulationObservation& o : obs) {
    o.pose_covariance = cov;
    o.sigma_px = 1.0;
  }
  const TriangulationResult widened = TriangulateRobust(obs, options, 1);
  ASSERT_TRUE(widened.ok()) << widened.message;
  EXPECT_EQ(widened.inliers.size(), 8u);
  for (size_t k = 0; k < obs.size(); ++k) {
    // 3 sigma of (1 px, 0.3 degrees ~ 2.6 px) along the worst direction.
    EXPECT_GT(widened.thresholds_px[k], 7.0);
    EXPECT_LT(widened.thresholds_px[k], 12.0);
  }
  TriangulationOptions off = options;
  off.complete_max_reproj_error_sigma = 0;
  EXPECT_EQ(TriangulateRobust(obs, off, 1).inliers.size(), 7u);
}

}  // namespace
}  // namespace seereach
