// Camera models against OpenCV's own projectPoints and undistortPoints
// (cv::fisheye's for OPENCV_FISHEYE) and, for FOV, its closed form.

#include <cmath>
#include <numbers>

#include <ceres/jet.h>
#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>

#include "core/camera_model.h"
#include "core/rng.h"
#include "io/colmap_io.h"
#include "tests/support/fixtures.h"

namespace seereach {
namespace {

Camera OpenCvCamera() {
  Camera c;
  c.model = CameraModelType::kOpenCV;
  c.width = 640;
  c.height = 480;
  c.fx = 520.5;
  c.fy = 518.0;
  c.cx = 321.3;
  c.cy = 238.7;
  c.distortion = {-0.21, 0.05, 0.0011, -0.0007, 0.012};
  return c;
}

cv::Mat CameraMatrix(const Camera& c) { return (cv::Mat_<double>(3, 3) << c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1); }

cv::Mat DistCoeffs(const Camera& c) {
  return (cv::Mat_<double>(1, 5) << c.distortion[0], c.distortion[1], c.distortion[2], c.distortion[3],
          c.distortion[4]);
}

TEST(CameraModel, ProjectionMatchesOpenCvProjectPoints) {
  const Camera cam = OpenCvCamera();
  Rng rng(7);
  std::vector<cv::Point3d> object;
  for (int i = 0; i < 200; ++i) {
    const double z = rng.Uniform(0.3, 3.0);
    // One draw per statement, in GCC's order (core/rng.h).
    const double y = rng.Uniform(-0.4, 0.4) * z;
    const double x = rng.Uniform(-0.5, 0.5) * z;
    object.emplace_back(x, y, z);
  }
  std::vector<cv::Point2d> projected;
  cv::projectPoints(object, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), CameraMatrix(cam), DistCoeffs(cam), projected);
  for (size_t i = 0; i < object.size(); ++i) {
    const auto px = ProjectCamPoint(cam, Eigen::Vector3d(object[i].x, object[i].y, object[i].z));
    ASSERT_TRUE(px.has_value());
    EXPECT_NEAR(px->x(), projected[i].x, 1e-9);
    EXPECT_NEAR(px->y(), projected[i].y, 1e-9);
  }
}

TEST(CameraModel, UnprojectionMatchesOpenCvUndistortPoints) {
  const Camera cam = OpenCvCamera();
  Rng rng(8);
  std::vector<cv::Point2d> pixels;
  for (int i = 0; i < 200; ++i) {
    // One draw per statement, in GCC's order (core/rng.h).
    const double y = rng.Uniform(20, 460);
    pixels.emplace_back(rng.Uniform(20, 620), y);
  }
  std::vector<cv::Point2d> normalized;
  // Enough iterations for OpenCV's fixed-point scheme to converge fully.
  cv::undistortPoints(pixels, normalized, CameraMatrix(cam), DistCoeffs(cam), cv::noArray(), cv::noArray(),
                      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 200, 1e-15));
  for (size_t i = 0; i < pixels.size(); ++i) {
    const auto n = UnprojectToNormalized(cam, Eigen::Vector2d(pixels[i].x, pixels[i].y));
    ASSERT_TRUE(n.has_value());
    EXPECT_NEAR(n->x(), normalized[i].x, 1e-8);
    EXPECT_NEAR(n->y(), normalized[i].y, 1e-8);
    // And the round trip through our own projection is exact.
    const auto px = ProjectCamPoint(cam, Eigen::Vector3d(n->x(), n->y(), 1.0));
    EXPECT_NEAR(px->x(), pixels[i].x, 1e-9);
    EXPECT_NEAR(px->y(), pixels[i].y, 1e-9);
  }
}

// The OpenCV camera's image and principal point with a wide-angle lens.
Camera FisheyeCamera() {
  Camera c = OpenCvCamera();
  c.model = CameraModelType::kOpenCVFisheye;
  c.fx = 260.5;
  c.fy = 259.0;
  c.distortion = {0.012, -0.031, 0.024, -0.0061, 0.0};
  return c;
}

cv::Vec4d FisheyeCoeffs(const Camera& c) {
  return cv::Vec4d(c.distortion[0], c.distortion[1], c.distortion[2], c.distortion[3]);
}

// Points up to 75 degrees off the axis, and a few within 1e-6 rad of it
// (the series branch).
std::vector<cv::Point3d> WideAnglePoints(uint64_t seed) {
  Rng rng(seed);
  std::vector<cv::Point3d> object;
  for (int i = 0; i < 300; ++i) {
    // rng-order: one arm of ?: draws.
    const double theta = i < 5 ? rng.Uniform(0.0, 1e-6) : rng.Uniform(0.0, 75.0) * std::numbers::pi / 180.0;
    const double phi = rng.Uniform(-std::numbers::pi, std::numbers::pi);
    const double range = rng.Uniform(0.3, 3.0);
    object.emplace_back(range * std::sin(theta) * std::cos(phi), range * std::sin(theta) * std::sin(phi),
                        range * std::cos(theta));
  }
  return object;
}

TEST(CameraModel, FisheyeProjectionMatchesOpenCvFisheyeProjectPoints) {
  const Camera cam = FisheyeCamera();
  const std::vector<cv::Point3d> object = WideAnglePoints(9);
  std::vector<cv::Point2d> projected;
  cv::fisheye::projectPoints(object, projected, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cv::Matx33d(CameraMatrix(cam)),
                             FisheyeCoeffs(cam));
  for (size_t i = 0; i < object.size(); ++i) {
    const auto px = ProjectCamPoint(cam, Eigen::Vector3d(object[i].x, object[i].y, object[i].z));
    ASSERT_TRUE(px.has_value());
    EXPECT_NEAR(px->x(), projected[i].x, 1e-9) << i;
    EXPECT_NEAR(px->y(), projected[i].y, 1e-9) << i;
  }
}

TEST(CameraModel, FisheyeUnprojectionMatchesOpenCvFisheyeUndistortPoints) {
  const Camera cam = FisheyeCamera();
  Rng rng(10);
  std::vector<cv::Point2d> pixels;
  for (int i = 0; i < 300; ++i) {
    // One draw per statement, in GCC's order (core/rng.h).
    const double y = rng.Uniform(0, 479);
    pixels.emplace_back(rng.Uniform(0, 639), y);
  }
  std::vector<cv::Point2d> normalized;
  cv::fisheye::undistortPoints(pixels, normalized, cv::Matx33d(CameraMatrix(cam)), FisheyeCoeffs(cam), cv::noArray(),
                               cv::noArray(),
                               cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 200, 1e-15));
  for (size_t i = 0; i < pixels.size(); ++i) {
    const auto n = UnprojectToNormalized(cam, Eigen::Vector2d(pixels[i].x, pixels[i].y));
    ASSERT_TRUE(n.has_value()) << i;
    EXPECT_NEAR(n->x(), normalized[i].x, 1e-8 * (1 + std::abs(normalized[i].x))) << i;
    EXPECT_NEAR(n->y(), normalized[i].y, 1e-8 * (1 + std::abs(normalized[i].y))) << i;
    const auto px = ProjectCamPoint(cam, Eigen::Vector3d(n->x(), n->y(), 1.0));
    EXPECT_NEAR(px->x(), pixels[i].x, 1e-9) << i;
    EXPECT_NEAR(px->y(), pixels[i].y, 1e-9) << i;
  }
}

// The real Intel RealSense T265 calibration of the kapture sample (848x800,
// f = 285 px): the image corners lie beyond 90 degrees, where a z-depth
// camera has no ray, and every pixel inside round-trips.
TEST(CameraModel, RealT265FisheyeCalibrationRoundTripsInsideItsImageCircle) {
  const auto cameras_txt = test_support::ThirdPartyFixture("colmap/kapture_t265_opencv_fisheye/colmap/cameras.txt");
  if (!std::filesystem::exists(cameras_txt)) GTEST_SKIP() << "missing fixture " << cameras_txt;
  const std::vector<ColmapCamera> colmap = ReadColmapCamerasText(cameras_txt);
  ASSERT_EQ(colmap.size(), 2u);
  const Camera cam = CameraFromColmap(colmap[0], cameras_txt.string());
  ASSERT_EQ(cam.model, CameraModelType::kOpenCVFisheye);
  EXPECT_EQ(cam.width, 848);
  EXPECT_DOUBLE_EQ(cam.cx, 424.355 - 0.5);  // COLMAP's pixel centres are at +0.5
  EXPECT_EQ(cam.distortion[3], 0.005);
  int inside = 0, outside = 0;
  for (int y = 0; y < cam.height; y += 7) {
    for (int x = 0; x < cam.width; x += 7) {
      const Eigen::Vector2d pixel(x, y);
      const auto n = UnprojectToNormalized(cam, pixel);
      if (!n) {
        ++outside;
        continue;
      }
      ++inside;
      const auto back = ProjectCamPoint(cam, Eigen::Vector3d(n->x(), n->y(), 1.0));
      ASSERT_TRUE(back.has_value());
      EXPECT_LT((*back - pixel).norm(), 1e-8) << x << " " << y;
    }
  }
  EXPECT_FALSE(UnprojectToNormalized(cam, Eigen::Vector2d(0, 0)).has_value());  // 2.0 rad off axis
  EXPECT_GT(inside, 9000);
  EXPECT_GT(outside, 500);
}

// FOV: r_d = atan(2 r tan(omega/2)) / omega, checked at hand-computed radii;
// the inverse is exact, and the near-axis series joins the closed form.
TEST(CameraModel, FovModelFollowsItsClosedFormBothWays) {
  Camera cam;
  cam.model = CameraModelType::kFov;
  cam.width = 640;
  cam.height = 480;
  cam.fx = 300;
  cam.fy = 301;
  cam.cx = 319.5;
  cam.cy = 239.5;
  const double omega = 0.93;
  cam.distortion = {omega, 0, 0, 0, 0};
  for (double r : {1e-7, 1e-4, 0.2, 0.7, 1.5}) {
    const double r_d = std::atan(2 * r * std::tan(omega / 2)) / omega;
    // A point at angle 30 degrees around the axis, at normalised radius r.
    const double c = std::cos(0.5236), s = std::sin(0.5236);
    const auto px = ProjectCamPoint(cam, Eigen::Vector3d(r * c, r * s, 1.0));
    ASSERT_TRUE(px.has_value());
    EXPECT_NEAR(px->x(), 300 * r_d * c + 319.5, 1e-10) << r;
    EXPECT_NEAR(px->y(), 301 * r_d * s + 239.5, 1e-10) << r;
    const auto n = UnprojectToNormalized(cam, *px);
    ASSERT_TRUE(n.has_value());
    EXPECT_NEAR(n->x(), r * c, 1e-12 * (1 + r)) << r;
    EXPECT_NEAR(n->y(), r * s, 1e-12 * (1 + r)) << r;
  }
  // r_d omega = pi/2 is a ray at infinity: nothing beyond it unprojects.
  const double r_d_limit = 0.5 * std::numbers::pi / omega;
  EXPECT_FALSE(UnprojectToNormalized(cam, Eigen::Vector2d(319.5 + 300 * r_d_limit * 1.01, 239.5)).has_value());
}

// Ceres differentiates through the projection: the Jet derivative equals a
// central difference of the double projection, for every model, at the axis
// (the series branches) and off it.
TEST(CameraModel, AutodiffThroughEveryModelMatchesFiniteDifferences) {
  using Jet = ceres::Jet<double, 3>;
  Camera fov = FisheyeCamera();
  fov.model = CameraModelType::kFov;
  fov.distortion = {0.8, 0, 0, 0, 0};
  for (const Camera& cam : {OpenCvCamera(), FisheyeCamera(), fov}) {
    for (const Eigen::Vector3d& p :
         {Eigen::Vector3d(0.4, -0.3, 1.2), Eigen::Vector3d(1e-7, -2e-7, 0.9), Eigen::Vector3d(-1.5, 0.9, 0.8)}) {
      if (cam.model == CameraModelType::kOpenCV && p.x() < -1) continue;  // beyond OpenCV's unfolded region
      Jet point[3], pixel[2];
      for (int k = 0; k < 3; ++k) point[k] = Jet(p[k], k);
      ASSERT_TRUE(ProjectCamPoint(cam, point, pixel));
      for (int k = 0; k < 3; ++k) {
        Eigen::Vector3d step = Eigen::Vector3d::Zero();
        step[k] = 1e-6;
        const Eigen::Vector2d d =
            (*ProjectCamPoint(cam, Eigen::Vector3d(p + step)) - *ProjectCamPoint(cam, Eigen::Vector3d(p - step))) /
            2e-6;
        for (int a = 0; a < 2; ++a) {
          EXPECT_NEAR(pixel[a].v[k], d[a], 1e-5 * (1 + std::abs(d[a])))
              << CameraModelName(cam.model) << " axis " << a << " d/dp" << k;
        }
      }
    }
  }
}

// The Jacobian that maps pixel noise into normalised units: exact for
// PINHOLE, and for FISHEYE it matches a finite difference of the projection.
// The forward-mode Jacobian against central differences of the projection,
// for every distorted model, off the axis and inside the near-axis series.
TEST(CameraModel, NormalizedToPixelJacobianMatchesCentralDifferences) {
  Camera fov = OpenCvCamera();
  fov.model = CameraModelType::kFov;
  fov.distortion = {1.7, 0, 0, 0, 0};
  for (const Camera& cam : {OpenCvCamera(), FisheyeCamera(), fov}) {
    for (const Eigen::Vector2d& n : {Eigen::Vector2d(0.31, -0.22), Eigen::Vector2d(-0.9, 0.6),
                                     Eigen::Vector2d(2e-6, -3e-6), Eigen::Vector2d(0, 0)}) {
      const Eigen::Matrix2d j = NormalizedToPixelJacobian(cam, n);
      constexpr double h = 1e-7;
      for (int axis = 0; axis < 2; ++axis) {
        const Eigen::Vector2d step = h * Eigen::Vector2d::Unit(axis);
        const Eigen::Vector2d central = (NormalizedToPixel(cam, n + step) - NormalizedToPixel(cam, n - step)) / (2 * h);
        EXPECT_LT((j.col(axis) - central).norm(), 1e-5 * central.norm())
            << CameraModelName(cam.model) << " at " << n.transpose() << " axis " << axis;
      }
    }
  }
}

TEST(CameraModel, NormalizedToPixelJacobianIsTheProjectionsDerivative) {
  Camera pinhole = OpenCvCamera();
  pinhole.model = CameraModelType::kPinhole;
  const Eigen::Matrix2d j = NormalizedToPixelJacobian(pinhole, Eigen::Vector2d(0.3, -0.2));
  EXPECT_NEAR(j(0, 0), pinhole.fx, 1e-6);
  EXPECT_NEAR(j(1, 1), pinhole.fy, 1e-6);
  EXPECT_NEAR(j(0, 1), 0, 1e-6);
  const Camera cam = FisheyeCamera();
  const Eigen::Vector2d n(1.1, -0.7);
  const Eigen::Matrix2d jf = NormalizedToPixelJacobian(cam, n);
  const Eigen::Vector2d px = NormalizedToPixel(cam, n);
  const auto projected = ProjectCamPoint(cam, Eigen::Vector3d(n.x(), n.y(), 1.0));
  EXPECT_LT((px - *projected).norm(), 1e-12);
  const Eigen::Vector2d dx = (NormalizedToPixel(cam, n + Eigen::Vector2d(1e-4, 0)) - px) / 1e-4;
  EXPECT_LT((jf.col(0) - dx).norm(), 1e-2);
  EXPECT_TRUE(InUnfoldedRegion(cam, n));
  // A fisheye whose theta_d turns back before 90 degrees is folded there.
  Camera folded = cam;
  folded.distortion = {-0.6, 0, 0, 0, 0};  // d theta_d / d theta = 1 - 1.8 theta^2 < 0 beyond 0.75 rad
  EXPECT_TRUE(InUnfoldedRegion(folded, Eigen::Vector2d(0.5, 0.0)));
  EXPECT_FALSE(InUnfoldedRegion(folded, Eigen::Vector2d(std::tan(1.0), 0.0)));
}

TEST(CameraModel, PointsBehindTheCameraDoNotProject) {
  const Camera cam = OpenCvCamera();
  EXPECT_FALSE(ProjectCamPoint(cam, Eigen::Vector3d(0.1, 0.1, -1.0)).has_value());
  EXPECT_FALSE(ProjectCamPoint(cam, Eigen::Vector3d(0.1, 0.1, 0.0)).has_value());
  EXPECT_FALSE(ProjectCamPoint(FisheyeCamera(), Eigen::Vector3d(0.1, 0.1, -1.0)).has_value());
}

}  // namespace
}  // namespace seereach
