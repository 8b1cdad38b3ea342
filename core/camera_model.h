#pragma once
// Camera models: pinhole, OpenCV radial-tangential (k1, k2, p1, p2, k3),
// OpenCV fisheye (Kannala-Brandt, k1..k4) and FOV (omega), with COLMAP's and
// OpenCV's definitions.
//
// Projection is templated on the scalar type so Ceres autodiff (Jets) works
// through it. Unprojection inverts the distortion iteratively (Gauss-Newton
// on the 2x2 distortion Jacobian, which converges where OpenCV's fixed-point
// iteration can stall for strong distortion; Newton on the radius for the
// radially symmetric models).

#include <array>
#include <cmath>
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

// Kannala-Brandt: the ray at angle theta = atan(r) from the axis lands at
// radius theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 +
// k4 theta^8). Near the axis theta_d / r = 1 + (k1 - 1/3) r^2 + O(r^4), used
// below r = 1e-5 where the division loses precision (and Jets' sqrt at 0 has
// no derivative).
template <typename T>
void DistortFisheyeNormalized(const std::array<double, 5>& k, const T& x, const T& y, T* xd, T* yd) {
  using std::atan;
  using std::sqrt;
  const T r2 = x * x + y * y;
  T scale;
  if (r2 < T(1e-10)) {
    scale = T(1.0) + (T(k[0]) - T(1.0 / 3.0)) * r2;
  } else {
    const T r = sqrt(r2);
    const T theta = atan(r);
    const T t2 = theta * theta;
    const T theta_d = theta * (T(1.0) + t2 * (T(k[0]) + t2 * (T(k[1]) + t2 * (T(k[2]) + t2 * T(k[3])))));
    scale = theta_d / r;
  }
  *xd = x * scale;
  *yd = y * scale;
}

// FOV (Devernay and Faugeras 2001): r_d = atan(2 r tan(omega / 2)) / omega.
// Near the axis r_d / r = a (1 - a^2 omega^2 r^2 / 3) with
// a = 2 tan(omega / 2) / omega.
template <typename T>
void DistortFovNormalized(double omega, const T& x, const T& y, T* xd, T* yd) {
  using std::atan;
  using std::sqrt;
  const double a = 2.0 * std::tan(0.5 * omega) / omega;
  const T r2 = x * x + y * y;
  T scale;
  if (r2 < T(1e-10)) {
    scale = T(a) * (T(1.0) - T(a * a * omega * omega / 3.0) * r2);
  } else {
    const T r = sqrt(r2);
    scale = atan(T(a * omega) * r) / (T(omega) * r);
  }
  *xd = x * scale;
  *yd = y * scale;
}

// Normalised undistorted (x, y) = (X/Z, Y/Z) to normalised distorted
// coordinates, for any model.
template <typename T>
void ApplyDistortion(const Camera& camera, const T& x, const T& y, T* xd, T* yd) {
  if (camera.model == CameraModelType::kOpenCV) {
    DistortNormalized(camera.distortion, x, y, xd, yd);
  } else if (camera.model == CameraModelType::kOpenCVFisheye) {
    DistortFisheyeNormalized(camera.distortion, x, y, xd, yd);
  } else if (camera.model == CameraModelType::kFov) {
    DistortFovNormalized(camera.distortion[0], x, y, xd, yd);
  } else {
    *xd = x;
    *yd = y;
  }
}

// Projects a point in camera coordinates to pixels. Returns false when the
// point is not in front of the camera (z <= 0); the pixel is left unset.
// The fisheye models project z > 0 only: a session's depth is z-depth, and
// rays at 90 degrees or more from the axis have none.
template <typename T>
bool ProjectCamPoint(const Camera& camera, const T* point_cam, T* pixel) {
  if (!(point_cam[2] > T(0.0))) return false;
  const T x = point_cam[0] / point_cam[2];
  const T y = point_cam[1] / point_cam[2];
  T xd, yd;
  ApplyDistortion(camera, x, y, &xd, &yd);
  pixel[0] = T(camera.fx) * xd + T(camera.cx);
  pixel[1] = T(camera.fy) * yd + T(camera.cy);
  return true;
}

inline std::optional<Eigen::Vector2d> ProjectCamPoint(const Camera& camera, const Eigen::Vector3d& point_cam) {
  Eigen::Vector2d px;
  if (!ProjectCamPoint(camera, point_cam.data(), px.data())) return std::nullopt;
  return px;
}

// World point through a world_from_cam pose.
inline std::optional<Eigen::Vector2d> ProjectWorldPoint(const Camera& camera, const Pose& world_from_cam,
                                                        const Eigen::Vector3d& point_world) {
  return ProjectCamPoint(camera, world_from_cam.Inverse() * point_world);
}

// Pixel to normalised coordinates (x, y) with z = 1, undoing distortion.
// Returns nullopt if the iteration does not converge (outside the region
// where the distortion model is invertible).
std::optional<Eigen::Vector2d> UnprojectToNormalized(const Camera& camera, const Eigen::Vector2d& pixel);

// Normalised undistorted coordinates to pixels (no visibility check).
Eigen::Vector2d NormalizedToPixel(const Camera& camera, const Eigen::Vector2d& normalized);

// d pixel / d normalised (undistorted) coordinates at a normalised point:
// maps a pixel covariance to normalised units (its inverse) and back.
Eigen::Matrix2d NormalizedToPixelJacobian(const Camera& camera, const Eigen::Vector2d& normalized);

// Whether the model is unfolded at the normalised point: the distortion's
// Jacobian has a positive determinant (and, for OPENCV, the radial factor is
// positive). Strong radial terms make a model fold back (points further off
// axis map nearer the centre again); unprojections there are not what the
// lens sees.
bool InUnfoldedRegion(const Camera& camera, const Eigen::Vector2d& normalized);

// Unit ray direction in camera coordinates for a pixel.
std::optional<Eigen::Vector3d> PixelRayCam(const Camera& camera, const Eigen::Vector2d& pixel);

bool IsInsideImage(const Camera& camera, const Eigen::Vector2d& pixel);

}  // namespace seereach
