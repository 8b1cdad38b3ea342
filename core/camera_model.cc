#include "core/camera_model.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <Eigen/Dense>

namespace seereach {

namespace {

// Inverts OpenCV's radial-tangential distortion by Gauss-Newton.
std::optional<Eigen::Vector2d> UndistortOpenCv(const std::array<double, 5>& k, const Eigen::Vector2d& target) {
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

// Inverts Kannala-Brandt: Newton on theta in [0, pi/2) for
// theta_d(theta) = |target|, then r = tan(theta). Only solutions on the
// rising branch of theta_d (the lens's image) are returned.
std::optional<Eigen::Vector2d> UndistortFisheye(const std::array<double, 5>& k, const Eigen::Vector2d& target) {
  const double theta_d = target.norm();
  if (theta_d < 1e-12) return target;
  const auto f = [&](double t) {
    const double t2 = t * t;
    return t * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))));
  };
  const auto df = [&](double t) {
    const double t2 = t * t;
    return 1 + t2 * (3 * k[0] + t2 * (5 * k[1] + t2 * (7 * k[2] + t2 * 9 * k[3])));
  };
  constexpr double kHalfPi = 0.5 * std::numbers::pi;
  double theta = std::min(theta_d, 0.99 * kHalfPi);
  bool converged = false;
  for (int iter = 0; iter < 50 && !converged; ++iter) {
    const double slope = df(theta);
    if (!(slope > 0)) return std::nullopt;
    double next = theta - (f(theta) - theta_d) / slope;
    if (next >= kHalfPi) next = 0.5 * (theta + kHalfPi);
    if (next <= 0) next = 0.5 * theta;
    converged = std::abs(next - theta) < 1e-15 * (1 + theta) || std::abs(f(next) - theta_d) < 1e-15;
    theta = next;
  }
  if (!(std::abs(f(theta) - theta_d) < 1e-12) || !(df(theta) > 0) || !(theta < kHalfPi)) return std::nullopt;
  return target * (std::tan(theta) / theta_d);
}

// Inverts FOV in closed form: r = tan(r_d omega) / (2 tan(omega / 2)),
// defined while r_d omega < pi / 2.
std::optional<Eigen::Vector2d> UndistortFov(double omega, const Eigen::Vector2d& target) {
  const double a = 2.0 * std::tan(0.5 * omega) / omega;
  const double r_d = target.norm();
  if (r_d < 1e-12) return target / a;
  if (!(r_d * omega < 0.5 * std::numbers::pi)) return std::nullopt;
  return target * (std::tan(r_d * omega) / (a * omega * r_d));
}

// A value with its gradient in the two normalised coordinates: forward-mode
// derivatives through the templated distortion models (what they need).
struct Dual {
  double v = 0;
  Eigen::Vector2d d = Eigen::Vector2d::Zero();
  Dual() = default;
  explicit Dual(double value) : v(value) {}
  Dual(double value, const Eigen::Vector2d& grad) : v(value), d(grad) {}
};
Dual operator+(const Dual& a, const Dual& b) { return {a.v + b.v, a.d + b.d}; }
Dual operator-(const Dual& a, const Dual& b) { return {a.v - b.v, a.d - b.d}; }
Dual operator*(const Dual& a, const Dual& b) { return {a.v * b.v, b.v * a.d + a.v * b.d}; }
Dual operator/(const Dual& a, const Dual& b) { return {a.v / b.v, (a.d - (a.v / b.v) * b.d) / b.v}; }
bool operator<(const Dual& a, const Dual& b) { return a.v < b.v; }
Dual sqrt(const Dual& a) {
  const double r = std::sqrt(a.v);
  return {r, a.d / (2 * r)};
}
Dual atan(const Dual& a) { return {std::atan(a.v), a.d / (1 + a.v * a.v)}; }

}  // namespace

std::optional<Eigen::Vector2d> UnprojectToNormalized(const Camera& camera, const Eigen::Vector2d& pixel) {
  const Eigen::Vector2d target((pixel.x() - camera.cx) / camera.fx, (pixel.y() - camera.cy) / camera.fy);
  switch (camera.model) {
    case CameraModelType::kPinhole: return target;
    case CameraModelType::kOpenCV: return UndistortOpenCv(camera.distortion, target);
    case CameraModelType::kOpenCVFisheye: return UndistortFisheye(camera.distortion, target);
    case CameraModelType::kFov: return UndistortFov(camera.distortion[0], target);
  }
  return std::nullopt;
}

Eigen::Vector2d NormalizedToPixel(const Camera& camera, const Eigen::Vector2d& normalized) {
  double xd, yd;
  ApplyDistortion(camera, normalized.x(), normalized.y(), &xd, &yd);
  return Eigen::Vector2d(camera.fx * xd + camera.cx, camera.fy * yd + camera.cy);
}

Eigen::Matrix2d NormalizedToPixelJacobian(const Camera& camera, const Eigen::Vector2d& normalized) {
  if (camera.model == CameraModelType::kPinhole) return Eigen::Vector2d(camera.fx, camera.fy).asDiagonal();
  // Forward-mode derivatives through the same templated distortion that
  // projects (the association evaluates this for every predicted keypoint).
  const Dual x(normalized.x(), Eigen::Vector2d::UnitX()), y(normalized.y(), Eigen::Vector2d::UnitY());
  Dual xd, yd;
  ApplyDistortion(camera, x, y, &xd, &yd);
  Eigen::Matrix2d j;
  j.row(0) = camera.fx * xd.d.transpose();
  j.row(1) = camera.fy * yd.d.transpose();
  return j;
}

bool InUnfoldedRegion(const Camera& camera, const Eigen::Vector2d& normalized) {
  if (camera.model == CameraModelType::kPinhole) return true;
  if (camera.model == CameraModelType::kOpenCV) {
    const auto& k = camera.distortion;
    const double r2 = normalized.squaredNorm();
    if (!(1.0 + r2 * (k[0] + r2 * (k[1] + r2 * k[4])) > 0.0)) return false;
  }
  return NormalizedToPixelJacobian(camera, normalized).determinant() > 0.0;
}

std::optional<Eigen::Vector3d> PixelRayCam(const Camera& camera, const Eigen::Vector2d& pixel) {
  const auto n = UnprojectToNormalized(camera, pixel);
  if (!n) return std::nullopt;
  return Eigen::Vector3d(n->x(), n->y(), 1.0).normalized();
}

bool IsInsideImage(const Camera& camera, const Eigen::Vector2d& pixel) {
  // Pixel centres are at integer coordinates (OpenCV), so the image spans
  // [-0.5, width - 0.5) x [-0.5, height - 0.5).
  return pixel.x() >= -0.5 && pixel.y() >= -0.5 && pixel.x() < camera.width - 0.5 && pixel.y() < camera.height - 0.5;
}

}  // namespace seereach
