#include "reconstruction/leaf_outline.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <optional>
#include <utility>

#include <Eigen/Eigenvalues>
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

namespace {

// atan2(y, x) to within 1.51e-3 rad (a rational fit of atan on [0, 1],
// folded to the octants), without the library call's cost.
double FastAtan2(double y, double x) {
  const double ax = std::abs(x), ay = std::abs(y);
  const double z = std::min(ax, ay) / std::max(ax, ay);
  double a = M_PI_4 * z - z * (z - 1.0) * (0.2447 + 0.0663 * z);
  if (ay > ax) a = M_PI_2 - a;
  if (x < 0) a = M_PI - a;
  return y < 0 ? -a : a;
}
constexpr double kFastAtan2Error = 2e-3;  // bound used for the ray ranges

// Each view's edge along every ray (ray-major, rays × views; 0 where the
// view has no point in the ray's strip): its farthest point within
// half_width of the ray, on the ray's side. A point is tried only on the
// rays whose strips can hold it — within asin(half_width / ρ) of its angle,
// bounded above by (π/2)·half_width / ρ (asin is convex on [0, 1]), widened
// by the angle approximation's error and one ray either side — with the
// test every ray would apply, so the edges are those of trying every ray.
// Most points lie inside the outline, where the edges of their rays are
// already farther than they are: a first pass tries each point on its
// nearest ray only, and the second skips a point whose distance ρ (which
// bounds its distance along any ray) is within the smallest edge of its
// rays so far. A maximum does not depend on the order of its terms, so the
// edges are the same bits.
void ViewEdges(const std::vector<Eigen::Vector2d>& q, const std::vector<int>& view_of_point, int num_views,
               const std::vector<Eigen::Vector2d>& dirs, double half_width, std::vector<double>* edges) {
  const int num_rays = static_cast<int>(dirs.size());
  const double step = 2.0 * M_PI / num_rays;
  const double margin = 1.0 + kFastAtan2Error / step;
  edges->assign(static_cast<size_t>(num_rays) * num_views, 0.0);
  auto try_ray = [&](size_t k, int i) {
    const Eigen::Vector2d& p = q[k];
    const Eigen::Vector2d& dir = dirs[i];
    const double along = p.dot(dir);
    double& edge = (*edges)[static_cast<size_t>(i) * num_views + view_of_point[k]];
    if (along > edge && std::abs(p.x() * dir.y() - p.y() * dir.x()) <= half_width) edge = along;
  };
  // Per point: ρ and its ray window [lo, hi] (indices taken modulo num_rays).
  std::vector<double> rho(q.size());
  std::vector<std::pair<int, int>> window(q.size());
  for (size_t k = 0; k < q.size(); ++k) {
    const Eigen::Vector2d& p = q[k];
    rho[k] = p.norm();
    window[k] = {0, num_rays - 1};
    if (rho[k] > half_width) {
      const double f = (FastAtan2(p.y(), p.x()) + M_PI) / step;
      const double s = M_PI_2 * half_width / rho[k] / step + margin;
      const int lo = static_cast<int>(std::floor(f - s)), hi = static_cast<int>(std::ceil(f + s));
      if (hi - lo + 1 < num_rays) window[k] = {lo, hi};
      try_ray(k, ((static_cast<int>(std::lround(f)) % num_rays) + num_rays) % num_rays);
    }
  }
  // The smallest edge of each view over any run of rays: a sparse table,
  // level l holding the minimum over 2^l consecutive rays from each ray.
  int levels = 1;
  while ((2 << (levels - 1)) <= num_rays) ++levels;
  std::vector<double> table(static_cast<size_t>(levels) * num_rays * num_views);
  auto at = [&](int level, int ray, int v) -> double& {
    return table[(static_cast<size_t>(level) * num_views + v) * num_rays + ray];
  };
  for (int i = 0; i < num_rays; ++i) {
    for (int v = 0; v < num_views; ++v) at(0, i, v) = (*edges)[static_cast<size_t>(i) * num_views + v];
  }
  for (int l = 1; l < levels; ++l) {
    const int half = 1 << (l - 1);
    for (int v = 0; v < num_views; ++v) {
      for (int i = 0; i + 2 * half <= num_rays; ++i) at(l, i, v) = std::min(at(l - 1, i, v), at(l - 1, i + half, v));
    }
  }
  auto run_min = [&](int v, int a, int b) {  // 0 <= a <= b < num_rays
    const int l = std::bit_width(static_cast<unsigned>(b - a + 1)) - 1;
    return std::min(at(l, a, v), at(l, b - (1 << l) + 1, v));
  };
  // ρ bounds p·dir up to rounding (|dir| and the dot product's, a few ulps).
  constexpr double kAlongBound = 1.0 + 1e-12;
  for (size_t k = 0; k < q.size(); ++k) {
    const int v = view_of_point[k];
    const auto [lo, hi] = window[k];
    const int a = (lo % num_rays + num_rays) % num_rays, b = (hi % num_rays + num_rays) % num_rays;
    const double smallest = a <= b ? run_min(v, a, b) : std::min(run_min(v, a, num_rays - 1), run_min(v, 0, b));
    if (rho[k] * kAlongBound < smallest) continue;
    for (int j = lo, i = a; j <= hi; ++j) {
      try_ray(k, i);
      if (++i == num_rays) i = 0;
    }
  }
}

// Along each ray, the median edge of the views that saw the outline there
// (within tolerance of the farthest; nearer ones saw a leaf or the image
// border in front of it): their edges differ by registration and depth
// noise, so the union's farthest point overshoots; their median does not.
// 0 where no view has a point.
std::vector<double> ConsensusEdges(const std::vector<double>& edges, int num_rays, int num_views, double tolerance) {
  std::vector<double> out(num_rays, 0.0), seen;
  for (int i = 0; i < num_rays; ++i) {
    const double* row = edges.data() + static_cast<size_t>(i) * num_views;
    const double farthest = *std::max_element(row, row + num_views);
    if (farthest <= 0) continue;
    seen.clear();
    for (int v = 0; v < num_views; ++v) {
      if (row[v] > 0 && row[v] >= farthest - tolerance) seen.push_back(row[v]);
    }
    std::sort(seen.begin(), seen.end());
    const size_t m = seen.size();
    out[i] = m % 2 == 1 ? seen[m / 2] : 0.5 * (seen[m / 2 - 1] + seen[m / 2]);
  }
  return out;
}

// The in-plane shift t of view v's points that brings its edges onto the
// consensus: to first order a shift moves the edge along ray i by t·dir_i,
// so t minimises Σ (e_i − c_i + t·dir_i)² over the rays where the view saw
// the outline, trimmed to residuals within 2.5 robust sigmas (at a sinus
// the edge moves much more than the shift) and refitted. Directions the
// rays do not constrain (a view that saw one side) are left unshifted;
// fewer than 6 rays: no shift.
std::optional<Eigen::Vector2d> ViewShift(const std::vector<double>& edges, const std::vector<double>& consensus,
                                         const std::vector<Eigen::Vector2d>& dirs, int num_views, int view,
                                         double tolerance, double min_scale_m) {
  const int num_rays = static_cast<int>(dirs.size());
  std::vector<int> rays;
  std::vector<double> residual;
  for (int i = 0; i < num_rays; ++i) {
    const double* row = edges.data() + static_cast<size_t>(i) * num_views;
    const double farthest = *std::max_element(row, row + num_views);
    if (consensus[i] > 0 && row[view] > 0 && row[view] >= farthest - tolerance) {
      rays.push_back(i);
      residual.push_back(row[view] - consensus[i]);
    }
  }
  constexpr size_t kMinRays = 6;
  if (rays.size() < kMinRays) return std::nullopt;
  Eigen::Vector2d t = Eigen::Vector2d::Zero();
  std::vector<double> abs_res(rays.size());
  for (int iteration = 0; iteration < 3; ++iteration) {
    for (size_t j = 0; j < rays.size(); ++j) abs_res[j] = std::abs(residual[j] + t.dot(dirs[rays[j]]));
    std::vector<double> sorted = abs_res;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double keep = 2.5 * std::max(1.4826 * sorted[sorted.size() / 2], min_scale_m);
    Eigen::Matrix2d a = Eigen::Matrix2d::Zero();
    Eigen::Vector2d b = Eigen::Vector2d::Zero();
    size_t used = 0;
    for (size_t j = 0; j < rays.size(); ++j) {
      if (abs_res[j] > keep) continue;
      const Eigen::Vector2d& dir = dirs[rays[j]];
      a += dir * dir.transpose();
      b += residual[j] * dir;
      ++used;
    }
    if (used < kMinRays) return std::nullopt;
    // Each unit of an eigenvalue is about one ray's worth of information
    // along its direction: fewer than 2 leave that direction alone.
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(a);
    t.setZero();
    for (int c = 0; c < 2; ++c) {
      if (eig.eigenvalues()(c) >= 2.0) {
        t -= eig.eigenvectors().col(c) * (eig.eigenvectors().col(c).dot(b) / eig.eigenvalues()(c));
      }
    }
  }
  return t;
}

}  // namespace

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
  // The views that have points, numbered in order (a leaf is seen by a few
  // of a session's views; the per-view loops below run over those only).
  int max_view = 0;
  for (int v : view_of_point) max_view = std::max(max_view, v);
  std::vector<int> compact(max_view + 1, -1), view(view_of_point.size());
  for (int v : view_of_point) compact[v] = 0;
  int num_views = 0;
  for (int& c : compact) {
    if (c == 0) c = num_views++;
  }
  for (size_t k = 0; k < view.size(); ++k) view[k] = compact[view_of_point[k]];
  std::vector<Eigen::Vector2d> dirs(options.num_rays);
  for (int i = 0; i < options.num_rays; ++i) {
    const double a = -M_PI + 2.0 * M_PI * i / options.num_rays;
    dirs[i] = Eigen::Vector2d(std::cos(a), std::sin(a));
  }
  std::vector<double> edges;
  ViewEdges(q, view, num_views, dirs, options.half_width_m, &edges);
  std::vector<double> consensus = ConsensusEdges(edges, options.num_rays, num_views, options.view_tolerance_m);
  for (int round = 0; round < options.align_rounds && num_views > 1; ++round) {
    std::vector<std::optional<Eigen::Vector2d>> shift(num_views);
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    int shifted = 0;
    for (int v = 0; v < num_views; ++v) {
      shift[v] = ViewShift(edges, consensus, dirs, num_views, v, options.view_tolerance_m, options.half_width_m);
      if (shift[v]) mean += *shift[v], ++shifted;
    }
    if (shifted == 0) break;
    mean /= shifted;
    for (size_t k = 0; k < q.size(); ++k) {
      if (const std::optional<Eigen::Vector2d>& t = shift[view[k]]) q[k] += *t - mean;
    }
    ViewEdges(q, view, num_views, dirs, options.half_width_m, &edges);
    consensus = ConsensusEdges(edges, options.num_rays, num_views, options.view_tolerance_m);
  }
  for (int i = 0; i < options.num_rays; ++i) {
    if (consensus[i] <= 0) continue;
    outline.angle_rad.push_back(-M_PI + 2.0 * M_PI * i / options.num_rays);
    outline.radius_m.push_back(consensus[i]);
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
