#include "sim/renderer.h"

#include <cmath>
#include <map>
#include <numbers>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "core/camera_model.h"
#include "core/error.h"
#include "sim/tools/mesh_shapes.h"

namespace seereach::sim {
namespace {

Camera PinholeCamera(int width, int height, double f) {
  Camera c;
  c.id = 1;
  c.model = CameraModelType::kPinhole;
  c.width = width;
  c.height = height;
  c.fx = c.fy = f;
  c.cx = (width - 1) / 2.0;
  c.cy = (height - 1) / 2.0;
  return c;
}

Pose MakePose(const Eigen::AngleAxisd& rotation, const Eigen::Vector3d& translation) {
  Pose p;
  p.rotation = Eigen::Quaterniond(rotation);
  p.translation = translation;
  return p;
}

std::shared_ptr<const TriangleMesh> Share(TriangleMesh mesh) {
  return std::make_shared<const TriangleMesh>(std::move(mesh));
}

// A square of side `side_m` centred at `centre_world` with normal `normal_world`.
RenderObject Square(std::shared_ptr<const TriangleMesh> unit_square, const Eigen::Vector3d& centre_world,
                    const Eigen::Vector3d& normal_world, double side_m, int32_t id, SemanticClass cls) {
  RenderObject o;
  o.mesh = std::move(unit_square);
  o.world_from_object = Eigen::Translation3d(centre_world) *
                        Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), normal_world) *
                        Eigen::Scaling(side_m, side_m, 1.0);
  o.instance_id = id;
  o.semantic = cls;
  return o;
}

RenderObject Sphere(std::shared_ptr<const TriangleMesh> unit_sphere, const Eigen::Vector3d& centre_world,
                    double radius_m, int32_t id, SemanticClass cls) {
  RenderObject o;
  o.mesh = std::move(unit_sphere);
  o.world_from_object = Eigen::Translation3d(centre_world) * Eigen::Scaling(radius_m);
  o.instance_id = id;
  o.semantic = cls;
  return o;
}

uint8_t ReferenceSrgb(double linear) {
  const double c = std::clamp(linear, 0.0, 1.0);
  const double s = c <= 0.0031308 ? 12.92 * c : 1.055 * std::pow(c, 1.0 / 2.4) - 0.055;
  return static_cast<uint8_t>(std::lround(255.0 * s));
}

bool SameBytes(const cv::Mat& a, const cv::Mat& b) {
  return a.type() == b.type() && a.size() == b.size() && a.isContinuous() && b.isContinuous() &&
         std::equal(a.datastart, a.dataend, b.datastart);
}

// A plane seen by a rotated, translated camera: the depth image must be the
// closed-form z along the optical axis, not the ray length. Run flattened
// (one object per mesh) and through an instance (the mesh shared).
class PlaneDepthTest : public ::testing::TestWithParam<bool> {};

TEST_P(PlaneDepthTest, DepthIsClosedFormZDepth) {
  const bool instanced = GetParam();
  const Camera camera = PinholeCamera(160, 120, 140.0);
  const Pose world_from_cam =
      MakePose(Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized()), Eigen::Vector3d(1.0, -2.0, 0.5));
  // Plane in the camera frame: through (0, 0, 2) with a tilted normal.
  const Eigen::Vector3d n_cam = Eigen::Vector3d(0.3, -0.2, -1.0).normalized();
  const Eigen::Vector3d p0_cam(0.0, 0.0, 2.0);
  const auto square = Share(MakeGroundSquare());
  RenderScene scene;
  scene.objects.push_back(
      Square(square, world_from_cam * p0_cam, world_from_cam.rotation * n_cam, 100.0, 1, SemanticClass::kGround));
  // A second user of the mesh, behind the camera, makes it instanced.
  scene.objects.push_back(Square(square, world_from_cam * Eigen::Vector3d(0, 0, -5), world_from_cam.rotation * n_cam,
                                 1.0, 2, SemanticClass::kGround));
  const Renderer renderer(scene, RendererOptions{.instance_shared_meshes = instanced});
  EXPECT_EQ(renderer.num_instanced_objects(), instanced ? 2 : 0);

  const RenderOutput out = renderer.Render(camera, world_from_cam, RenderOptions{});
  EXPECT_EQ(out.summary.num_rays, 160 * 120);
  EXPECT_EQ(out.summary.num_hits, 160 * 120);
  double sum_abs_error_mm = 0.0;
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      const Eigen::Vector3d ray((u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0);
      const double z_mm = 1000.0 * n_cam.dot(p0_cam) / n_cam.dot(ray);
      const double err = std::abs(out.depth_mm.at<uint16_t>(v, u) - z_mm);
      ASSERT_LE(err, 1.0) << "pixel " << u << "," << v;
      sum_abs_error_mm += err;
      ASSERT_EQ(out.instance_id.at<int32_t>(v, u), 1);
    }
  }
  // Rounding to whole millimetres leaves a mean error of about 0.25 mm.
  EXPECT_LT(sum_abs_error_mm / (camera.width * camera.height), 0.3);
}

INSTANTIATE_TEST_SUITE_P(FlattenedAndInstanced, PlaneDepthTest, ::testing::Values(false, true));

TEST(RendererTest, DepthBeyondSixtyFiveMetresIsZeroButMasksAreKept) {
  RenderScene scene;
  scene.objects.push_back(Square(Share(MakeGroundSquare()), Eigen::Vector3d(0, 0, 70), Eigen::Vector3d(0, 0, -1), 500.0,
                                 3, SemanticClass::kGround));
  const Renderer renderer(scene);
  const RenderOutput out = renderer.Render(PinholeCamera(40, 30, 40.0), Pose{}, RenderOptions{});
  EXPECT_EQ(cv::countNonZero(out.depth_mm), 0);
  EXPECT_EQ(cv::countNonZero(out.instance_id == 3), 40 * 30);
  EXPECT_EQ(cv::countNonZero(out.semantic == static_cast<uint8_t>(SemanticClass::kGround)), 40 * 30);
}

// Analytic area of a sphere's image: the cone of half-angle asin(r / D)
// about the centre's direction (angle alpha from the optical axis) cut by
// the image plane is an ellipse of area
// pi f^2 sin^2(beta) cos(beta) / (cos^2(alpha) - sin^2(beta))^(3/2).
double SphereImageArea(double f, const Eigen::Vector3d& centre_cam, double radius) {
  const double d = centre_cam.norm();
  const double sin_b = radius / d;
  const double cos_b = std::sqrt(1.0 - sin_b * sin_b);
  const double cos_a = centre_cam.z() / d;
  return std::numbers::pi * f * f * sin_b * sin_b * cos_b / std::pow(cos_a * cos_a - sin_b * sin_b, 1.5);
}

TEST(RendererTest, SphereSilhouetteAreaMatchesProjection) {
  const Camera camera = PinholeCamera(640, 480, 600.0);
  const auto sphere = Share(MakeIcosphere(4));
  const Eigen::Vector3d on_axis(0.0, 0.0, 1.0);
  const Eigen::Vector3d off_axis(0.35, -0.2, 1.0);  // about 22 degrees off axis
  RenderScene scene;
  scene.objects.push_back(Sphere(sphere, on_axis, 0.1, 11, SemanticClass::kBerry));
  scene.objects.push_back(Sphere(sphere, off_axis, 0.05, 12, SemanticClass::kBerry));
  const Renderer renderer(scene);
  const RenderOutput out = renderer.Render(camera, Pose{}, RenderOptions{});
  const double area_on = cv::countNonZero(out.instance_id == 11);
  const double area_off = cv::countNonZero(out.instance_id == 12);
  const double expected_on = SphereImageArea(600.0, on_axis, 0.1);
  const double expected_off = SphereImageArea(600.0, off_axis, 0.05);
  EXPECT_NEAR(area_on / expected_on, 1.0, 0.01) << area_on << " vs " << expected_on;
  EXPECT_NEAR(area_off / expected_off, 1.0, 0.015) << area_off << " vs " << expected_off;
  // The nearest point of the on-axis sphere is 0.9 m away.
  double min_depth = 0.0, max_depth = 0.0;
  cv::minMaxLoc(out.depth_mm, &min_depth, &max_depth, nullptr, nullptr, out.instance_id == 11);
  EXPECT_NEAR(min_depth, 900.0, 1.0);
}

// With lens distortion, a small sphere at a known 3D point must appear where
// the camera model's forward projection puts it.
TEST(RendererTest, DistortedCameraPlacesObjectsWhereProjectionPredicts) {
  Camera camera = PinholeCamera(640, 480, 500.0);
  camera.model = CameraModelType::kOpenCV;
  camera.cx = 322.3;
  camera.cy = 241.7;
  camera.distortion = {-0.25, 0.08, 0.001, -0.0008, -0.01};
  const Pose world_from_cam =
      MakePose(Eigen::AngleAxisd(0.3, Eigen::Vector3d(0, 1, 0.2).normalized()), Eigen::Vector3d(0.2, 0.1, -0.3));
  const auto sphere = Share(MakeIcosphere(2));
  RenderScene scene;
  std::vector<Eigen::Vector2d> expected;
  int32_t id = 1;
  for (double y : {-0.38, 0.0, 0.38}) {
    for (double x : {-0.55, -0.2, 0.0, 0.3, 0.55}) {
      const Eigen::Vector3d point_cam = 1.1 * Eigen::Vector3d(x, y, 1.0);
      const auto pixel = ProjectCamPoint(camera, point_cam);
      ASSERT_TRUE(pixel && IsInsideImage(camera, *pixel));
      expected.push_back(*pixel);
      scene.objects.push_back(Sphere(sphere, world_from_cam * point_cam, 0.004, id++, SemanticClass::kBerry));
    }
  }
  const Renderer renderer(scene);
  const RenderOutput out = renderer.Render(camera, world_from_cam, RenderOptions{});
  EXPECT_EQ(out.summary.num_invalid_pixels, 0);
  std::vector<Eigen::Vector2d> sum(expected.size(), Eigen::Vector2d::Zero());
  std::vector<int> count(expected.size(), 0);
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      const int32_t hit = out.instance_id.at<int32_t>(v, u);
      if (hit == 0) continue;
      sum[hit - 1] += Eigen::Vector2d(u, v);
      ++count[hit - 1];
    }
  }
  for (size_t i = 0; i < expected.size(); ++i) {
    ASSERT_GE(count[i], 4) << "sphere " << i + 1;
    const Eigen::Vector2d centroid = sum[i] / count[i];
    EXPECT_LE((centroid - expected[i]).norm(), 1.0)
        << "sphere " << i + 1 << " at " << centroid.transpose() << ", expected " << expected[i].transpose();
  }
}

RenderScene LayeredScene() {
  // Ground far behind, a berry in front of it and a leaf covering part of
  // the berry, all in front of a camera at the origin looking along +z.
  RenderScene scene;
  const auto square = Share(MakeGroundSquare());
  const auto sphere = Share(MakeIcosphere(3));
  scene.objects.push_back(
      Square(square, Eigen::Vector3d(0, 0, 3), Eigen::Vector3d(0, 0, -1), 1.5, 5, SemanticClass::kGround));
  scene.objects.push_back(Sphere(sphere, Eigen::Vector3d(0, 0, 1.5), 0.2, 7, SemanticClass::kBerry));
  scene.objects.push_back(Sphere(sphere, Eigen::Vector3d(0.4, 0.3, 1.6), 0.1, 8, SemanticClass::kBerry));
  scene.objects.push_back(
      Square(square, Eigen::Vector3d(0.1, 0, 1.0), Eigen::Vector3d(0.2, 0, -1), 0.25, 9, SemanticClass::kLeaf));
  scene.objects.back().albedo = Eigen::Vector3f(0.1f, 0.4f, 0.05f);
  return scene;
}

TEST(RendererTest, MasksDepthAndColourAreConsistent) {
  const RenderScene scene = LayeredScene();
  std::map<int32_t, uint8_t> class_of;
  for (const RenderObject& o : scene.objects) class_of[o.instance_id] = static_cast<uint8_t>(o.semantic);
  const Camera camera = PinholeCamera(200, 150, 150.0);
  const Renderer renderer(scene);
  const RenderOutput out = renderer.Render(camera, Pose{}, RenderOptions{});
  ASSERT_EQ(out.bgr.type(), CV_8UC3);
  ASSERT_EQ(out.depth_mm.type(), CV_16UC1);
  ASSERT_EQ(out.instance_id.type(), CV_32SC1);
  ASSERT_EQ(out.semantic.type(), CV_8UC1);
  const cv::Vec3b sky(ReferenceSrgb(scene.sky_rgb.z()), ReferenceSrgb(scene.sky_rgb.y()),
                      ReferenceSrgb(scene.sky_rgb.x()));
  std::map<int32_t, int> pixels_of;
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      const int32_t id = out.instance_id.at<int32_t>(v, u);
      const uint16_t depth = out.depth_mm.at<uint16_t>(v, u);
      ++pixels_of[id];
      if (id == 0) {
        EXPECT_EQ(out.semantic.at<uint8_t>(v, u), 0);
        EXPECT_EQ(depth, 0);
        EXPECT_EQ(out.bgr.at<cv::Vec3b>(v, u), sky);
        continue;
      }
      ASSERT_TRUE(class_of.count(id)) << id;
      EXPECT_EQ(out.semantic.at<uint8_t>(v, u), class_of[id]);
      // Each object's depth lies within its own extent along z.
      const std::map<int32_t, std::pair<double, double>> z_range = {
          {5, {2999, 3001}}, {7, {1299, 1701}}, {8, {1499, 1701}}, {9, {970, 1030}}};
      EXPECT_GE(depth, z_range.at(id).first) << id;
      EXPECT_LE(depth, z_range.at(id).second) << id;
    }
  }
  // Everything is seen, background included; the leaf hides part of the big
  // berry, so the berry's image is smaller than its unoccluded silhouette.
  for (int32_t id : {0, 5, 7, 8, 9}) EXPECT_GT(pixels_of[id], 50) << id;
  EXPECT_LT(pixels_of[7], 0.9 * SphereImageArea(150.0, Eigen::Vector3d(0, 0, 1.5), 0.2));
  // The pixel at the optical centre sees the leaf (nearest), not the berry.
  EXPECT_EQ(out.instance_id.at<int32_t>(75, 100), 9);
}

// Lambert shading: albedo x (ambient + (1 - ambient) cos(sun angle)),
// sRGB-encoded. The shaded square is instanced under a non-uniform scale
// (its normal then needs the inverse transpose), and its expected normal is
// taken from its world-space vertices.
TEST(RendererTest, LambertShadingUsesTrueSurfaceNormal) {
  const auto square = Share(MakeGroundSquare());
  RenderScene scene;
  // Chosen so that the true normal (about (0, 0.93, -0.37)) and the
  // naively transformed one (about (0, 0.27, -0.96)) shade very differently.
  scene.sun_direction_world = Eigen::Vector3d(0.1, 1.0, -0.3).normalized();
  RenderObject o;
  o.mesh = square;
  const Eigen::Affine3d world_from_object = Eigen::Translation3d(0, 0, 2) * Eigen::Scaling(1.0, 1.0, 3.0) *
                                            Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitX()) *
                                            Eigen::Scaling(1.5, 1.5, 1.0);
  o.world_from_object = world_from_object;
  o.instance_id = 1;
  o.albedo = Eigen::Vector3f(0.8f, 0.5f, 0.2f);
  scene.objects.push_back(o);
  o.world_from_object = Eigen::Translation3d(0, 0, -10) * Eigen::Scaling(0.1);  // behind the camera
  o.instance_id = 2;
  scene.objects.push_back(o);
  const Renderer renderer(scene);
  ASSERT_EQ(renderer.num_instanced_objects(), 2);
  const RenderOptions options{.ambient = 0.25};
  const RenderOutput out = renderer.Render(PinholeCamera(64, 48, 60.0), Pose{}, options);

  const Eigen::Vector3d a = world_from_object * square->vertices[0].cast<double>();
  const Eigen::Vector3d b = world_from_object * square->vertices[1].cast<double>();
  const Eigen::Vector3d c = world_from_object * square->vertices[2].cast<double>();
  Eigen::Vector3d n = (b - a).cross(c - a).normalized();
  if (n.z() > 0) n = -n;  // face the camera, which looks along +z
  const double shade = 0.25 + 0.75 * std::max(0.0, n.dot(scene.sun_direction_world));
  ASSERT_GT(n.dot(scene.sun_direction_world), 0.9);  // lit, so the test sees the normal
  const cv::Vec3b expected(ReferenceSrgb(0.2 * shade), ReferenceSrgb(0.5 * shade), ReferenceSrgb(0.8 * shade));
  const cv::Vec3b centre = out.bgr.at<cv::Vec3b>(24, 32);
  ASSERT_EQ(out.instance_id.at<int32_t>(24, 32), 1);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(centre[k], expected[k], 1) << "channel " << k;
}

TEST(RendererTest, OutputIsIdenticalForAnyThreadCountAndPacketSize) {
  const RenderScene scene = LayeredScene();
  const Renderer renderer(scene);
  Camera camera = PinholeCamera(203, 151, 160.0);  // odd sizes: partial packets
  camera.model = CameraModelType::kOpenCV;
  camera.distortion = {-0.1, 0.01, 0.0005, 0.0, 0.0};
  const Pose world_from_cam = MakePose(Eigen::AngleAxisd(0.05, Eigen::Vector3d::UnitY()), Eigen::Vector3d(0.02, 0, 0));
  const RenderOutput reference = renderer.Render(camera, world_from_cam, RenderOptions{.num_threads = 1});
  EXPECT_FALSE(reference.summary.ray_table_cached);
  for (int packet : {1, 8}) {
    const RenderOutput one =
        renderer.Render(camera, world_from_cam, RenderOptions{.num_threads = 1, .ray_packet_size = packet});
    for (int threads : {2, 3}) {
      const RenderOutput out =
          renderer.Render(camera, world_from_cam, RenderOptions{.num_threads = threads, .ray_packet_size = packet});
      EXPECT_TRUE(out.summary.ray_table_cached);
      EXPECT_TRUE(SameBytes(out.bgr, one.bgr)) << threads << " threads, packet " << packet;
      EXPECT_TRUE(SameBytes(out.depth_mm, one.depth_mm)) << threads << " threads, packet " << packet;
      EXPECT_TRUE(SameBytes(out.instance_id, one.instance_id)) << threads << " threads, packet " << packet;
      EXPECT_TRUE(SameBytes(out.semantic, one.semantic)) << threads << " threads, packet " << packet;
      EXPECT_EQ(out.summary.num_hits, one.summary.num_hits);
    }
  }
  // A renderer built again from the same scene gives the same bytes.
  const Renderer rebuilt(scene);
  const RenderOutput again = rebuilt.Render(camera, world_from_cam, RenderOptions{.num_threads = 2});
  EXPECT_TRUE(SameBytes(again.bgr, reference.bgr));
  EXPECT_TRUE(SameBytes(again.depth_mm, reference.depth_mm));
  EXPECT_TRUE(SameBytes(again.instance_id, reference.instance_id));
  // Packets intersect through other Embree code paths: the same surfaces,
  // depth within a millimetre.
  for (int packet : {1, 4, 16}) {
    const RenderOutput out =
        renderer.Render(camera, world_from_cam, RenderOptions{.num_threads = 2, .ray_packet_size = packet});
    EXPECT_LE(cv::countNonZero(out.instance_id != reference.instance_id), 5) << packet;
    cv::Mat diff;
    cv::absdiff(out.depth_mm, reference.depth_mm, diff);
    double max_diff = 0.0;
    cv::minMaxLoc(diff, nullptr, &max_diff, nullptr, nullptr, out.instance_id == reference.instance_id);
    EXPECT_LE(max_diff, 1.0) << packet;
  }
}

TEST(RendererTest, FlattenedAndInstancedScenesRenderTheSame) {
  const RenderScene scene = LayeredScene();
  const Renderer instanced(scene, RendererOptions{.instance_shared_meshes = true});
  const Renderer flattened(scene, RendererOptions{.instance_shared_meshes = false});
  EXPECT_EQ(instanced.num_instanced_objects(), 4);
  EXPECT_EQ(flattened.num_instanced_objects(), 0);
  EXPECT_LT(instanced.num_unique_triangles(), flattened.num_unique_triangles());
  EXPECT_EQ(instanced.num_scene_triangles(), flattened.num_scene_triangles());
  const Camera camera = PinholeCamera(160, 120, 130.0);
  const RenderOutput a = instanced.Render(camera, Pose{}, RenderOptions{});
  const RenderOutput b = flattened.Render(camera, Pose{}, RenderOptions{});
  // Float rounding differs between transforming rays and vertices, so only
  // silhouette pixels may change hands.
  EXPECT_LE(cv::countNonZero(a.instance_id != b.instance_id), 10);
  cv::Mat diff;
  cv::absdiff(a.depth_mm, b.depth_mm, diff);
  double max_diff = 0.0;
  cv::minMaxLoc(diff, nullptr, &max_diff, nullptr, nullptr, a.instance_id == b.instance_id);
  EXPECT_LE(max_diff, 1.0);
}

TEST(RendererTest, PixelsOutsideTheInvertibleDistortionRegionAreEmpty) {
  // Strong barrel distortion: x (1 - 0.6 r^2) peaks at r = 0.745 (distorted
  // radius 0.497), so pixels farther out than that from the principal point
  // have no ray. The model also maps points with r > 1.29 back into the
  // image, mirrored; those must not be drawn either.
  Camera camera = PinholeCamera(120, 90, 50.0);
  camera.model = CameraModelType::kOpenCV;
  camera.distortion = {-0.6, 0.0, 0.0, 0.0, 0.0};
  RenderScene scene;
  scene.objects.push_back(Square(Share(MakeGroundSquare()), Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0, 0, -1), 100.0,
                                 4, SemanticClass::kGround));
  const Renderer renderer(scene);
  const RenderOutput out = renderer.Render(camera, Pose{}, RenderOptions{});
  int64_t outside = 0;
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      const double rd = std::hypot((u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy);
      if (std::abs(rd - 0.497) < 0.01) continue;  // too close to the fold to call
      if (rd > 0.497) {
        ++outside;
        EXPECT_EQ(out.instance_id.at<int32_t>(v, u), 0) << u << "," << v;
        EXPECT_EQ(out.depth_mm.at<uint16_t>(v, u), 0);
        EXPECT_EQ(out.bgr.at<cv::Vec3b>(v, u), cv::Vec3b(0, 0, 0));
      } else {
        EXPECT_EQ(out.instance_id.at<int32_t>(v, u), 4) << u << "," << v;
      }
    }
  }
  ASSERT_GT(outside, 1000);
  EXPECT_GE(out.summary.num_invalid_pixels, outside);
  EXPECT_EQ(out.summary.num_rays + out.summary.num_invalid_pixels, 120 * 90);
  EXPECT_EQ(out.summary.num_hits, out.summary.num_rays);
}

TEST(RendererTest, BadScenesAndOptionsAreRejected) {
  const auto square = Share(MakeGroundSquare());
  {
    RenderScene scene;
    scene.objects.push_back(RenderObject{.mesh = nullptr, .instance_id = 1});
    EXPECT_THROW(Renderer{scene}, InputError);
  }
  {
    RenderScene scene;
    scene.objects.push_back(RenderObject{.mesh = square, .instance_id = 0});
    EXPECT_THROW(Renderer{scene}, InputError);
  }
  {
    TriangleMesh broken = MakeGroundSquare();
    broken.triangles.emplace_back(0, 1, 4);
    RenderScene scene;
    scene.objects.push_back(RenderObject{.mesh = Share(broken), .instance_id = 1});
    EXPECT_THROW(Renderer{scene}, InputError);
  }
  {
    RenderScene scene;
    Eigen::Affine3d collapsed = Eigen::Affine3d::Identity();
    collapsed.linear().setZero();
    scene.objects.push_back(RenderObject{.mesh = square, .world_from_object = collapsed, .instance_id = 1});
    EXPECT_THROW(Renderer{scene}, InputError);
  }
  RenderScene scene;
  scene.objects.push_back(RenderObject{.mesh = square, .instance_id = 1});
  EXPECT_THROW(Renderer(scene, RendererOptions{.num_build_threads = -1}), UsageError);
  const Renderer renderer(scene);
  const Camera camera = PinholeCamera(8, 6, 10.0);
  EXPECT_THROW(renderer.Render(camera, Pose{}, RenderOptions{.num_threads = 0}), UsageError);
  EXPECT_THROW(renderer.Render(camera, Pose{}, RenderOptions{.ray_packet_size = 3}), UsageError);
  EXPECT_THROW(renderer.Render(camera, Pose{}, RenderOptions{.ambient = 1.5}), UsageError);
  EXPECT_THROW(renderer.Render(PinholeCamera(0, 6, 10.0), Pose{}, RenderOptions{}), UsageError);
}

}  // namespace
}  // namespace seereach::sim
