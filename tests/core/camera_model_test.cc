// Camera models against OpenCV's own projectPoints and undistortPoints.

#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>

#include "core/camera_model.h"
#include "core/rng.h"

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

cv::Mat CameraMatrix(const Camera& c) {
  return (cv::Mat_<double>(3, 3) << c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1);
}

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
    object.emplace_back(rng.Uniform(-0.5, 0.5) * z, rng.Uniform(-0.4, 0.4) * z, z);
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
  for (int i = 0; i < 200; ++i) pixels.emplace_back(rng.Uniform(20, 620), rng.Uniform(20, 460));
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

TEST(CameraModel, PointsBehindTheCameraDoNotProject) {
  const Camera cam = OpenCvCamera();
  EXPECT_FALSE(ProjectCamPoint(cam, Eigen::Vector3d(0.1, 0.1, -1.0)).has_value());
  EXPECT_FALSE(ProjectCamPoint(cam, Eigen::Vector3d(0.1, 0.1, 0.0)).has_value());
}

}  // namespace
}  // namespace seereach
