// Depth fusion's PCL-free geometry against brute force: the voxel grid
// against a direct grouping, the grid k-nearest search and the outlier rule
// against an all-pairs search, the convex hull and the smallest enclosing
// circle against exhaustive checks, and the leaf and sphere jackknifes'
// delete-one-group refits against refitting the remaining points.

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "core/rng.h"
#include "reconstruction/leaf_disk.h"
#include "reconstruction/point_filters.h"
#include "reconstruction/sphere_fit.h"

namespace seereach {
namespace {

// A noisy, slightly curved 10 cm patch sampled at about 1.5 mm, plus a few
// far stray points: the shape of one instance's depth points.
std::vector<Eigen::Vector3d> Patch(int n, int strays, uint64_t seed) {
  Rng rng(seed, 0);
  std::vector<Eigen::Vector3d> p;
  for (int i = 0; i < n; ++i) {
    const double x = rng.Uniform(-0.05, 0.05);
    const double y = rng.Uniform(-0.05, 0.05);
    p.emplace_back(x, y, 0.3 * x * x + 0.001 * rng.Normal());
  }
  for (int i = 0; i < strays; ++i) {
    // One draw per statement, in GCC's order (core/rng.h).
    const double z = rng.Uniform(0.05, 0.4);
    const double y = rng.Uniform(-0.3, 0.3);
    p.emplace_back(rng.Uniform(-0.3, 0.3), y, z);
  }
  return p;
}

std::vector<double> BruteMeanDistances(const std::vector<Eigen::Vector3d>& p, int k) {
  std::vector<double> out(p.size());
  for (size_t i = 0; i < p.size(); ++i) {
    std::vector<double> d;
    for (size_t j = 0; j < p.size(); ++j) {
      if (j != i) d.push_back((p[j] - p[i]).norm());
    }
    std::partial_sort(d.begin(), d.begin() + k, d.end());
    double s = 0;
    for (int n = 0; n < k; ++n) s += d[n];
    out[i] = s / k;
  }
  return out;
}

TEST(VoxelCentroids, MatchDirectGroupingInFirstMetOrder) {
  const std::vector<Eigen::Vector3d> p = Patch(4000, 20, 1);
  const double edge = 0.004;
  std::vector<int> voxel_of;
  const std::vector<Eigen::Vector3d> c = VoxelCentroids(p, edge, &voxel_of);
  std::map<std::tuple<long, long, long>, std::vector<int>> groups;
  std::vector<std::tuple<long, long, long>> order;
  for (size_t i = 0; i < p.size(); ++i) {
    const auto key = std::make_tuple(std::lround(std::floor(p[i].x() / edge)), std::lround(std::floor(p[i].y() / edge)),
                                     std::lround(std::floor(p[i].z() / edge)));
    if (groups[key].empty()) order.push_back(key);
    groups[key].push_back(static_cast<int>(i));
  }
  ASSERT_EQ(c.size(), order.size());
  for (size_t v = 0; v < order.size(); ++v) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int i : groups[order[v]]) {
      mean += p[i];
      EXPECT_EQ(voxel_of[i], static_cast<int>(v));
    }
    mean /= static_cast<double>(groups[order[v]].size());
    EXPECT_LT((c[v] - mean).norm(), 1e-15);
  }
}

TEST(MeanNeighbourDistances, EqualAllPairsSearchForAnyCellSize) {
  // Strays 10-30 cm from the patch make the search widen shell by shell and,
  // for the small cells, fall back to all points.
  const std::vector<Eigen::Vector3d> p = Patch(2500, 12, 2);
  const std::vector<double> truth = BruteMeanDistances(p, 16);
  for (const double cell : {0.0005, 0.002, 0.006, 0.05, 1.0}) {
    const std::vector<double> grid = MeanNeighbourDistances(p, 16, cell);
    ASSERT_EQ(grid.size(), p.size());
    double worst = 0;
    for (size_t i = 0; i < p.size(); ++i) worst = std::max(worst, std::abs(grid[i] - truth[i]) / truth[i]);
    // Float distances (relative rounding 1e-7).
    EXPECT_LT(worst, 1e-5) << "cell " << cell;
  }
}

// The AVX-512 kernels (k <= 16 also picks the k nearest in one register)
// against the portable code: brute force within float rounding, and the same
// bits as each other. Without AVX-512 both runs take the portable path.
TEST(MeanNeighbourDistances, Avx512AndPortablePathsGiveTheSameBits) {
  const std::vector<Eigen::Vector3d> p = Patch(2000, 10, 4);
  for (const int k : {1, 5, 16, 20}) {
    const std::vector<double> truth = BruteMeanDistances(p, k);
    for (const double cell : {0.001, 0.006}) {
      const std::vector<double> vector = MeanNeighbourDistances(p, k, cell);
      AllowAvx512NeighbourSearch(false);
      const std::vector<double> portable = MeanNeighbourDistances(p, k, cell);
      AllowAvx512NeighbourSearch(true);
      ASSERT_EQ(vector.size(), p.size());
      EXPECT_EQ(vector, portable) << "k " << k << ", cell " << cell;
      double worst = 0;
      for (size_t i = 0; i < p.size(); ++i) worst = std::max(worst, std::abs(vector[i] - truth[i]) / truth[i]);
      EXPECT_LT(worst, 1e-5) << "k " << k << ", cell " << cell;
    }
  }
}

TEST(StatisticalInliers, FollowTheMeanPlusSdRuleAndDropStrays) {
  const std::vector<Eigen::Vector3d> p = Patch(2500, 12, 3);
  const std::vector<double> d = BruteMeanDistances(p, 16);
  double sum = 0, sq = 0;
  for (double x : d) {
    sum += x;
    sq += x * x;
  }
  const double n = static_cast<double>(d.size());
  const double threshold = sum / n + 2.5 * std::sqrt((sq - sum * sum / n) / (n - 1));
  const std::vector<char> keep = StatisticalInliers(p, 16, 2.5, 0.006);
  int disagreements = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    // Points within float rounding of the threshold may go either way.
    if (std::abs(d[i] - threshold) < 1e-6 * threshold) continue;
    disagreements += keep[i] != (d[i] <= threshold ? 1 : 0);
  }
  EXPECT_EQ(disagreements, 0);
  for (size_t i = 2500; i < p.size(); ++i) EXPECT_EQ(keep[i], 0) << "stray " << i;
}

TEST(ConvexHullIndices, EveryPointInsideAndEveryVertexExtreme) {
  Rng rng(4, 0);
  std::vector<Eigen::Vector2d> q;
  for (int i = 0; i < 500; ++i) {
    // One draw per statement, in GCC's order (core/rng.h).
    const double y = 0.5 * rng.Normal();
    q.emplace_back(rng.Normal(), y);
  }
  const std::vector<int> hull = ConvexHullIndices(q);
  ASSERT_GE(hull.size(), 3u);
  for (size_t a = 0; a < hull.size(); ++a) {
    const Eigen::Vector2d u = q[hull[a]], v = q[hull[(a + 1) % hull.size()]];
    for (const auto& p : q) {
      // Counter-clockwise hull: every point on the left of (or on) each edge.
      EXPECT_GE((v.x() - u.x()) * (p.y() - u.y()) - (v.y() - u.y()) * (p.x() - u.x()), -1e-12);
    }
  }
  // A vertex is extreme: removing it shrinks the hull.
  for (int h : hull) {
    std::vector<Eigen::Vector2d> without;
    for (size_t i = 0; i < q.size(); ++i) {
      if (static_cast<int>(i) != h) without.push_back(q[i]);
    }
    const std::vector<int> smaller = ConvexHullIndices(without);
    bool still_vertex = false;
    for (int s : smaller) still_vertex |= (without[s] - q[h]).norm() == 0;
    EXPECT_FALSE(still_vertex);
  }
}

// Against gift wrapping (an independent algorithm): dense leaf-like point
// sets, where most points are dropped before the sort, including points on
// the hull's edges and repeated extreme points, which must not be vertices
// twice.
TEST(ConvexHullIndices, SameVerticesAsGiftWrapping) {
  Rng rng(9, 0);
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<Eigen::Vector2d> q;
    const int n = 20 + 150 * trial;
    for (int i = 0; i < n; ++i) {
      const double r = 0.05 * std::sqrt(rng.Uniform(0, 1));
      const double a = rng.Uniform(0, 2 * M_PI);
      q.emplace_back(r * std::cos(a) + 0.3, 1.2 * r * std::sin(a) - 0.1);
    }
    // A square around them with points along its sides and a repeated corner.
    for (int i = 0; i <= 10; ++i) {
      const double t = -0.07 + 0.014 * i;
      q.emplace_back(0.3 + t, -0.1 - 0.07);
      q.emplace_back(0.3 + 0.07, -0.1 + t);
    }
    q.emplace_back(0.3 + 0.07, -0.1 - 0.07);
    // Gift wrapping from the lowest-then-leftmost point, counter-clockwise,
    // skipping collinear points (the farthest along a collinear edge wins).
    int start = 0;
    for (int i = 1; i < static_cast<int>(q.size()); ++i) {
      if (q[i].y() < q[start].y() || (q[i].y() == q[start].y() && q[i].x() < q[start].x())) start = i;
    }
    std::set<std::pair<double, double>> expected;
    int current = start;
    do {
      expected.insert({q[current].x(), q[current].y()});
      int next = current == 0 ? 1 : 0;
      for (int i = 0; i < static_cast<int>(q.size()); ++i) {
        const Eigen::Vector2d a = q[next] - q[current], b = q[i] - q[current];
        const double cross = a.x() * b.y() - a.y() * b.x();
        if (cross < 0 || (cross == 0 && b.squaredNorm() > a.squaredNorm())) next = i;
      }
      current = next;
    } while (q[current] != q[start]);
    std::set<std::pair<double, double>> got;
    const std::vector<int> hull = ConvexHullIndices(q);
    for (int h : hull) got.insert({q[h].x(), q[h].y()});
    EXPECT_EQ(got.size(), hull.size()) << "a vertex twice, n = " << q.size();
    EXPECT_EQ(got, expected) << "n = " << q.size();
  }
}

TEST(SmallestEnclosingCircle, IsTheSmallestOfAllPairAndTripleCircles) {
  Rng rng(5, 0);
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<Eigen::Vector2d> q;
    for (int i = 0; i < 25; ++i) {
      // One draw per statement, in GCC's order (core/rng.h).
      const double y = rng.Uniform(-0.6, 0.6);
      q.emplace_back(rng.Uniform(-1, 1), y);
    }
    const Circle2 c = SmallestEnclosingCircle(q);
    auto encloses = [&](const Eigen::Vector2d& centre, double r) {
      for (const auto& p : q) {
        if ((p - centre).norm() > r * (1 + 1e-9)) return false;
      }
      return true;
    };
    EXPECT_TRUE(encloses(c.centre, c.radius));
    // Exhaustive: the minimum over every enclosing circle through 2 points
    // (diameter) or 3 points (circumcircle).
    double best = 1e9;
    for (size_t a = 0; a < q.size(); ++a) {
      for (size_t b = a + 1; b < q.size(); ++b) {
        const Eigen::Vector2d m = 0.5 * (q[a] + q[b]);
        const double r = 0.5 * (q[a] - q[b]).norm();
        if (r < best && encloses(m, r)) best = r;
        for (size_t d = b + 1; d < q.size(); ++d) {
          const Eigen::Vector2d ab = q[b] - q[a], ad = q[d] - q[a];
          const double den = 2 * (ab.x() * ad.y() - ab.y() * ad.x());
          if (std::abs(den) < 1e-12) continue;
          const Eigen::Vector2d o((ad.y() * ab.squaredNorm() - ab.y() * ad.squaredNorm()) / den,
                                  (ab.x() * ad.squaredNorm() - ad.x() * ab.squaredNorm()) / den);
          const double rr = o.norm();
          if (rr < best && encloses(q[a] + o, rr)) best = rr;
        }
      }
    }
    EXPECT_NEAR(c.radius, best, 1e-9);
  }
}

TEST(PlaneDiskJackknife, RefitsEqualRefittingTheRemainingPoints) {
  // A tilted lobed leaf (radius 6 cm) seen by 8 views, each of a different
  // part of it, with 1 mm noise across the plane.
  Rng rng(6, 0);
  const Eigen::Vector3d normal = Eigen::Vector3d(0.2, -0.3, 1).normalized();
  const Eigen::Vector3d u = normal.unitOrthogonal(), w = normal.cross(u), centre(0.1, 0.2, 0.8);
  std::vector<Eigen::Vector3d> points;
  std::vector<int> view;
  for (int v = 0; v < 8; ++v) {
    const double a0 = v * 0.8;
    for (int i = 0; i < 1500; ++i) {
      const double a = a0 + rng.Uniform(0, 3.5);
      const double r = 0.06 * std::sqrt(rng.Uniform(0, 1)) * (0.8 + 0.2 * std::cos(5 * a));
      points.push_back(centre + r * std::cos(a) * u + r * std::sin(a) * w + 0.001 * rng.Normal() * normal);
      view.push_back(10 + v);
    }
  }
  const PlaneDisk full = FitPlaneDisk(points);
  const Eigen::Vector3d reference = full.normal.dot(normal) < 0 ? -full.normal : full.normal;
  const PlaneDiskJackknife jack(points, view, reference);
  EXPECT_EQ(jack.num_points(), static_cast<int>(points.size()));
  for (int v = 10; v < 18; ++v) {
    std::vector<Eigen::Vector3d> rest;
    for (size_t i = 0; i < points.size(); ++i) {
      if (view[i] != v) rest.push_back(points[i]);
    }
    EXPECT_EQ(jack.NumPointsWithout(v), static_cast<int>(rest.size()));
    const PlaneDisk direct = FitPlaneDisk(rest);
    const std::optional<PlaneDisk> fast = jack.Without(v);
    ASSERT_TRUE(fast);
    EXPECT_LT((fast->mean - direct.mean).norm(), 1e-12);
    EXPECT_NEAR(std::abs(fast->normal.dot(direct.normal)), 1.0, 1e-12);
    EXPECT_GT(fast->normal.dot(reference), 0);
    // The outline shortcut: within the stated 0.03 mm (here far less).
    EXPECT_LT((fast->centre - direct.centre).norm(), 3e-5);
    EXPECT_NEAR(fast->radius, direct.radius, 3e-5);
  }
  // Without a group that is not there: all points.
  const std::optional<PlaneDisk> all = jack.Without(99);
  ASSERT_TRUE(all);
  EXPECT_LT((all->centre - full.centre).norm(), 3e-5);
}

TEST(SphereJackknife, OneStepRefitsEqualConvergedRefits) {
  // The visible cap of a 5 cm bunch from 6 views, each seeing a different
  // side of it, with 1.5 mm noise: what the depth points of a bunch are.
  Rng rng(7, 0);
  const Eigen::Vector3d centre(0.05, -0.1, 0.7);
  const double radius = 0.05;
  std::vector<Eigen::Vector3d> points;
  std::vector<int> view;
  for (int v = 0; v < 6; ++v) {
    const double azimuth0 = v * 0.9;
    for (int i = 0; i < 800; ++i) {
      const double az = azimuth0 + rng.Uniform(0, 1.6);
      const double el = rng.Uniform(-0.9, 0.9);
      const Eigen::Vector3d dir(std::cos(el) * std::sin(az), std::sin(el), -std::cos(el) * std::cos(az));
      points.push_back(centre + (radius + 0.0015 * rng.Normal()) * dir);
      view.push_back(v);
    }
  }
  std::vector<int> all(points.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  const Eigen::Vector4d full = RefineSphere(points, all, Eigen::Vector4d(0.06, -0.09, 0.71, 0.04));
  EXPECT_LT((full.head<3>() - centre).norm(), 1e-3);
  const SphereJackknife jack(points, view, full);
  for (int v = 0; v < 6; ++v) {
    std::vector<int> rest;
    for (int i : all) {
      if (view[i] != v) rest.push_back(i);
    }
    EXPECT_EQ(jack.NumPointsWithout(v), static_cast<int>(rest.size()));
    const Eigen::Vector4d converged = RefineSphere(points, rest, full);
    const std::optional<Eigen::Vector4d> one_step = jack.Without(v);
    ASSERT_TRUE(one_step);
    // One Gauss-Newton step: its error is a small fraction of the step.
    EXPECT_LT((*one_step - converged).norm(), 0.05 * (converged - full).norm() + 1e-7) << "view " << v;
    EXPECT_GT((converged - full).norm(), 1e-5);  // the refits do move
  }
}

}  // namespace
}  // namespace seereach
