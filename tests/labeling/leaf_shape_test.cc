// The lobed-polygon occluder model (labeling/leaf_shape.h) against closed
// forms: circle/polygon areas, the disk criterion in the limit of a round
// leaf parallel to the target, an edge-on leaf, the closest reach, the stop
// in front of a leaf disk on the approach line; several leaves judged
// together (the union of their shadows) against the sum of disjoint
// closed-form lenses.

#include "labeling/leaf_shape.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "core/rng.h"
#include "labeling/criterion.h"

namespace seereach {
namespace {

std::vector<Eigen::Vector2d> Square(double x0, double y0, double x1, double y1) {
  return {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}};
}

TEST(CirclePolygonOverlap, ClosedForms) {
  // Square inside the circle: the square's area.
  EXPECT_NEAR(CirclePolygonOverlapArea(1.0, Square(-0.5, -0.5, 0.5, 0.5)), 1.0, 1e-12);
  // Circle inside a large square: πr².
  EXPECT_NEAR(CirclePolygonOverlapArea(0.3, Square(-5, -5, 5, 5)), M_PI * 0.09, 1e-12);
  // Half plane through the centre: half the circle, either orientation.
  std::vector<Eigen::Vector2d> half = Square(0, -5, 5, 5);
  EXPECT_NEAR(CirclePolygonOverlapArea(1.0, half), M_PI / 2, 1e-12);
  std::reverse(half.begin(), half.end());
  EXPECT_NEAR(CirclePolygonOverlapArea(1.0, half), M_PI / 2, 1e-12);
  // A chord at x = h: the circular segment r² acos(h/r) − h sqrt(r² − h²).
  const double h = 0.4;
  EXPECT_NEAR(CirclePolygonOverlapArea(1.0, Square(h, -5, 5, 5)), std::acos(h) - h * std::sqrt(1 - h * h), 1e-12);
  // Disjoint.
  EXPECT_EQ(CirclePolygonOverlapArea(1.0, Square(2, 2, 3, 3)), 0.0);
}

// A regular N-gon circumscribing the disk of radius r (vertices at
// r / cos(π/N)), in the plane through `centre` with normal `normal`.
std::vector<Eigen::Vector3d> RoundLeaf(const Eigen::Vector3d& centre, const Eigen::Vector3d& normal, double r, int n) {
  const Eigen::Vector3d a = normal.unitOrthogonal(), b = normal.cross(a);
  const double rv = r / std::cos(M_PI / n);
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i < n; ++i) {
    const double t = 2 * M_PI * (i + 0.5) / n;
    out.push_back(centre + rv * (std::cos(t) * a + std::sin(t) * b));
  }
  return out;
}

TEST(LobedPolygon, RoundUntiltedLeafReducesToTheDiskCriterion) {
  // With v_min = 1 (any overlap hides) and no reach limit, a round leaf
  // parallel to the target is the disk criterion's leaf: same sign, same d*.
  PolygonModelOptions o;
  o.visible_fraction_min = 1.0;
  o.closest_reach_m = 0.0;
  Rng rng(20261218, 0);
  int compared = 0, lateral = 0;
  for (int i = 0; i < 3000; ++i) {
    const double r_b = rng.Uniform(0.01, 0.15);
    const double r_l = rng.Uniform(0.03, 0.12);
    const double dl = rng.Uniform(0, 1.5 * (r_b + r_l));
    const double L = rng.Uniform(0.02, 0.6);
    const double d = rng.Uniform(L + 0.01, 2.0);
    // Stay away from the boundaries, where a 720-gon and a disk may differ.
    if (std::abs(dl - r_l) < 0.01 * r_l || std::abs(dl - (r_b + r_l)) < 0.01 * (r_b + r_l)) continue;
    const SignResult disk = EvaluateApproach(d, L, dl, r_b, r_l);
    if (disk.has_d_star && std::abs(d - disk.d_star_m) < 0.01 * disk.d_star_m) continue;
    // A general 3D frame: axis u, target B, leaf P = B − L u + ΔL e.
    // One draw per statement, in GCC's order (core/rng.h).
    Eigen::Vector3d u, b;
    for (int k = 2; k >= 0; --k) u[k] = rng.Uniform(-1, 1);
    u.normalize();
    const Eigen::Vector3d e = u.unitOrthogonal();
    for (int k = 2; k >= 0; --k) b[k] = rng.Uniform(-1, 1);
    const Eigen::Vector3d c = b - d * u, p = b - L * u + dl * e;
    const std::vector<Eigen::Vector3d> leaf = RoundLeaf(p, u, r_l, 720);
    const PolygonSignResult poly = EvaluatePolygonLeaf(c, b, r_b, leaf, o);
    ASSERT_EQ(poly.status, CriterionStatus::kOk);
    EXPECT_EQ(ToInt(poly.sign), ToInt(disk.sign))
        << "r_B " << r_b << " r_L " << r_l << " dL " << dl << " L " << L << " d " << d;
    if (disk.sign == ApproachSign::kHelps) {
      ASSERT_TRUE(poly.has_d_star);
      EXPECT_NEAR(poly.d_star_m, disk.d_star_m, 2e-3 * disk.d_star_m);
      ++lateral;
    }
    ++compared;
  }
  EXPECT_GT(compared, 2000);
  EXPECT_GT(lateral, 100);
}

TEST(LobedPolygon, EdgeOnLeafHidesNothingThatTheDiskHides) {
  // A leaf whose plane contains the camera centre and the approach axis
  // casts a line, not an area: the disk criterion (which ignores the tilt)
  // calls it near-axis.
  const Eigen::Vector3d b(0, 0, 0), c(0, 0, -1), p(0, 0.01, -0.3);
  const std::vector<Eigen::Vector3d> leaf = RoundLeaf(p, Eigen::Vector3d::UnitX(), 0.05, 64);
  const PolygonSignResult r = EvaluatePolygonLeaf(c, b, 0.02, leaf, PolygonModelOptions{});
  EXPECT_EQ(r.sign, ApproachSign::kNone);
  EXPECT_NEAR(r.hidden_fraction, 0.0, 1e-9);
  EXPECT_EQ(EvaluateLeaf(ComputeLeafGeometry(c, b, p), 0.02, 0.05).sign, ApproachSign::kHurts);
}

TEST(LobedPolygon, ClosestReachAndVisibleFractionThreshold) {
  // Lateral round leaf with d* = r_B L / (r_B + r_L − ΔL) = 0.02·0.3/0.01 = 0.6 m.
  const Eigen::Vector3d b(0, 0, 0), u(0, 0, 1), c = b - 1.0 * u, p = b - 0.3 * u + Eigen::Vector3d(0.06, 0, 0);
  const std::vector<Eigen::Vector3d> leaf = RoundLeaf(p, u, 0.05, 720);
  PolygonModelOptions o;
  o.visible_fraction_min = 1.0;
  o.closest_reach_m = 0.2;
  PolygonSignResult r = EvaluatePolygonLeaf(c, b, 0.02, leaf, o);
  EXPECT_EQ(r.sign, ApproachSign::kHelps);
  EXPECT_NEAR(r.d_star_m, 0.6, 1e-3);
  // The arm stops before d*: approaching cannot clear it.
  o.closest_reach_m = 0.7;
  EXPECT_EQ(EvaluatePolygonLeaf(c, b, 0.02, leaf, o).sign, ApproachSign::kHurts);
  // Hidden fraction at d against the lens of the shadow (closed form): the
  // shadow is the leaf scaled by k = d/(d − L) about the axis point.
  const double k = 1.0 / 0.7;
  const double rs = 0.05 * k, cs = 0.06 * k, rb = 0.02;
  const double lens = rb * rb * std::acos((cs * cs + rb * rb - rs * rs) / (2 * cs * rb)) +
                      rs * rs * std::acos((cs * cs + rs * rs - rb * rb) / (2 * cs * rs)) -
                      0.5 * std::sqrt((-cs + rb + rs) * (cs + rb - rs) * (cs - rb + rs) * (cs + rb + rs));
  EXPECT_NEAR(r.hidden_fraction, lens / (M_PI * rb * rb), 2e-3);
  // Hidden means more than 1 − v_min of the target: a shadow of fraction f
  // counts when 1 − v_min is just below f, not when it is just above.
  o.closest_reach_m = 0.2;
  o.visible_fraction_min = 1.0 - 0.99 * r.hidden_fraction;
  EXPECT_EQ(EvaluatePolygonLeaf(c, b, 0.02, leaf, o).sign, ApproachSign::kHelps);
  o.visible_fraction_min = 1.0 - 1.01 * r.hidden_fraction;
  EXPECT_EQ(EvaluatePolygonLeaf(c, b, 0.02, leaf, o).sign, ApproachSign::kNone);
}

LeafKeypoints PalmateKeypoints(const Eigen::Vector3d& centre, const Eigen::Matrix3d& rotation, double r) {
  auto at = [&](double rho, double deg) {
    const double t = deg * M_PI / 180;
    return Eigen::Vector3d(centre + rotation * Eigen::Vector3d(rho * r * std::cos(t), rho * r * std::sin(t), 0));
  };
  LeafKeypoints k;
  k.centre = centre;
  k.tip = at(1.0, 90);
  k.left = at(0.97, 162);
  k.right = at(0.97, 18);
  k.base = at(0.59, 270);
  k.normal = rotation.col(2);
  return k;
}

TEST(LeafShape, PalmateLayoutFromTheKeypoints) {
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const LeafKeypoints k = PalmateKeypoints(Eigen::Vector3d(0.1, 0.2, 0.3), rot, 0.08);
  LeafShape shape;
  std::string error;
  ASSERT_TRUE(BuildLeafShape(k, &shape, &error)) << error;
  EXPECT_NEAR(shape.radius_m, 0.08, 1e-12);
  // Tip first, on +y; lower lobes at 162 + 72 = 234° and 18 − 72 = −54°,
  // as far out as the side lobes; the base is the petiolar sinus.
  EXPECT_NEAR(shape.vertices_m[0].x(), 0.0, 1e-12);
  EXPECT_NEAR(shape.vertices_m[0].y(), 0.08, 1e-12);
  EXPECT_NEAR(std::atan2(shape.vertices_m[2].y(), shape.vertices_m[2].x()) * 180 / M_PI, 234 - 360, 1e-9);
  EXPECT_NEAR(std::atan2(shape.vertices_m[4].y(), shape.vertices_m[4].x()) * 180 / M_PI, -54, 1e-9);
  EXPECT_NEAR(shape.vertices_m[2].norm(), 0.97 * 0.08, 1e-12);
  EXPECT_NEAR(shape.vertices_m[3].norm(), 0.59 * 0.08, 1e-12);
  // Vertices in angular order (a simple star-shaped polygon about the centre).
  double prev = -1e9;
  for (int i = 0; i < kLeafPolygonVertices; ++i) {
    double a = std::atan2(shape.vertices_m[i].y(), shape.vertices_m[i].x());
    if (a < M_PI / 2 - 1e-9) a += 2 * M_PI;
    EXPECT_GT(a, prev);
    prev = a;
  }
  // Left/right named from the other face give the same polygon.
  LeafKeypoints swapped = k;
  std::swap(swapped.left, swapped.right);
  LeafShape shape2;
  ASSERT_TRUE(BuildLeafShape(swapped, &shape2, &error));
  for (int i = 0; i < kLeafPolygonVertices; ++i)
    EXPECT_NEAR((shape.vertices_m[i] - shape2.vertices_m[i]).norm(), 0, 1e-12);
  // Placed back where it came from: the tip vertex is the tip keypoint.
  const auto world = PlaceLeafShape(shape, k.centre, k.normal, k.tip - k.centre);
  EXPECT_NEAR((world[0] - k.tip).norm(), 0, 1e-12);
  EXPECT_NEAR((world[1] - k.left).norm(), 0, 1e-12);
  EXPECT_NEAR((world[3] - k.base).norm(), 0, 1e-12);
  EXPECT_NEAR((world[5] - k.right).norm(), 0, 1e-12);
}

TEST(LeafShape, BadKeypointsNameTheField) {
  const LeafKeypoints good = PalmateKeypoints(Eigen::Vector3d::Zero(), Eigen::Matrix3d::Identity(), 0.1);
  LeafShape shape;
  std::string error;
  LeafKeypoints k = good;
  k.tip = k.centre;
  EXPECT_FALSE(BuildLeafShape(k, &shape, &error));
  EXPECT_NE(error.find("tip"), std::string::npos);
  k = good;
  k.base = k.centre;
  EXPECT_FALSE(BuildLeafShape(k, &shape, &error));
  EXPECT_NE(error.find("base"), std::string::npos);
  k = good;
  k.left = k.right;
  EXPECT_FALSE(BuildLeafShape(k, &shape, &error));
  EXPECT_NE(error.find("left/right"), std::string::npos);
  k = good;
  k.normal = Eigen::Vector3d(0, 0, 2);
  EXPECT_FALSE(BuildLeafShape(k, &shape, &error));
  EXPECT_NE(error.find("normal"), std::string::npos);
}

TEST(LeafStopDistance, TheApproachStopsInFrontOfALeafDiskOnItsLine) {
  const Eigen::Vector3d camera(0, 0, 0), target(0, 0, 1);
  const Eigen::Vector3d facing(0, 0, -1);
  // A disk facing the camera 0.3 m in front of the target, on the axis:
  // the camera stops 0.3 m + clearance from the target.
  EXPECT_NEAR(LeafStopDistance(camera, target, Eigen::Vector3d(0.02, 0, 0.7), facing, 0.05, 0.01), 0.31, 1e-12);
  // Its disk misses the axis (offset 6 cm > radius 5 cm): no stop.
  EXPECT_EQ(LeafStopDistance(camera, target, Eigen::Vector3d(0.06, 0, 0.7), facing, 0.05, 0.01), 0.0);
  // Behind the target or behind the camera: no stop.
  EXPECT_EQ(LeafStopDistance(camera, target, Eigen::Vector3d(0, 0, 1.2), facing, 0.05, 0.01), 0.0);
  EXPECT_EQ(LeafStopDistance(camera, target, Eigen::Vector3d(0, 0, -0.2), facing, 0.05, 0.01), 0.0);
  // Tilted by 60°: the line meets the plane where the tilt puts it. Plane
  // through (0.03, 0, 0.7) with normal (sin 60°, 0, cos 60°): on the axis
  // (x = 0) it is at z = 0.7 + 0.03 tan 60°, 0.03/cos 60° = 6 cm from the
  // centre: inside a 7 cm disk, outside a 5 cm one.
  const Eigen::Vector3d tilted(std::sin(M_PI / 3), 0, std::cos(M_PI / 3));
  const double z = 0.7 + 0.03 * std::tan(M_PI / 3);
  EXPECT_NEAR(LeafStopDistance(camera, target, Eigen::Vector3d(0.03, 0, 0.7), tilted, 0.07, 0.0), 1.0 - z, 1e-12);
  EXPECT_EQ(LeafStopDistance(camera, target, Eigen::Vector3d(0.03, 0, 0.7), tilted, 0.05, 0.0), 0.0);
  // Edge-on to the line: no crossing.
  EXPECT_EQ(LeafStopDistance(camera, target, Eigen::Vector3d(0, 0, 0.7), Eigen::Vector3d(1, 0, 0), 0.05, 0.01), 0.0);
}

TEST(PolygonHiddenFraction, FastAndGeneralPathsAgreeOnLargePolygons) {
  // A 128-gon (the allocation-free path's largest) and the same outline
  // with every vertex doubled (256, the general path) hide the same part.
  std::vector<Eigen::Vector3d> fast, general;
  for (int i = 0; i < kMaxFastPolygonVertices; ++i) {
    const double a = 2 * M_PI * i / kMaxFastPolygonVertices;
    const double r = 0.05 * (1.0 + 0.3 * std::cos(5 * a));
    const Eigen::Vector3d v(0.04 + r * std::cos(a), r * std::sin(a), 0.6);
    fast.push_back(v);
    general.push_back(v);
    general.push_back(v);
  }
  const Eigen::Vector3d camera(0, 0, 0), target(0, 0, 1);
  for (double r_b : {0.012, 0.03, 0.05}) {
    const double a = PolygonHiddenFraction(camera, target, r_b, fast);
    EXPECT_GT(a, 0.0);
    EXPECT_NEAR(a, PolygonHiddenFraction(camera, target, r_b, general), 1e-12) << r_b;
  }
}

// A five-lobed leaf outline, as the depth outline measures one.
std::vector<Eigen::Vector3d> LobedLeaf(const Eigen::Vector3d& centre, const Eigen::Vector3d& normal, double r,
                                       double phase) {
  const Eigen::Vector3d a = normal.unitOrthogonal(), b = normal.cross(a);
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i < 64; ++i) {
    const double t = 2 * M_PI * i / 64;
    const double rr = r * (1.0 + 0.3 * std::cos(5 * t + phase)) / 1.3;
    out.push_back(centre + rr * (std::cos(t) * a + std::sin(t) * b));
  }
  return out;
}

TEST(PolygonsHiddenFraction, OneShadowIsTheClosedFormAndOverlapsCountOnce) {
  // One polygon: the chords' sum against the closed form, on random leaves
  // (tilted, at random depths and offsets) and targets.
  Rng rng(20261224, 0);
  const Eigen::Vector3d camera(0, 0, 0), target(0, 0, 1);
  int partial = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const double r_b = 0.01 + 0.04 * rng.Uniform();
    // One draw per statement, in GCC's order (core/rng.h).
    Eigen::Vector3d centre;
    centre.z() = 0.3 + 0.6 * rng.Uniform();
    centre.y() = 0.12 * (rng.Uniform() - 0.5);
    centre.x() = 0.12 * (rng.Uniform() - 0.5);
    Eigen::Vector3d normal(0, 0, 1.0);
    normal.y() = 0.5 * (rng.Uniform() - 0.5);
    normal.x() = 0.5 * (rng.Uniform() - 0.5);
    normal.normalize();
    const double phase = rng.Uniform();
    const double radius = 0.03 + 0.05 * rng.Uniform();
    const std::vector<Eigen::Vector3d> leaf = LobedLeaf(centre, normal, radius, phase);
    const double exact = PolygonHiddenFraction(camera, target, r_b, leaf);
    const std::span<const Eigen::Vector3d> one[1] = {leaf};
    EXPECT_NEAR(PolygonsHiddenFraction(camera, target, r_b, one), exact, 1.5e-3) << trial;
    partial += exact > 0.01 && exact < 0.99;
  }
  EXPECT_GT(partial, 60);  // the trials cover partly hidden targets, not only all-or-nothing

  // Two shadows counted once where they overlap: a leaf twice is the leaf
  // once; two half-planes (large squares parallel to the target) on either
  // side of the axis that overlap in a strip cover the whole target; two
  // disjoint ones cover the sum of their parts.
  const std::vector<Eigen::Vector3d> leaf = LobedLeaf(Eigen::Vector3d(0.02, 0, 0.5), Eigen::Vector3d::UnitZ(), 0.05, 0);
  const std::span<const Eigen::Vector3d> once[1] = {leaf}, twice[2] = {leaf, leaf};
  EXPECT_EQ(PolygonsHiddenFraction(camera, target, 0.03, twice), PolygonsHiddenFraction(camera, target, 0.03, once));
  auto half_plane = [](double x0, double x1) {
    // At z = 0.5 the shadow on the target plane is twice the square.
    return std::vector<Eigen::Vector3d>{{x0, -1, 0.5}, {x1, -1, 0.5}, {x1, 1, 0.5}, {x0, 1, 0.5}};
  };
  const double r_b = 0.04;
  const std::vector<Eigen::Vector3d> left = half_plane(-1, 0.005), right = half_plane(-0.005, 1);
  const std::span<const Eigen::Vector3d> overlapping[2] = {left, right};
  EXPECT_DOUBLE_EQ(PolygonsHiddenFraction(camera, target, r_b, overlapping), 1.0);
  const std::vector<Eigen::Vector3d> far_left = half_plane(-1, -0.012), far_right = half_plane(0.008, 1);
  const std::span<const Eigen::Vector3d> l1[1] = {far_left}, r1[1] = {far_right}, both[2] = {far_left, far_right};
  EXPECT_NEAR(PolygonsHiddenFraction(camera, target, r_b, both),
              PolygonsHiddenFraction(camera, target, r_b, l1) + PolygonsHiddenFraction(camera, target, r_b, r1), 1e-12);
  EXPECT_NEAR(
      PolygonsHiddenFraction(camera, target, r_b, both),
      PolygonHiddenFraction(camera, target, r_b, far_left) + PolygonHiddenFraction(camera, target, r_b, far_right),
      1.5e-3);
}

// Two round leaves parallel to the target on either side of the axis, at
// the same lateral offset: their shadows are disjoint, so the union hides
// exactly the sum of the closed-form lenses.
struct GrazingPair {
  Eigen::Vector3d camera{0, 0, -1}, target{0, 0, 0};
  double r_b = 0.02;
  std::vector<Eigen::Vector3d> left, right;
  PolygonModelOptions options;

  // Leaves of radius 0.05 at L = 0.3, offset so that each alone hides
  // `fraction` of the target now (bisection on the closed form).
  explicit GrazingPair(double fraction) {
    const Eigen::Vector3d u(0, 0, 1);
    double lo = 0.03, hi = 0.07;  // hides much at lo, nothing at hi
    for (int i = 0; i < 60; ++i) {
      const double mid = 0.5 * (lo + hi);
      (PolygonHiddenFraction(camera, target, r_b, Leaf(mid, u)) > fraction ? lo : hi) = mid;
    }
    left = Leaf(-lo, u);
    right = Leaf(lo, u);
    options.visible_fraction_min = 0.95;
    options.compute_d_star = false;
  }
  static std::vector<Eigen::Vector3d> Leaf(double x, const Eigen::Vector3d& u) {
    return RoundLeaf(Eigen::Vector3d(x, 0, -0.3), u, 0.05, 720);
  }
  // Each leaf's hidden fraction with the camera at distance d' on the axis.
  double EachAt(double d) const {
    return PolygonHiddenFraction(target - d * Eigen::Vector3d::UnitZ(), target, r_b, right);
  }
  ApproachSign Together(double reach_m, ApproachSign* alone) {
    options.closest_reach_m = reach_m;
    const std::span<const Eigen::Vector3d> polygons[2] = {left, right};
    const PolygonSignResult per_leaf[2] = {EvaluatePolygonLeaf(camera, target, r_b, left, options),
                                           EvaluatePolygonLeaf(camera, target, r_b, right, options)};
    *alone = CombineSigns(per_leaf[0].sign, per_leaf[1].sign);
    return CombinePolygonLeaves(camera, target, r_b, polygons, per_leaf, options);
  }
};

TEST(CombinePolygonLeaves, TwoGrazingLeavesHideTogetherWhatNeitherHidesAlone) {
  // Each hides 4 % (< 1 − v_min = 5 %): alone, neither hides the target;
  // together 8 %.
  GrazingPair pair(0.04);
  ASSERT_NEAR(pair.EachAt(1.0), 0.04, 1e-6);
  ApproachSign alone;
  // Lateral leaves: approaching moves their shadows off the target. Where
  // the approach ends their sum is below 5 %: the union clears, +1.
  ASSERT_LT(2 * pair.EachAt(0.4), 0.05);
  EXPECT_EQ(pair.Together(0.4, &alone), ApproachSign::kHelps);
  EXPECT_EQ(alone, ApproachSign::kNone);
  // An approach that ends where together they still hide more than 5 %: −1.
  ASSERT_GT(2 * pair.EachAt(0.97), 0.05);
  EXPECT_EQ(pair.Together(0.97, &alone), ApproachSign::kHurts);
  EXPECT_EQ(alone, ApproachSign::kNone);
  // At 2 % each the union hides 4 %: visible, 0, as alone.
  GrazingPair light(0.02);
  EXPECT_EQ(light.Together(0.4, &alone), ApproachSign::kNone);
  EXPECT_EQ(alone, ApproachSign::kNone);
}

TEST(CombinePolygonLeaves, LeavesThatEachClearAloneCanStillHideTogether) {
  // Each hides 8 % now (hidden alone). Find the end of the approach where
  // each hides 3 %: alone each clears there (+1), together they hide 6 %.
  GrazingPair pair(0.08);
  double lo = 0.2, hi = 1.0;  // clear at lo, 3 % or more at hi
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo + hi);
    (pair.EachAt(mid) > 0.03 ? hi : lo) = mid;
  }
  ApproachSign alone;
  EXPECT_EQ(pair.Together(hi, &alone), ApproachSign::kHurts);
  EXPECT_EQ(alone, ApproachSign::kHelps);
  // Closer still, where the two together leave more than 95 % visible: +1.
  const double clear = 0.35;
  ASSERT_LT(2 * pair.EachAt(clear), 0.05);
  EXPECT_EQ(pair.Together(clear, &alone), ApproachSign::kHelps);
  // v_min = 1 ("any overlap"): single leaves decide, as before.
  pair.options.visible_fraction_min = 1.0;
  EXPECT_EQ(pair.Together(hi, &alone), alone);
}

TEST(OccluderModel, NamesRoundTrip) {
  for (OccluderModel m : {OccluderModel::kDisk, OccluderModel::kLobedPolygon, OccluderModel::kDepthOutline}) {
    EXPECT_EQ(OccluderModelFromName(OccluderModelName(m)), m);
  }
  EXPECT_FALSE(OccluderModelFromName("polygon").has_value());
}

}  // namespace
}  // namespace seereach
