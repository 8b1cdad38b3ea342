// The measured leaf outline against closed forms: a dense disk gives its
// radius along every ray; a star polygon its own radial function, sinuses
// included (where the farthest point of an angular sector would fill
// them); views shifted against each other give the median view's edge; a
// view that saw only part of the leaf does not pull the outline in; rays
// without a point are left out; CheckLeafOutline names what is wrong.

#include "reconstruction/leaf_outline.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include <gtest/gtest.h>

namespace seereach {
namespace {

constexpr double kSpacing = 0.001;

// Points on a 1 mm grid inside `inside(x, y)`, in the plane z = 0.5, with
// their view index.
template <typename Inside>
void AddGrid(Inside inside, int view, const Eigen::Vector2d& shift, std::vector<Eigen::Vector3d>* points,
             std::vector<int>* views) {
  for (int i = -150; i <= 150; ++i) {
    for (int j = -150; j <= 150; ++j) {
      const double x = i * kSpacing, y = j * kSpacing;
      if (!inside(x, y)) continue;
      points->emplace_back(x + shift.x(), y + shift.y(), 0.5);
      views->push_back(view);
    }
  }
}

LeafOutlineOptions Rays(int n) {
  LeafOutlineOptions o;
  o.num_rays = n;
  o.half_width_m = kSpacing;
  return o;
}

const Eigen::Vector3d kCentre(0, 0, 0.5);
const Eigen::Vector3d kNormal = Eigen::Vector3d::UnitZ();

TEST(LeafOutline, DenseDiskGivesItsRadiusAlongEveryRay) {
  std::vector<Eigen::Vector3d> points;
  std::vector<int> views;
  AddGrid([](double x, double y) { return std::hypot(x, y) <= 0.1; }, 0, Eigen::Vector2d::Zero(), &points, &views);
  const LeafOutline o = MeasureLeafOutline(points, views, kCentre, kNormal, Rays(64));
  ASSERT_EQ(o.angle_rad.size(), 64u);
  EXPECT_TRUE(CheckLeafOutline(o, kNormal).empty()) << CheckLeafOutline(o, kNormal);
  for (size_t i = 0; i < o.radius_m.size(); ++i) {
    EXPECT_NEAR(o.angle_rad[i], -M_PI + 2 * M_PI * static_cast<double>(i) / 64, 1e-12);
    // The farthest grid point in a strip of half width 1 mm about the ray.
    EXPECT_LE(o.radius_m[i], 0.1 + 1e-12);
    EXPECT_GT(o.radius_m[i], 0.1 - 1.5 * kSpacing);
  }
  // frame_x: the world's z projected into the plane is zero here, so x.
  EXPECT_NEAR((o.frame_x_world - Eigen::Vector3d::UnitX()).norm(), 0, 1e-12);
}

// A five-pointed star: radius 0.1 at the tips, 0.04 at the notches,
// straight edges between: r(θ) of a polygon is known in closed form.
double StarRadius(double angle) {
  constexpr int kPoints = 5;
  const double step = M_PI / kPoints;
  double a = std::fmod(angle - M_PI / 2 + 4 * M_PI, 2 * step);  // 0 at a tip
  const bool rising = a > step;
  if (rising) a = 2 * step - a;
  // Edge from the tip (r1 at 0) to the notch (r2 at step).
  const double r1 = 0.1, r2 = 0.04;
  const Eigen::Vector2d p(r1, 0), q(r2 * std::cos(step), r2 * std::sin(step));
  const Eigen::Vector2d dir(std::cos(a), std::sin(a));
  const Eigen::Vector2d e = q - p;
  return (p.x() * e.y() - p.y() * e.x()) / (dir.x() * e.y() - dir.y() * e.x());
}

TEST(LeafOutline, StarPolygonKeepsItsNotches) {
  std::vector<Eigen::Vector3d> points;
  std::vector<int> views;
  AddGrid([](double x, double y) { return std::hypot(x, y) <= StarRadius(std::atan2(y, x)); }, 0,
          Eigen::Vector2d::Zero(), &points, &views);
  // frame_x is x here, so the ray angles are the plane's own.
  const LeafOutline o = MeasureLeafOutline(points, views, kCentre, kNormal, Rays(120));
  ASSERT_EQ(o.angle_rad.size(), 120u);
  double deepest = 1;
  for (size_t i = 0; i < o.radius_m.size(); ++i) {
    const double expected = StarRadius(o.angle_rad[i]);
    // Within the strip's reach of the boundary (the notch's walls are steep).
    EXPECT_NEAR(o.radius_m[i], expected, 0.006) << "ray " << i;
    deepest = std::min(deepest, o.radius_m[i]);
  }
  EXPECT_LT(deepest, 0.045);  // the notches are not filled
}

TEST(LeafOutline, ShiftedViewsGiveTheMedianEdgeAndPartialViewsAreLeftOut) {
  std::vector<Eigen::Vector3d> points;
  std::vector<int> views;
  auto disk = [](double x, double y) { return std::hypot(x, y) <= 0.1; };
  // Three views misregistered along x by -4, 0 and +4 mm: the union's edge
  // along +x is 4 mm out, the median view's is the disk's own.
  AddGrid(disk, 0, Eigen::Vector2d(-0.004, 0), &points, &views);
  AddGrid(disk, 1, Eigen::Vector2d(0, 0), &points, &views);
  AddGrid(disk, 2, Eigen::Vector2d(0.004, 0), &points, &views);
  // A fourth view saw only the half x < 0.02 (a leaf in front of the rest).
  AddGrid([&](double x, double y) { return disk(x, y) && x < 0.02; }, 3, Eigen::Vector2d::Zero(), &points, &views);
  const LeafOutline o = MeasureLeafOutline(points, views, kCentre, kNormal, Rays(4));
  ASSERT_EQ(o.angle_rad.size(), 4u);
  // Rays at -π, -π/2, 0, π/2. Along +x (ray 2): views 0, 1, 2 at 0.096,
  // 0.100, 0.104; view 3 at 0.02 is beyond the tolerance: median 0.100.
  EXPECT_NEAR(o.radius_m[2], 0.100, 1e-9);
  // Along -x: 0.104, 0.100, 0.096 and view 3's 0.100: median 0.100.
  EXPECT_NEAR(o.radius_m[0], 0.100, 1e-9);
  // Along ±y every view reaches about 0.1 (the shift is across the ray).
  EXPECT_NEAR(o.radius_m[1], 0.1, 1e-3);
  EXPECT_NEAR(o.radius_m[3], 0.1, 1e-3);

  LeafOutlineOptions strict = Rays(4);
  strict.view_tolerance_m = 0.0;
  EXPECT_NEAR(MeasureLeafOutline(points, views, kCentre, kNormal, strict).radius_m[2], 0.104, 1e-9);
}

// Eight views of the star, each misregistered by up to 7 mm (the pose
// error of a noisy capture at arm's length): without registration the
// median view's edge fills the notches by several millimetres (a shift
// across a notch moves its edge out along the notch's ray by the shift over
// the tangent of the notch's half angle); registered, the outline is the
// star's own within the strip's reach again, and the views' mean shift
// is kept (the outline stays where the views together put the leaf).
TEST(LeafOutline, RegisteringTheViewsKeepsTheNotchesOfMisregisteredViews) {
  const Eigen::Vector2d shifts[8] = {{0.007, 0.000}, {-0.003, 0.006}, {-0.005, -0.004}, {0.002, -0.007},
                                     {0.006, 0.004}, {-0.007, 0.001}, {0.001, 0.005},   {-0.001, -0.005}};
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& s : shifts) mean += s / 8;
  std::vector<Eigen::Vector3d> points;
  std::vector<int> views;
  for (int v = 0; v < 8; ++v) {
    AddGrid([](double x, double y) { return std::hypot(x, y) <= StarRadius(std::atan2(y, x)); }, v, shifts[v], &points,
            &views);
  }
  // The rays from the views' mean position, so that only the registration
  // differs between the two measurements.
  const Eigen::Vector3d centre = kCentre + Eigen::Vector3d(mean.x(), mean.y(), 0);
  LeafOutlineOptions unaligned = Rays(120);
  unaligned.align_rounds = 0;
  const LeafOutline before = MeasureLeafOutline(points, views, centre, kNormal, unaligned);
  const LeafOutline after = MeasureLeafOutline(points, views, centre, kNormal, Rays(120));
  ASSERT_EQ(before.angle_rad.size(), 120u);
  ASSERT_EQ(after.angle_rad.size(), 120u);
  double notch_before = 1, notch_after = 1, worst_after = 0, worst_before = 0;
  for (size_t i = 0; i < 120; ++i) {
    const double expected = StarRadius(after.angle_rad[i]);
    worst_before = std::max(worst_before, std::abs(before.radius_m[i] - expected));
    worst_after = std::max(worst_after, std::abs(after.radius_m[i] - expected));
    notch_before = std::min(notch_before, before.radius_m[i]);
    notch_after = std::min(notch_after, after.radius_m[i]);
  }
  EXPECT_GT(worst_before, 0.012);  // measured 17 mm, at the notches
  EXPECT_GT(notch_before, 0.042);
  EXPECT_LT(notch_after, 0.041);
  EXPECT_LT(worst_after, 0.004);  // measured 2.3 mm: the strip's reach on the notch's steep walls
}

// Each point is tried only on the rays whose strips can hold it, and not
// at all when its distance from the centre is within the edges its rays
// already have: the same radii, bit for bit, as trying every point on
// every ray (points near the centre, where a strip holds a point at any
// angle, included), for a disk and for the star with its notches.
TEST(LeafOutline, TryingEachPointOnNearbyRaysOnlyIsTheFullScan) {
  for (const bool star : {false, true}) {
    std::vector<Eigen::Vector3d> points;
    std::vector<int> views;
    uint64_t state = 88172645463325252ull;
    auto uniform = [&state] {  // xorshift64: a fixed, self-contained sequence
      state ^= state << 13, state ^= state >> 7, state ^= state << 17;
      return static_cast<double>(state >> 11) / 9007199254740992.0;
    };
    for (int k = 0; k < 4000; ++k) {
      const double a = 2 * M_PI * uniform();
      const double r = (star ? StarRadius(a) : 0.1) * std::sqrt(uniform()) * (k % 10 == 0 ? 0.02 : 1.0);
      points.emplace_back(r * std::cos(a), r * std::sin(a), 0.5);
      views.push_back(k % 5);
    }
    for (int num_rays : {7, 64, 200}) {
      LeafOutlineOptions o = Rays(num_rays);
      o.half_width_m = 0.003;
      o.align_rounds = 0;
      const LeafOutline measured = MeasureLeafOutline(points, views, kCentre, kNormal, o);
      // The full scan: every ray, every point, the same strip test.
      std::vector<double> expected;
      for (int i = 0; i < num_rays; ++i) {
        const double a = -M_PI + 2.0 * M_PI * i / num_rays;
        const Eigen::Vector2d dir(std::cos(a), std::sin(a));
        double edge[5] = {0, 0, 0, 0, 0};
        for (size_t k = 0; k < points.size(); ++k) {
          const Eigen::Vector2d p(points[k].x(), points[k].y());
          const double along = p.dot(dir);
          if (along > edge[views[k]] && std::abs(p.x() * dir.y() - p.y() * dir.x()) <= o.half_width_m) {
            edge[views[k]] = along;
          }
        }
        const double farthest = *std::max_element(edge, edge + 5);
        if (farthest <= 0) continue;
        std::vector<double> seen;
        for (double e : edge) {
          if (e > 0 && e >= farthest - o.view_tolerance_m) seen.push_back(e);
        }
        std::sort(seen.begin(), seen.end());
        const size_t m = seen.size();
        expected.push_back(m % 2 == 1 ? seen[m / 2] : 0.5 * (seen[m / 2 - 1] + seen[m / 2]));
      }
      ASSERT_EQ(measured.radius_m.size(), expected.size()) << num_rays;
      for (size_t i = 0; i < expected.size(); ++i)
        EXPECT_EQ(measured.radius_m[i], expected[i]) << (star ? "star " : "disk ") << num_rays << " ray " << i;
    }
  }
}

TEST(LeafOutline, RaysWithoutPointsAreLeftOut) {
  std::vector<Eigen::Vector3d> points;
  std::vector<int> views;
  // Half a disk (y > 0.005): rays pointing into y < 0 find no point.
  AddGrid([](double x, double y) { return std::hypot(x, y) <= 0.1 && y > 0.005; }, 0, Eigen::Vector2d::Zero(), &points,
          &views);
  const LeafOutline o = MeasureLeafOutline(points, views, kCentre, kNormal, Rays(8));
  EXPECT_EQ(o.num_rays, 8);
  ASSERT_EQ(o.angle_rad.size(), 3u);  // π/4, π/2, 3π/4
  for (double a : o.angle_rad) EXPECT_GT(a, 0.1);
  EXPECT_TRUE(CheckLeafOutline(o, kNormal).empty());
}

TEST(LeafOutline, VerticesWorldPlacesTheRaysInThePlane) {
  LeafOutline o;
  o.num_rays = 4;
  o.frame_x_world = Eigen::Vector3d(0, 1, 0);
  o.angle_rad = {-M_PI / 2, 0.0, M_PI / 2};
  o.radius_m = {0.1, 0.2, 0.3};
  const Eigen::Vector3d normal(1, 0, 0);
  const std::vector<Eigen::Vector3d> v = o.VerticesWorld(Eigen::Vector3d(1, 2, 3), normal);
  ASSERT_EQ(v.size(), 3u);
  // frame_y = normal × frame_x = x × y = z.
  EXPECT_NEAR((v[0] - Eigen::Vector3d(1, 2, 3 - 0.1)).norm(), 0, 1e-12);
  EXPECT_NEAR((v[1] - Eigen::Vector3d(1, 2.2, 3)).norm(), 0, 1e-12);
  EXPECT_NEAR((v[2] - Eigen::Vector3d(1, 2, 3.3)).norm(), 0, 1e-12);
}

TEST(LeafOutline, CheckNamesWhatIsWrong) {
  LeafOutline good;
  good.num_rays = 8;
  good.frame_x_world = Eigen::Vector3d::UnitX();
  good.angle_rad = {-1.0, 0.0, 1.0};
  good.radius_m = {0.1, 0.1, 0.1};
  EXPECT_EQ(CheckLeafOutline(good, kNormal), "");
  auto problem = [&](auto mutate) {
    LeafOutline o = good;
    mutate(&o);
    return CheckLeafOutline(o, kNormal);
  };
  EXPECT_EQ(problem([](LeafOutline* o) {
              o->angle_rad = {-1.0, 1.0, 0.0};
            }),
            "angles are not strictly increasing at 2");
  EXPECT_EQ(problem([](LeafOutline* o) { o->angle_rad[2] = 4.0; }), "angle 2 (4) is outside [-pi, pi)");
  EXPECT_EQ(problem([](LeafOutline* o) { o->radius_m[1] = -0.1; }), "radius 1 (-0.1) is not a positive number");
  EXPECT_EQ(problem([](LeafOutline* o) { o->radius_m.pop_back(); }), "angles_rad and radii_m differ in length");
  EXPECT_EQ(problem([](LeafOutline* o) { o->frame_x_world = Eigen::Vector3d(0, 0, 1); }),
            "frame_x is not in the leaf plane");
  EXPECT_EQ(problem([](LeafOutline* o) { o->frame_x_world = Eigen::Vector3d(2, 0, 0); }),
            "frame_x is not a unit vector");
  EXPECT_EQ(problem([](LeafOutline* o) { o->num_rays = 2; }), "num_rays must be at least 3");
  EXPECT_EQ(problem([](LeafOutline* o) {
              o->num_rays = 3;
              o->angle_rad.push_back(2.0);
              o->radius_m.push_back(0.1);
            }),
            "more vertices than rays");
}

}  // namespace
}  // namespace seereach
