#pragma once
// Camera models: pinhole and OpenCV radial-tangential (k1, k2, p1, p2, k3).
//
// Projection is templated on the scalar type so Ceres autodiff (Jets) works
// through it. Unprojection inverts the distortion iteratively (Gauss-Newton
// on the 2x2 distortion Jacobian, which converges where OpenCV's fixed-point
// iteration can stall for strong distortion).

#include <array>
#include <optional>

#include <Eigen/Core>

#include "core/session.h"

namespace seereach {

// Applies distortion to normalised image coordinates (x, y) = (X/Z, Y/Z).
template <typename T>
void DistortNormalized(const std::array<double, 5>& k, const T& x, const T& y, T* xd, T* yd) {
  const T r2 = x * x + y * y;
  const T radial = T(1.0) + r2 * (T(k[0]) + r2 * (T(k[1]) + r2 * T(k[4])));
  *xd = x * radial + T(2.0 * k[2]) * x * y + T(k[3]) * (r2 + T(2.0) * x * x);
  *yd = y * radial + T(k[2]) * (r2 + T(2.0) * y * y) + T(2.0 * k[3]) * x * y;
}

// Projects a point in camera coordinates to pixels. Returns false when the
// point is not in front of the camera (z <= 0); the pixel is left unset.
template <typename T>
bool ProjectCamPoint(const Camera& camera, const T* point_cam, T* pixel) {
  if (!(point_cam[2] > T(0.0))) return false;
  const T x = point_cam[0] / point_cam[2];
  const T y = point_cam[1] / point_cam[2];
  T xd = x, yd = y;
  if (camera.model == CameraModelType::kOpenCV) DistortNormalized(camera.distortion, x, y, &xd, &yd);
  pixel[0] = T(camera.fx) * xd + T(camera.cx);
  pixel[1] = T(camera.fy) * yd + T(camera.cy);
  return true;
}

inline std::optional<Eigen::Vector2d> ProjectCamPoint(const Camera& camera,
                                                      const Eigen::Vector3d& point_cam) {
  Eigen::Vector2d px;
  if (!ProjectCamPoint(camera, point_cam.data(), px.data())) return std::nullopt;
  return px;
}

// World point through a world_from_cam pose.
inline std::optional<Eigen::Vector2d> ProjectWorldPoint(const Camera& camera,
                                                        const Pose& world_from_cam,
                                                        const Eigen::Vector3d& point_world) {
  return ProjectCamPoint(camera, world_from_cam.Inverse() * point_world);
}

// Pixel to normalised coordinates (x, y) with z = 1, undoing distortion.
// Returns nullopt if the iteration does not converge (outside the region
// where the distortion model is invertible).
std::optional<Eigen::Vector2d> UnprojectToNormalized(const Camera& camera,
                                                     const Eigen::Vector2d& pixel);

// Unit ray direction in camera coordinates for a pixel.
std::optional<Eigen::Vector3d> PixelRayCam(const Camera& camera, const Eigen::Vector2d& pixel);

bool IsInsideImage(const Camera& camera, const Eigen::Vector2d& pixel);

}  // namespace seereach
