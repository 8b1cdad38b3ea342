#include "reconstruction/leaf_disk.h"

#include <algorithm>
#include <numeric>
#include <utility>

#include <Eigen/Eigenvalues>

#include "core/error.h"
#include "core/rng.h"

namespace seereach {
namespace {

double Cross(const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

bool Contains(const Circle2& c, const Eigen::Vector2d& p) {
  return (p - c.centre).norm() <= c.radius * (1 + 1e-12) + 1e-12;
}

Circle2 CircleFrom2(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return {0.5 * (a + b), 0.5 * (a - b).norm()};
}

Circle2 CircleFrom3(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c) {
  const Eigen::Vector2d ab = b - a, ac = c - a;
  const double d = 2.0 * (ab.x() * ac.y() - ab.y() * ac.x());
  if (std::abs(d) < 1e-18) {
    // Collinear: the circle over the farthest pair.
    Circle2 best = CircleFrom2(a, b);
    for (const Circle2& c2 : {CircleFrom2(a, c), CircleFrom2(b, c)}) {
      if (c2.radius > best.radius) best = c2;
    }
    return best;
  }
  const double ab2 = ab.squaredNorm(), ac2 = ac.squaredNorm();
  const Eigen::Vector2d offset((ac.y() * ab2 - ab.y() * ac2) / d, (ab.x() * ac2 - ac.x() * ab2) / d);
  return {a + offset, offset.norm()};
}

// The plane (mean, scatter about it) and the disk of `outline` projected
// into it.
PlaneDisk PlaneDiskFrom(const Eigen::Vector3d& mean, const Eigen::Matrix3d& scatter,
                        const std::vector<Eigen::Vector3d>& outline, const Eigen::Vector3d* orient_like) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter);
  PlaneDisk out;
  out.mean = mean;
  out.normal = eig.eigenvectors().col(0);
  if (orient_like && out.normal.dot(*orient_like) < 0) out.normal = -out.normal;
  out.u = eig.eigenvectors().col(2);
  out.w = out.normal.cross(out.u);
  std::vector<Eigen::Vector2d> q;
  q.reserve(outline.size());
  for (const Eigen::Vector3d& p : outline) q.emplace_back((p - mean).dot(out.u), (p - mean).dot(out.w));
  const Circle2 c = SmallestEnclosingCircle(q);
  out.centre = mean + c.centre.x() * out.u + c.centre.y() * out.w;
  out.radius = c.radius;
  return out;
}

}  // namespace

std::vector<int> ConvexHullIndices(const std::vector<Eigen::Vector2d>& p) {
  std::vector<int> order;
  order.reserve(p.size());
  // Akl-Toussaint: the points extreme along 8 directions span a polygon
  // inside the hull; a point well inside it is no hull vertex, and most of
  // a leaf's points are, so the sort below sees only the rest. "Well":
  // beyond a relative margin, so rounding cannot drop a vertex.
  if (p.size() > 16) {
    constexpr double kDirections[8][2] = {{1, 0}, {1, 1}, {0, 1}, {-1, 1}, {-1, 0}, {-1, -1}, {0, -1}, {1, -1}};
    int extreme[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    double best[8];
    for (int d = 0; d < 8; ++d) best[d] = kDirections[d][0] * p[0].x() + kDirections[d][1] * p[0].y();
    for (int i = 1; i < static_cast<int>(p.size()); ++i) {
      for (int d = 0; d < 8; ++d) {
        const double along = kDirections[d][0] * p[i].x() + kDirections[d][1] * p[i].y();
        if (along > best[d]) {
          best[d] = along;
          extreme[d] = i;
        }
      }
    }
    std::vector<int> polygon;
    for (int d = 0; d < 8; ++d) {
      if (polygon.empty() || p[polygon.back()] != p[extreme[d]]) polygon.push_back(extreme[d]);
    }
    while (polygon.size() > 1 && p[polygon.front()] == p[polygon.back()]) polygon.pop_back();
    double scale = 0;
    for (int i : polygon) scale = std::max(scale, (p[i] - p[polygon.front()]).squaredNorm());
    const double margin = 1e-9 * scale;
    for (int i = 0; i < static_cast<int>(p.size()); ++i) {
      bool inside = polygon.size() >= 3;
      for (size_t e = 0; e < polygon.size() && inside; ++e) {
        inside = Cross(p[polygon[e]], p[polygon[(e + 1) % polygon.size()]], p[i]) > margin;
      }
      if (!inside) order.push_back(i);
    }
  } else {
    order.resize(p.size());
    std::iota(order.begin(), order.end(), 0);
  }
  std::sort(order.begin(), order.end(),
            [&](int a, int b) { return p[a].x() < p[b].x() || (p[a].x() == p[b].x() && p[a].y() < p[b].y()); });
  if (order.size() < 3) return order;
  std::vector<int> hull(2 * order.size());
  size_t k = 0;
  for (size_t i = 0; i < order.size(); ++i) {
    while (k >= 2 && Cross(p[hull[k - 2]], p[hull[k - 1]], p[order[i]]) <= 0) --k;
    hull[k++] = order[i];
  }
  for (size_t i = order.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && Cross(p[hull[k - 2]], p[hull[k - 1]], p[order[i - 1]]) <= 0) --k;
    hull[k++] = order[i - 1];
  }
  hull.resize(k - 1);
  return hull;
}

Circle2 SmallestEnclosingCircle(const std::vector<Eigen::Vector2d>& points) {
  std::vector<Eigen::Vector2d> p;
  for (int i : ConvexHullIndices(points)) p.push_back(points[i]);
  if (p.empty()) return {};
  // Welzl's expected linear time needs a random order; a fixed seed keeps
  // the result reproducible (the circle itself is unique anyway).
  Rng rng(0x5EC0C1);
  for (size_t i = p.size(); i > 1; --i) std::swap(p[i - 1], p[rng.UniformInt(i)]);
  Circle2 c{p[0], 0.0};
  for (size_t i = 1; i < p.size(); ++i) {
    if (Contains(c, p[i])) continue;
    c = {p[i], 0.0};
    for (size_t j = 0; j < i; ++j) {
      if (Contains(c, p[j])) continue;
      c = CircleFrom2(p[i], p[j]);
      for (size_t k = 0; k < j; ++k) {
        if (!Contains(c, p[k])) c = CircleFrom3(p[i], p[j], p[k]);
      }
    }
  }
  return c;
}

PlaneDisk FitPlaneDisk(const std::vector<Eigen::Vector3d>& points) {
  SEEREACH_CHECK(points.size() >= 3, "a plane needs 3 points");
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const auto& p : points) scatter += (p - mean) * (p - mean).transpose();
  return PlaneDiskFrom(mean, scatter, points, nullptr);
}

PlaneDiskJackknife::PlaneDiskJackknife(const std::vector<Eigen::Vector3d>& points, const std::vector<int>& group,
                                       const Eigen::Vector3d& reference_normal)
    : normal_(reference_normal) {
  SEEREACH_CHECK(points.size() == group.size(), "one group per point");
  if (points.empty()) return;
  for (const auto& p : points) origin_ += p;
  origin_ /= static_cast<double>(points.size());
  const Eigen::Vector3d u = reference_normal.unitOrthogonal(), w = reference_normal.cross(u);
  std::map<int, std::vector<int>> members;
  for (size_t i = 0; i < points.size(); ++i) members[group[i]].push_back(static_cast<int>(i));
  for (const auto& [g, indices] : members) {
    Group& gr = groups_[g];
    gr.n = static_cast<int>(indices.size());
    std::vector<Eigen::Vector2d> q;
    q.reserve(indices.size());
    for (int i : indices) {
      const Eigen::Vector3d d = points[i] - origin_;
      gr.sum += d;
      gr.scatter += d * d.transpose();
      q.emplace_back(d.dot(u), d.dot(w));
    }
    for (int k : ConvexHullIndices(q)) gr.outline.push_back(points[indices[k]] - origin_);
    n_ += gr.n;
    sum_ += gr.sum;
    scatter_ += gr.scatter;
  }
}

std::vector<Eigen::Vector3d> PlaneDiskJackknife::OutlinePoints() const {
  std::vector<Eigen::Vector3d> out;
  for (const auto& [g, gr] : groups_) {
    for (const Eigen::Vector3d& p : gr.outline) out.push_back(p + origin_);
  }
  return out;
}

int PlaneDiskJackknife::NumPointsWithout(int group) const {
  const auto it = groups_.find(group);
  return n_ - (it == groups_.end() ? 0 : it->second.n);
}

std::optional<PlaneDisk> PlaneDiskJackknife::Without(int group) const {
  const int n = NumPointsWithout(group);
  if (n < 3) return std::nullopt;
  Eigen::Vector3d sum = sum_;
  Eigen::Matrix3d scatter = scatter_;
  std::vector<Eigen::Vector3d> outline;
  for (const auto& [g, gr] : groups_) {
    if (g == group) {
      sum -= gr.sum;
      scatter -= gr.scatter;
    } else {
      outline.insert(outline.end(), gr.outline.begin(), gr.outline.end());
    }
  }
  const Eigen::Vector3d mean = sum / n;
  PlaneDisk out = PlaneDiskFrom(mean, scatter - n * mean * mean.transpose(), outline, &normal_);
  out.mean += origin_;
  out.centre += origin_;
  return out;
}

}  // namespace seereach
