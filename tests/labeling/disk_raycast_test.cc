#include "labeling/disk_raycast.h"

#include <cmath>
#include <numbers>
#include <string>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "core/rng.h"

namespace seereach {
namespace {

constexpr double kPi = std::numbers::pi;

// Target of radius r_B at B facing -n (camera at B - d n); leaf at depth L
// in front of it, offset by ΔL along `lateral` (unit, normal to n).
DiskScene MakeScene(const Eigen::Vector3d& b, const Eigen::Vector3d& n, const Eigen::Vector3d& lateral, double r_B,
                    double r_L, double dL, double L) {
  DiskScene scene;
  scene.target_center_world = b;
  scene.normal_world = n;
  scene.target_radius_m = r_B;
  scene.leaf_center_world = b - L * n + dL * lateral;
  scene.leaf_radius_m = r_L;
  return scene;
}

TEST(DiskOverlapArea, ClosedFormCases) {
  EXPECT_EQ(DiskOverlapArea(1.0, 0.5, 1.6), 0.0);
  EXPECT_EQ(DiskOverlapArea(1.0, 0.5, 1.5), 0.0);  // tangent outside
  EXPECT_DOUBLE_EQ(DiskOverlapArea(1.0, 0.5, 0.3), kPi * 0.25);
  EXPECT_DOUBLE_EQ(DiskOverlapArea(0.5, 1.0, 0.5), kPi * 0.25);  // tangent inside
  // Two unit circles through each other's centres: 2π/3 - √3/2.
  EXPECT_NEAR(DiskOverlapArea(1.0, 1.0, 1.0), 2.0 * kPi / 3.0 - std::sqrt(3.0) / 2.0, 1e-14);
  // Equal radii at distance c: 2 r² acos(c / 2r) - (c/2) sqrt(4r² - c²).
  const double r = 0.7, c = 0.4;
  EXPECT_NEAR(DiskOverlapArea(r, r, c), 2 * r * r * std::acos(c / (2 * r)) - 0.5 * c * std::sqrt(4 * r * r - c * c),
              1e-14);
  EXPECT_NEAR(DiskOverlapArea(0.3, 0.8, 0.9), DiskOverlapArea(0.8, 0.3, 0.9), 1e-15);
  // Continuous at both tangencies.
  EXPECT_NEAR(DiskOverlapArea(1.0, 0.5, 1.5 - 1e-9), 0.0, 1e-12);
  EXPECT_NEAR(DiskOverlapArea(1.0, 0.5, 0.5 + 1e-9), kPi * 0.25, 1e-6);
}

TEST(DiskRaycastOptions, Validation) {
  DiskRaycastOptions options;
  std::string error;
  EXPECT_TRUE(options.IsValid(&error));
  options.num_interior_samples = 0;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("num_interior_samples"), std::string::npos);
  options.num_interior_samples = 10;
  options.num_rim_samples = 0;
  EXPECT_FALSE(options.IsValid(&error));
}

TEST(DiskScene, Validation) {
  DiskScene scene;
  std::string error;
  scene.target_radius_m = 0.1;
  EXPECT_TRUE(scene.IsValid(&error));
  scene.normal_world = Eigen::Vector3d(0, 0, 2);
  EXPECT_FALSE(scene.IsValid(&error));
  scene.normal_world = Eigen::Vector3d::UnitZ();
  scene.leaf_radius_m = -1;
  EXPECT_FALSE(scene.IsValid(&error));
}

TEST(DiskTargetSamples, LayoutAndEqualArea) {
  DiskRaycastOptions options;
  options.num_interior_samples = 1000;
  options.num_rim_samples = 16;
  const DiskTargetSamples samples(options);
  ASSERT_EQ(samples.points().size(), 1000u + 1 + 16);
  EXPECT_EQ(samples.num_interior(), 1000);
  // Equal-area: the fraction of interior points within radius ρ is ρ².
  for (const double rho : {0.25, 0.5, 0.8}) {
    int inside = 0;
    for (int i = 0; i < samples.num_interior(); ++i) inside += samples.points()[i].norm() < rho;
    EXPECT_NEAR(inside / 1000.0, rho * rho, 2e-3);
  }
  EXPECT_EQ(samples.points()[1000], Eigen::Vector2d(0, 0));
  for (size_t j = 1001; j < samples.points().size(); ++j) {
    EXPECT_NEAR(samples.points()[j].norm(), 1.0, 1e-15);
  }
}

TEST(RaycastDiskTarget, OnsetAtClosedFormDistance) {
  // r_B 0.1, r_L 0.04, ΔL 0.05, L 0.3: the rim ray meets the leaf edge at
  // d* = 1/3 (the section argument: 0.1 (d - 0.3)/d = 0.01).
  const DiskScene scene = MakeScene(Eigen::Vector3d(0.2, -0.1, 1.0), Eigen::Vector3d(0.6, 0.0, 0.8),
                                    Eigen::Vector3d(0.0, 1.0, 0.0), 0.1, 0.04, 0.05, 0.3);
  std::string error;
  ASSERT_TRUE(scene.IsValid(&error)) << error;
  const DiskTargetSamples samples{DiskRaycastOptions{}};
  const double d_star = 1.0 / 3.0;
  EXPECT_TRUE(RaycastDiskTarget(scene, CameraOnAxis(scene, d_star * 0.999), samples).clear());
  const DiskRaycastResult past = RaycastDiskTarget(scene, CameraOnAxis(scene, d_star * 1.001), samples);
  EXPECT_FALSE(past.clear());
  EXPECT_TRUE(past.extremal_rim_blocked);
  EXPECT_FALSE(RaycastDiskTarget(scene, CameraOnAxis(scene, 1.5), samples).clear());
}

TEST(RaycastDiskTarget, ExtremalRimPointDecidesJustPastOnset) {
  // Rim samples every 90° and a lateral direction halfway between two of
  // them: just past d* only the extremal rim point is hidden, so a cast
  // without it would wrongly report the target clear.
  const Eigen::Vector3d n = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d lateral = Eigen::Vector3d(1, 1, 0).normalized();
  const DiskScene scene = MakeScene(Eigen::Vector3d::Zero(), n, lateral, 0.1, 0.04, 0.05, 0.3);
  DiskRaycastOptions options;
  options.num_interior_samples = 64;
  options.num_rim_samples = 4;
  const DiskTargetSamples samples(options);
  const DiskRaycastResult cast = RaycastDiskTarget(scene, CameraOnAxis(scene, 1.0 / 3.0 * 1.0001), samples);
  EXPECT_TRUE(cast.extremal_rim_blocked);
  EXPECT_EQ(cast.num_blocked, 1);
  EXPECT_EQ(cast.num_rays, 64 + 1 + 4 + 1);
}

TEST(RaycastDiskTarget, LeafNotBetweenNeverBlocks) {
  const Eigen::Vector3d n = Eigen::Vector3d::UnitX();
  const DiskTargetSamples samples{DiskRaycastOptions{}};
  // On the axis and large, but behind the target, in its plane, in the
  // camera plane and behind the camera.
  for (const double L : {-0.2, 0.0, 1.0, 1.4}) {
    const DiskScene scene = MakeScene(Eigen::Vector3d(1, 2, 3), n, Eigen::Vector3d::UnitY(), 0.1, 0.5, 0.0, L);
    EXPECT_TRUE(RaycastDiskTarget(scene, CameraOnAxis(scene, 1.0), samples).clear()) << "L " << L;
    EXPECT_EQ(ShadowOverlapFraction(scene, 1.0), 0.0);
  }
}

TEST(RaycastDiskTarget, PointTarget) {
  const Eigen::Vector3d n = Eigen::Vector3d::UnitZ();
  const DiskTargetSamples samples{DiskRaycastOptions{}};
  const DiskScene hidden = MakeScene(Eigen::Vector3d::Zero(), n, Eigen::Vector3d::UnitX(), 0.0, 0.05, 0.04, 0.3);
  EXPECT_FALSE(RaycastDiskTarget(hidden, CameraOnAxis(hidden, 1.0), samples).clear());
  EXPECT_EQ(ShadowOverlapFraction(hidden, 1.0), 1.0);
  const DiskScene seen = MakeScene(Eigen::Vector3d::Zero(), n, Eigen::Vector3d::UnitX(), 0.0, 0.05, 0.06, 0.3);
  EXPECT_TRUE(RaycastDiskTarget(seen, CameraOnAxis(seen, 1.0), samples).clear());
}

TEST(ShadowOverlapFraction, LeafOnAxis) {
  // Shadow radius k r_L with k = d / (d - L): fraction min(1, (k r_L / r_B)²).
  const DiskScene scene =
      MakeScene(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), Eigen::Vector3d::UnitX(), 0.1, 0.03, 0.0, 0.5);
  EXPECT_NEAR(ShadowOverlapFraction(scene, 2.0), std::pow(2.0 / 1.5 * 0.03 / 0.1, 2), 1e-14);
  EXPECT_DOUBLE_EQ(ShadowOverlapFraction(scene, 0.6), 1.0);  // k = 6: shadow covers it
}

TEST(RaycastDiskTarget, AreaFractionMatchesClosedForm) {
  // The ray cast's fraction of blocked equal-area samples converges to the
  // lens area of target and shadow. With 4096 sunflower points the
  // boundary error stays well under 1 % of the area.
  const DiskTargetSamples samples{DiskRaycastOptions{}};
  Rng rng(5);
  double max_error = 0.0;
  int partial = 0;
  for (int i = 0; i < 500; ++i) {
    const double r_B = rng.Uniform(0.02, 0.15);
    const double r_L = rng.Uniform(0.03, 0.12);
    const double L = rng.Uniform(0.02, 0.6);
    const double d = L + (1.0 - rng.Uniform()) * (2.0 - L);
    const double dL = rng.Uniform(0.0, r_B + r_L);
    // One draw per statement, in GCC's order (core/rng.h).
    Eigen::Vector3d n;
    for (int k = 2; k >= 0; --k) n[k] = rng.Normal();
    n.normalize();
    const Eigen::Vector3d lateral = n.unitOrthogonal();
    Eigen::Vector3d origin;
    for (int k = 2; k >= 0; --k) origin[k] = rng.Uniform();
    const DiskScene scene = MakeScene(origin, n, lateral, r_B, r_L, dL, L);
    const DiskRaycastResult cast = RaycastDiskTarget(scene, CameraOnAxis(scene, d), samples);
    const double exact = ShadowOverlapFraction(scene, d);
    if (exact > 0.01 && exact < 0.99) ++partial;
    max_error = std::max(max_error, std::abs(cast.occluded_area_fraction - exact));
  }
  EXPECT_GT(partial, 50);
  EXPECT_LT(max_error, 0.01);
}

}  // namespace
}  // namespace seereach
