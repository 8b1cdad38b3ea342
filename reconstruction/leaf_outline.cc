#include "reconstruction/leaf_outline.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <Eigen/Geometry>

namespace seereach {

std::vector<Eigen::Vector3d> LeafOutline::VerticesWorld(const Eigen::Vector3d& centre_world,
                                                        const Eigen::Vector3d& normal_world) const {
  const Eigen::Vector3d x = frame_x_world;
  const Eigen::Vector3d y = normal_world.cross(x);
  std::vector<Eigen::Vector3d> out;
  out.reserve(angle_rad.size());
  for (size_t i = 0; i < angle_rad.size(); ++i) {
    out.push_back(centre_world + radius_m[i] * (std::cos(angle_rad[i]) * x + std::sin(angle_rad[i]) * y));
  }
  return out;
}

LeafOutline MeasureLeafOutline(const std::vector<Eigen::Vector3d>& points_world, const std::vector<int>& view_of_point,
                               const Eigen::Vector3d& centre_world, const Eigen::Vector3d& normal_world,
                               const LeafOutlineOptions& options) {
  LeafOutline outline;
  outline.num_rays = options.num_rays;
  const Eigen::Vector3d n = normal_world.normalized();
  Eigen::Vector3d x = Eigen::Vector3d::UnitZ() - Eigen::Vector3d::UnitZ().dot(n) * n;
  if (x.norm() < 1e-6) x = Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitX().dot(n) * n;
  x.normalize();
  outline.frame_x_world = x;
  if (options.num_rays <= 0 || points_world.empty()) return outline;
  const Eigen::Vector3d y = n.cross(x);
  std::vector<Eigen::Vector2d> q;
  q.reserve(points_world.size());
  for (const Eigen::Vector3d& p : points_world) q.emplace_back((p - centre_world).dot(x), (p - centre_world).dot(y));
  int num_views = 0;
  for (int v : view_of_point) num_views = std::max(num_views, v + 1);
  std::vector<double> per_view(num_views), edges;
  for (int i = 0; i < options.num_rays; ++i) {
    const double a = -M_PI + 2.0 * M_PI * i / options.num_rays;
    const Eigen::Vector2d dir(std::cos(a), std::sin(a));
    std::fill(per_view.begin(), per_view.end(), 0.0);
    for (size_t k = 0; k < q.size(); ++k) {
      const Eigen::Vector2d& p = q[k];
      const double along = p.dot(dir);
      if (along > per_view[view_of_point[k]] && std::abs(p.x() * dir.y() - p.y() * dir.x()) <= options.half_width_m) {
        per_view[view_of_point[k]] = along;
      }
    }
    const double farthest = *std::max_element(per_view.begin(), per_view.end());
    if (farthest <= 0) continue;
    // The views that saw the outline there (not a leaf in front of it):
    // their edges differ by registration and depth noise, so the union's
    // farthest point overshoots; their median does not.
    edges.clear();
    for (double r : per_view) {
      if (r > 0 && r >= farthest - options.view_tolerance_m) edges.push_back(r);
    }
    std::sort(edges.begin(), edges.end());
    const size_t m = edges.size();
    const double median = m % 2 == 1 ? edges[m / 2] : 0.5 * (edges[m / 2 - 1] + edges[m / 2]);
    outline.angle_rad.push_back(a);
    outline.radius_m.push_back(median);
  }
  return outline;
}

std::string CheckLeafOutline(const LeafOutline& outline, const Eigen::Vector3d& normal_world) {
  if (outline.num_rays < 3) return "num_rays must be at least 3";
  if (outline.angle_rad.size() != outline.radius_m.size()) return "angles_rad and radii_m differ in length";
  if (outline.angle_rad.size() < 3) return "fewer than 3 vertices";
  if (outline.angle_rad.size() > static_cast<size_t>(outline.num_rays)) return "more vertices than rays";
  if (!outline.frame_x_world.allFinite() || std::abs(outline.frame_x_world.norm() - 1.0) > 1e-6) {
    return "frame_x is not a unit vector";
  }
  if (std::abs(outline.frame_x_world.dot(normal_world.normalized())) > 1e-6) return "frame_x is not in the leaf plane";
  for (size_t i = 0; i < outline.angle_rad.size(); ++i) {
    const double a = outline.angle_rad[i], r = outline.radius_m[i];
    char buf[160];
    if (!(std::isfinite(a) && a >= -M_PI && a < M_PI)) {
      std::snprintf(buf, sizeof buf, "angle %zu (%g) is outside [-pi, pi)", i, a);
      return buf;
    }
    if (i > 0 && !(a > outline.angle_rad[i - 1])) {
      std::snprintf(buf, sizeof buf, "angles are not strictly increasing at %zu", i);
      return buf;
    }
    if (!(std::isfinite(r) && r > 0)) {
      std::snprintf(buf, sizeof buf, "radius %zu (%g) is not a positive number", i, r);
      return buf;
    }
  }
  return {};
}

}  // namespace seereach
