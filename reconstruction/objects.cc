#include "reconstruction/objects.h"

#include <cmath>
#include <tuple>

#include <Eigen/Dense>

#include "core/camera_model.h"

namespace seereach {

RadiusEstimate EstimateBunchRadius(const Eigen::Vector3d& centre, const Eigen::Matrix3d& centre_covariance,
                                   const std::vector<BunchRimObservation>& observations) {
  RadiusEstimate out;
  std::vector<double> radii, weights;            // per view: radius, 1 / pixel-noise variance
  std::vector<Eigen::Vector3d> depth_gradients;  // d radius / d centre, per view
  int partial = 0;
  for (const BunchRimObservation& o : observations) {
    const Pose cam_from_world = o.world_from_cam.Inverse();
    const Eigen::Vector3d centre_cam = cam_from_world * centre;
    const double z = centre_cam.z();
    if (!(z > 0)) continue;
    const double s2 = o.sigma_px * o.sigma_px;
    // Normalised half-size estimates (pixels over focal length) and their variances.
    double info = 0, weighted = 0;
    auto add = [&](double half_normalized, double variance) {
      if (!(half_normalized > 0) || !std::isfinite(half_normalized)) return;
      info += 1.0 / variance;
      weighted += half_normalized / variance;
    };
    // Pairs (top, bottom) = (0, 1) along y and (left, right) = (2, 3) along x.
    // The lens's local magnification at the centre turns pixels into
    // normalised units (fx, fy for PINHOLE; a fisheye's shrinks off axis).
    const std::optional<Eigen::Vector2d> centre_px = ProjectCamPoint(*o.camera, centre_cam);
    const Eigen::Matrix2d magnification = NormalizedToPixelJacobian(*o.camera, centre_cam.head<2>() / z);
    for (const auto& [a, b, f, axis] :
         {std::tuple{0, 1, magnification(1, 1), 1}, std::tuple{2, 3, magnification(0, 0), 0}}) {
      if (o.rim_valid[a] && o.rim_valid[b]) {
        add(0.5 * (o.rim_px[b](axis) - o.rim_px[a](axis)) / f, 0.5 * s2 / (f * f));
        continue;
      }
      for (const int k : {a, b}) {
        if (!o.rim_valid[k] || !centre_px) continue;
        add(std::abs(o.rim_px[k](axis) - (*centre_px)(axis)) / f, 2.0 * s2 / (f * f));
      }
    }
    if (!(info > 0)) continue;
    const bool complete = o.rim_valid[0] && o.rim_valid[1] && o.rim_valid[2] && o.rim_valid[3];
    const double normalized_half = weighted / info;
    const double r = z * normalized_half;
    if (!std::isfinite(r)) continue;
    radii.push_back(r);
    weights.push_back(info / (z * z));
    depth_gradients.push_back(normalized_half * cam_from_world.rotation.toRotationMatrix().row(2).transpose());
    if (!complete) ++partial;
  }
  const int n = static_cast<int>(radii.size());
  if (n == 0) return out;
  double weight_sum = 0, mean = 0;
  Eigen::Vector3d depth_gradient = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    weight_sum += weights[i];
    mean += weights[i] * radii[i];
    depth_gradient += weights[i] * depth_gradients[i];
  }
  mean /= weight_sum;
  depth_gradient /= weight_sum;
  double variance = 1.0 / weight_sum + depth_gradient.dot(centre_covariance * depth_gradient);
  if (n >= 3) {
    double ss = 0;
    for (int i = 0; i < n; ++i) ss += weights[i] * (radii[i] - mean) * (radii[i] - mean);
    variance = std::max(variance, ss / weight_sum / (n - 1));
  }
  if (!std::isfinite(mean) || !std::isfinite(variance)) return out;
  out.ok = true;
  out.radius_m = mean;
  out.variance_m2 = variance;
  out.num_views = n;
  out.num_partial_views = partial;
  return out;
}

namespace {

// (centre, normal, radius) from the five points; `sign` orients the normal.
Eigen::Matrix<double, 7, 1> DiskParameters(const Eigen::Matrix<double, 15, 1>& x, double sign) {
  const Eigen::Vector3d c = x.segment<3>(0), tip = x.segment<3>(3), base = x.segment<3>(6), left = x.segment<3>(9),
                        right = x.segment<3>(12);
  const Eigen::Vector3d n = sign * (tip - base).cross(left - right).normalized();
  // The disk is the leaf's circumscribed disk (docs/cultivars.md), and the
  // tip of the middle lobe, the longest, is the rim point that touches it;
  // the petiole sinus (base) and side lobes lie inside, so averaging them
  // would shrink the disk (by ~18 % on the simulator's leaves).
  const double r = (tip - c).norm();
  Eigen::Matrix<double, 7, 1> out;
  out << c, n, r;
  return out;
}

}  // namespace

LeafDisk FitLeafDisk(const std::array<Eigen::Vector3d, 5>& points,
                     const std::optional<Eigen::MatrixXd>& joint_covariance, const Eigen::Vector3d& viewer) {
  Eigen::Matrix<double, 15, 1> x;
  for (int i = 0; i < 5; ++i) x.segment<3>(3 * i) = points[i];
  const Eigen::Vector3d raw_normal = (points[1] - points[2]).cross(points[3] - points[4]);
  const double sign = raw_normal.dot(viewer - points[0]) >= 0 ? 1.0 : -1.0;
  LeafDisk leaf;
  const Eigen::Matrix<double, 7, 1> p = DiskParameters(x, sign);
  leaf.centre = p.segment<3>(0);
  leaf.normal = p.segment<3>(3);
  leaf.radius_m = p(6);
  if (!(raw_normal.norm() > 1e-12 * std::pow(leaf.radius_m, 2)) || !p.allFinite()) {
    // Collinear rim points: no plane, so no normal and no covariance.
    leaf.flags.push_back("degenerate_rim");
    leaf.normal = Eigen::Vector3d::UnitZ();
    if (!std::isfinite(leaf.radius_m)) leaf.radius_m = 0;
    return leaf;
  }
  if (!joint_covariance || joint_covariance->rows() != 15 || joint_covariance->cols() != 15) return leaf;
  // Central differences; the fit is smooth away from collinear rims.
  Eigen::Matrix<double, 7, 15> jacobian;
  const double h = 1e-6 * std::max(leaf.radius_m, 1e-3);
  for (int k = 0; k < 15; ++k) {
    Eigen::Matrix<double, 15, 1> plus = x, minus = x;
    plus(k) += h;
    minus(k) -= h;
    jacobian.col(k) = (DiskParameters(plus, sign) - DiskParameters(minus, sign)) / (2 * h);
  }
  Matrix7d covariance = jacobian * *joint_covariance * jacobian.transpose();
  covariance = 0.5 * (covariance + covariance.transpose());
  if (covariance.allFinite()) leaf.covariance = covariance;
  return leaf;
}

bool LeafOccludesFrom(const Eigen::Vector3d& camera_centre, const Eigen::Vector3d& bunch_centre, double bunch_radius_m,
                      const Eigen::Vector3d& leaf_centre, double leaf_radius_m) {
  const Eigen::Vector3d to_bunch = bunch_centre - camera_centre;
  const double d = to_bunch.norm();
  if (!(d > 0)) return false;
  const Eigen::Vector3d u = to_bunch / d;
  const Eigen::Vector3d pb = leaf_centre - bunch_centre;
  const double l = -pb.dot(u);  // (B - P) . u
  if (!(l > 0 && l < d)) return false;
  const double lateral = (pb - pb.dot(u) * u).norm();
  return (lateral - leaf_radius_m) / (d - l) < bunch_radius_m / d;
}

}  // namespace seereach
