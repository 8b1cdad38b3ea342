#include "sim/visibility.h"

#include <cmath>
#include <numbers>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "core/error.h"
#include "sim/tools/mesh_shapes.h"

namespace seereach::sim {
namespace {

const Eigen::Vector3d kCamera(0.0, 0.0, 0.0);
// The target: a disk 1 m in front of the camera, facing it.
const DiskTarget kDisk{
    .centre_world = Eigen::Vector3d(0, 0, 1), .normal_world = Eigen::Vector3d(0, 0, -1), .radius_m = 0.02};

std::shared_ptr<const TriangleMesh> UnitSquare() {
  static const auto square = std::make_shared<const TriangleMesh>(MakeGroundSquare());
  return square;
}

// A square occluder in the plane z = z_m covering, in its own frame turned
// by `angle` about the optical axis, every x < edge_m (up to side_m away).
RenderObject HalfPlaneOccluder(double z_m, double angle, double edge_m, double side_m, int32_t id) {
  RenderObject o;
  o.mesh = UnitSquare();
  o.world_from_object = Eigen::Translation3d(0, 0, z_m) * Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitZ()) *
                        Eigen::Translation3d(edge_m - 0.5 * side_m, 0, 0) * Eigen::Scaling(side_m, side_m, 1.0);
  o.instance_id = id;
  o.semantic = SemanticClass::kLeaf;
  return o;
}

// An unrelated user of the square mesh far away, so that with instancing on
// the occluders go through Embree instances.
RenderObject FarSquare(int32_t id) {
  RenderObject o;
  o.mesh = UnitSquare();
  o.world_from_object = Eigen::Translation3d(50, 50, 50) * Eigen::Affine3d::Identity();
  o.instance_id = id;
  return o;
}

class VisibilityTest : public ::testing::TestWithParam<bool> {
 protected:
  RendererOptions renderer_options() const { return RendererOptions{.instance_shared_meshes = GetParam()}; }
};

TEST_P(VisibilityTest, HalfCoveredDiskIsHalfVisible) {
  RenderScene scene;
  // The edge passes through the line of sight at half the distance, so its
  // shadow splits the disk through its centre; 10 degrees keeps the edge
  // off the rim points (every 22.5 degrees).
  scene.objects.push_back(HalfPlaneOccluder(0.5, 10.0 * std::numbers::pi / 180.0, 0.0, 0.2, 20));
  scene.objects.push_back(FarSquare(99));
  const Renderer renderer(scene, renderer_options());
  const VisibilityResult r = ComputeDiskVisibility(renderer, kCamera, kDisk, DiskSampling{}, {});
  EXPECT_EQ(r.num_points, 64);
  EXPECT_NEAR(r.visible_fraction, 0.5, 0.05);
  // Rim points alone split exactly: 8 of the 16 on each side.
  int rim_visible = 0;
  for (int i = 48; i < 64; ++i) rim_visible += r.visible[i];
  EXPECT_EQ(rim_visible, 8);
}

TEST_P(VisibilityTest, ChordCoveredDiskMatchesCircularSegmentArea) {
  // The occluder covers x < 0.15 R at half distance, i.e. x < 0.3 R on the
  // target; the visible part is the circular segment x > c.
  const double c = 0.3;
  RenderScene scene;
  scene.objects.push_back(HalfPlaneOccluder(0.5, 0.0, 0.5 * c * kDisk.radius_m, 0.2, 20));
  scene.objects.push_back(FarSquare(99));
  const Renderer renderer(scene, renderer_options());
  const DiskSampling dense{.num_interior_points = 600, .num_rim_points = 0};
  const VisibilityResult r = ComputeDiskVisibility(renderer, kCamera, kDisk, dense, {});
  const double expected = (std::acos(c) - c * std::sqrt(1.0 - c * c)) / std::numbers::pi;
  EXPECT_NEAR(r.visible_fraction, expected, 0.015) << expected;
}

TEST_P(VisibilityTest, ClearAndFullyOccludedTargets) {
  RenderScene scene;
  scene.objects.push_back(FarSquare(99));
  // The target's own surface: the sample points lie on it and must not be
  // hidden by it.
  RenderObject target;
  target.mesh = UnitSquare();
  target.world_from_object = Eigen::Translation3d(kDisk.centre_world) * Eigen::Scaling(0.05, 0.05, 1.0);
  target.instance_id = 30;
  scene.objects.push_back(target);
  // A leaf off to the side of the line of sight.
  scene.objects.push_back(HalfPlaneOccluder(0.5, 0.0, -0.02, 0.2, 21));
  {
    const Renderer renderer(scene, renderer_options());
    const VisibilityResult r = ComputeDiskVisibility(renderer, kCamera, kDisk, DiskSampling{}, {});
    EXPECT_EQ(r.num_visible, 64);
    EXPECT_DOUBLE_EQ(r.visible_fraction, 1.0);
  }
  // A leaf across the whole line of sight hides everything, unless it is
  // one of the excluded (target) instances.
  scene.objects.push_back(HalfPlaneOccluder(0.5, 0.0, 0.1, 0.3, 22));
  const Renderer renderer(scene, renderer_options());
  EXPECT_EQ(ComputeDiskVisibility(renderer, kCamera, kDisk, DiskSampling{}, {}).num_visible, 0);
  const std::vector<int32_t> exclude = {30, 22};
  EXPECT_DOUBLE_EQ(ComputeDiskVisibility(renderer, kCamera, kDisk, DiskSampling{}, exclude).visible_fraction, 1.0);
  const std::vector<int32_t> exclude_other = {21};
  EXPECT_EQ(ComputeDiskVisibility(renderer, kCamera, kDisk, DiskSampling{}, exclude_other).num_visible, 0);
}

TEST_P(VisibilityTest, SphereHidesItsFarSide) {
  // From distance D, a sphere of radius r shows a cap of (1 - r / D) / 2 of
  // its surface; the rest is hidden by the sphere itself.
  const auto sphere = std::make_shared<const TriangleMesh>(MakeIcosphere(4));
  RenderScene scene;
  for (int32_t id : {40, 41}) {
    RenderObject o;
    o.mesh = sphere;
    o.world_from_object =
        Eigen::Translation3d(id == 40 ? Eigen::Vector3d(0, 0, 1) : Eigen::Vector3d(5, 5, 5)) * Eigen::Scaling(0.05);
    o.instance_id = id;
    scene.objects.push_back(o);
  }
  const Renderer renderer(scene, renderer_options());
  const std::vector<Eigen::Vector3d> points = SphereSamplePoints(Eigen::Vector3d(0, 0, 1), 0.05, 800);
  const VisibilityResult self = ComputeVisibility(renderer, kCamera, points, {});
  EXPECT_NEAR(self.visible_fraction, (1.0 - 0.05) / 2.0, 0.02);
  const std::vector<int32_t> exclude = {40};
  EXPECT_DOUBLE_EQ(ComputeVisibility(renderer, kCamera, points, exclude).visible_fraction, 1.0);
}

INSTANTIATE_TEST_SUITE_P(FlattenedAndInstanced, VisibilityTest, ::testing::Values(false, true));

TEST(DiskSamplePointsTest, PatternIsOnTheDiskAndEqualArea) {
  const DiskTarget disk{
      .centre_world = Eigen::Vector3d(1, 2, 3), .normal_world = Eigen::Vector3d(1, -1, 2), .radius_m = 0.03};
  const DiskSampling sampling{.num_interior_points = 40, .num_rim_points = 12};
  const std::vector<Eigen::Vector3d> points = DiskSamplePoints(disk, sampling);
  ASSERT_EQ(points.size(), 52u);
  const Eigen::Vector3d n = disk.normal_world.normalized();
  int inner_half = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3d d = points[i] - disk.centre_world;
    EXPECT_NEAR(d.dot(n), 0.0, 1e-12);
    if (i < 40) {
      EXPECT_LT(d.norm(), disk.radius_m);
      // Equal area per point: half the points inside radius R / sqrt(2).
      if (d.norm() < disk.radius_m / std::sqrt(2.0)) ++inner_half;
    } else {
      EXPECT_NEAR(d.norm(), disk.radius_m, 1e-12);
    }
  }
  EXPECT_EQ(inner_half, 20);
  EXPECT_EQ(DiskSamplePoints(disk, sampling), points);
  EXPECT_THROW(DiskSamplePoints(disk, DiskSampling{.num_interior_points = 0, .num_rim_points = 0}), UsageError);
}

TEST(SphereSamplePointsTest, PointsAreOnTheSphereAndBalanced) {
  const std::vector<Eigen::Vector3d> points = SphereSamplePoints(Eigen::Vector3d(0, 1, 0), 2.0, 500);
  ASSERT_EQ(points.size(), 500u);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : points) {
    EXPECT_NEAR((p - Eigen::Vector3d(0, 1, 0)).norm(), 2.0, 1e-12);
    mean += p / 500.0;
  }
  EXPECT_LT((mean - Eigen::Vector3d(0, 1, 0)).norm(), 0.01);
}

TEST(VisibilityOptionsTest, NegativeClearanceIsRejected) {
  RenderScene scene;
  scene.objects.push_back(FarSquare(1));
  const Renderer renderer(scene);
  const std::vector<Eigen::Vector3d> points = {Eigen::Vector3d(0, 0, 1)};
  EXPECT_THROW(ComputeVisibility(renderer, kCamera, points, {}, VisibilityOptions{.clearance_m = -1.0}), UsageError);
}

}  // namespace
}  // namespace seereach::sim
