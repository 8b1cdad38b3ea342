#include "core/camera_model.h"

#include <cmath>

#include <Eigen/Dense>

namespace seereach {

std::optional<Eigen::Vector2d> UnprojectToNormalized(const Camera& camera,
                                                     const Eigen::Vector2d& pixel) {
  const Eigen::Vector2d target((pixel.x() - camera.cx) / camera.fx, (pixel.y() - camera.cy) / camera.fy);
  if (camera.model == CameraModelType::kPinhole) return target;
  const auto& k = camera.distortion;
  Eigen::Vector2d p = target;
  for (int iter = 0; iter < 50; ++iter) {
    const double x = p.x(), y = p.y();
    const double r2 = x * x + y * y;
    const double radial = 1 + r2 * (k[0] + r2 * (k[1] + r2 * k[4]));
    const double dradial = k[0] + r2 * (2 * k[1] + 3 * r2 * k[4]);  // d radial / d r2
    double xd, yd;
    DistortNormalized(k, x, y, &xd, &yd);
    const Eigen::Vector2d residual(xd - target.x(), yd - target.y());
    if (residual.norm() < 1e-14) return p;
    Eigen::Matrix2d J;
    J(0, 0) = radial + x * dradial * 2 * x + 2 * k[2] * y + k[3] * 6 * x;
    J(0, 1) = x * dradial * 2 * y + 2 * k[2] * x + k[3] * 2 * y;
    J(1, 0) = y * dradial * 2 * x + k[2] * 2 * x + 2 * k[3] * y;
    J(1, 1) = radial + y * dradial * 2 * y + k[2] * 6 * y + 2 * k[3] * x;
    const double det = J.determinant();
    if (!std::isfinite(det) || std::abs(det) < 1e-12) return std::nullopt;
    p -= J.inverse() * residual;
    if (!p.allFinite()) return std::nullopt;
  }
  double xd, yd;
  DistortNormalized(k, p.x(), p.y(), &xd, &yd);
  if (std::hypot(xd - target.x(), yd - target.y()) > 1e-9) return std::nullopt;
  return p;
}

std::optional<Eigen::Vector3d> PixelRayCam(const Camera& camera, const Eigen::Vector2d& pixel) {
  const auto n = UnprojectToNormalized(camera, pixel);
  if (!n) return std::nullopt;
  return Eigen::Vector3d(n->x(), n->y(), 1.0).normalized();
}

bool IsInsideImage(const Camera& camera, const Eigen::Vector2d& pixel) {
  // Pixel centres are at integer coordinates (OpenCV), so the image spans
  // [-0.5, width - 0.5) x [-0.5, height - 0.5).
  return pixel.x() >= -0.5 && pixel.y() >= -0.5 && pixel.x() < camera.width - 0.5 &&
         pixel.y() < camera.height - 0.5;
}

}  // namespace seereach
