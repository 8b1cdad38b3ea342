#include "labeling/leaf_shape.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

namespace seereach {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();
constexpr double kTwoPi = 2.0 * M_PI;
// The fixed-size path takes up to kMaxInput vertices; each clipping plane
// can at most double a (non-convex) polygon's vertex count.
constexpr int kMaxInput = kMaxFastPolygonVertices;
constexpr int kMaxClipped = 4 * kMaxInput;

double Cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }

// Signed area of the circle (radius r, at the origin) ∩ the triangle
// (origin, a, b): split the edge where it crosses the circle; pieces inside
// contribute their triangle, pieces outside their circular sector.
double TriangleCircleArea(const Eigen::Vector2d& a, const Eigen::Vector2d& b, double r) {
  const Eigen::Vector2d e = b - a;
  const double qa = e.squaredNorm();
  Eigen::Vector2d points[4];
  int n = 0;
  points[n++] = a;
  if (qa > 0) {
    const double qb = a.dot(e);
    const double qc = a.squaredNorm() - r * r;
    const double disc = qb * qb - qa * qc;
    if (disc > 0) {
      const double root = std::sqrt(disc);
      const double t1 = (-qb - root) / qa, t2 = (-qb + root) / qa;
      if (t1 > 0 && t1 < 1) points[n++] = a + t1 * e;
      if (t2 > 0 && t2 < 1) points[n++] = a + t2 * e;
    }
  }
  points[n++] = b;
  double area = 0;
  for (int i = 0; i + 1 < n; ++i) {
    const Eigen::Vector2d& p = points[i];
    const Eigen::Vector2d& q = points[i + 1];
    if ((0.5 * (p + q)).squaredNorm() < r * r) {
      area += 0.5 * Cross(p, q);
    } else {
      area += 0.5 * r * r * std::atan2(Cross(p, q), p.dot(q));
    }
  }
  return area;
}

// Crossing-number test of the origin against a closed polygon.
bool ContainsOrigin(std::span<const Eigen::Vector2d> polygon) {
  bool inside = false;
  const size_t n = polygon.size();
  for (size_t i = 0, j = n - 1; i < n; j = i++) {
    const Eigen::Vector2d& a = polygon[i];
    const Eigen::Vector2d& b = polygon[j];
    if ((a.y() > 0) != (b.y() > 0)) {
      const double x = a.x() + (0.0 - a.y()) * (b.x() - a.x()) / (b.y() - a.y());
      if (x > 0) inside = !inside;
    }
  }
  return inside;
}

// A leaf polygon in the approach frame: per vertex (L, q_a, q_b).
struct AxisFrame {
  double d = 0;
  Eigen::Vector3d u, a, b;
};

AxisFrame MakeFrame(const Eigen::Vector3d& camera, const Eigen::Vector3d& target) {
  AxisFrame f;
  f.d = (target - camera).norm();
  f.u = (target - camera) / f.d;
  // A perpendicular basis; which one does not matter (areas and insideness
  // are rotation invariant).
  const Eigen::Vector3d helper = std::abs(f.u.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  f.a = f.u.cross(helper).normalized();
  f.b = f.u.cross(f.a);
  return f;
}

// Clips the polygon (points (L, qa, qb)) to lo < L < hi (Sutherland–Hodgman,
// one plane at a time) and projects it from the camera at distance d_cam
// onto the target plane: q · d_cam / (d_cam − L).
int ShadowPolygon(std::span<const Eigen::Vector3d> axial, double lo, double hi, double d_cam,
                  std::array<Eigen::Vector2d, kMaxClipped>* shadow) {
  std::array<Eigen::Vector3d, kMaxClipped> buf_a, buf_b;
  int n = 0;
  for (const Eigen::Vector3d& p : axial) {
    if (n == kMaxClipped) break;
    buf_a[n++] = p;
  }
  auto clip = [](const std::array<Eigen::Vector3d, kMaxClipped>& in, int n_in, double bound, bool keep_above,
                 std::array<Eigen::Vector3d, kMaxClipped>* out) {
    int m = 0;
    for (int i = 0; i < n_in; ++i) {
      const Eigen::Vector3d& p = in[i];
      const Eigen::Vector3d& q = in[(i + 1) % n_in];
      const bool p_in = keep_above ? p.x() > bound : p.x() < bound;
      const bool q_in = keep_above ? q.x() > bound : q.x() < bound;
      if (p_in && m < kMaxClipped) (*out)[m++] = p;
      if (p_in != q_in && m < kMaxClipped) {
        const double t = (bound - p.x()) / (q.x() - p.x());
        (*out)[m++] = p + t * (q - p);
      }
    }
    return m;
  };
  n = clip(buf_a, n, lo, true, &buf_b);
  if (n < 3) return 0;
  n = clip(buf_b, n, hi, false, &buf_a);
  if (n < 3) return 0;
  for (int i = 0; i < n; ++i) {
    const double k = d_cam / (d_cam - buf_a[i].x());
    (*shadow)[i] = Eigen::Vector2d(buf_a[i].y(), buf_a[i].z()) * k;
  }
  return n;
}

// ShadowPolygon for any vertex count (the general path of large polygons
// and of the union of shadows), into reused buffers; `shadow` is left
// empty when fewer than 3 vertices survive the clipping.
void ShadowPolygonAnySize(std::span<const Eigen::Vector3d> axial, double d_cam, std::vector<Eigen::Vector3d>* scratch_a,
                          std::vector<Eigen::Vector3d>* scratch_b, std::vector<Eigen::Vector2d>* shadow) {
  auto clip = [](std::span<const Eigen::Vector3d> in, double bound, bool keep_above,
                 std::vector<Eigen::Vector3d>* out) {
    out->clear();
    for (size_t i = 0; i < in.size(); ++i) {
      const Eigen::Vector3d& p = in[i];
      const Eigen::Vector3d& q = in[(i + 1) % in.size()];
      const bool p_in = keep_above ? p.x() > bound : p.x() < bound;
      const bool q_in = keep_above ? q.x() > bound : q.x() < bound;
      if (p_in) out->push_back(p);
      if (p_in != q_in) out->push_back(p + (bound - p.x()) / (q.x() - p.x()) * (q - p));
    }
  };
  shadow->clear();
  clip(axial, 0.0, true, scratch_a);
  if (scratch_a->size() < 3) return;
  clip(*scratch_a, d_cam * (1.0 - 1e-6), false, scratch_b);
  if (scratch_b->size() < 3) return;
  for (const Eigen::Vector3d& p : *scratch_b)
    shadow->push_back(Eigen::Vector2d(p.y(), p.z()) * (d_cam / (d_cam - p.x())));
}

struct ShadowAt {
  int num_vertices = 0;
  double hidden_fraction = 0;
  bool contains_axis = false;
};

// The shadow of the (axial-frame) polygon from the camera at distance d_cam
// on the axis: the part of the leaf strictly between the planes counts.
ShadowAt Shadow(std::span<const Eigen::Vector3d> axial, double d_cam, double r_b) {
  std::array<Eigen::Vector2d, kMaxClipped> shadow;
  ShadowAt s;
  // A leaf point within a micrometre per metre of the camera plane would
  // project to infinity; it is at the lens and hides everything anyway.
  const double hi = d_cam * (1.0 - 1e-6);
  s.num_vertices = ShadowPolygon(axial, 0.0, hi, d_cam, &shadow);
  if (s.num_vertices == 0) return s;
  const std::span<const Eigen::Vector2d> poly(shadow.data(), s.num_vertices);
  s.contains_axis = ContainsOrigin(poly);
  if (r_b > 0) {
    // No edge within r_b of the axis: the target is wholly inside or wholly
    // outside the shadow, without the per-edge arc terms (most leaves of a
    // view are far from most targets).
    bool touches = false;
    const double r2 = r_b * r_b;
    for (int i = 0; i < s.num_vertices && !touches; ++i) {
      const Eigen::Vector2d& p = poly[i];
      const Eigen::Vector2d e = poly[(i + 1) % s.num_vertices] - p;
      const double len2 = e.squaredNorm();
      const double t = len2 > 0 ? std::clamp(-p.dot(e) / len2, 0.0, 1.0) : 0.0;
      touches = (p + t * e).squaredNorm() < r2;
    }
    if (!touches) {
      s.hidden_fraction = s.contains_axis ? 1.0 : 0.0;
    } else {
      s.hidden_fraction = std::clamp(CirclePolygonOverlapArea(r_b, poly) / (M_PI * r_b * r_b), 0.0, 1.0);
    }
  } else {
    s.hidden_fraction = s.contains_axis ? 1.0 : 0.0;
  }
  return s;
}

}  // namespace

const char* OccluderModelName(OccluderModel model) {
  switch (model) {
    case OccluderModel::kDisk: return "disk";
    case OccluderModel::kLobedPolygon: return "lobed_polygon";
    case OccluderModel::kDepthOutline: return "depth_outline";
  }
  return "unknown";
}

std::optional<OccluderModel> OccluderModelFromName(const std::string& name) {
  if (name == "disk") return OccluderModel::kDisk;
  if (name == "lobed_polygon") return OccluderModel::kLobedPolygon;
  if (name == "depth_outline") return OccluderModel::kDepthOutline;
  return std::nullopt;
}

std::vector<std::string> OccluderModelNames() {
  std::vector<std::string> names;
  for (OccluderModel m : {OccluderModel::kDisk, OccluderModel::kLobedPolygon, OccluderModel::kDepthOutline}) {
    names.push_back(OccluderModelName(m));
  }
  return names;
}

double LeafStopDistance(const Eigen::Vector3d& camera_world, const Eigen::Vector3d& target_world,
                        const Eigen::Vector3d& leaf_centre_world, const Eigen::Vector3d& leaf_normal_world,
                        double leaf_radius_m, double clearance_m) {
  const double d = (target_world - camera_world).norm();
  if (!(d > 0)) return 0.0;
  const Eigen::Vector3d u = (target_world - camera_world) / d;
  const Eigen::Vector3d n = leaf_normal_world.normalized();
  const double denom = u.dot(n);
  if (std::abs(denom) < 1e-12) return 0.0;
  const double s = (leaf_centre_world - camera_world).dot(n) / denom;
  if (!(s > 0 && s < d)) return 0.0;
  if ((camera_world + s * u - leaf_centre_world).norm() > leaf_radius_m) return 0.0;
  return d - s + clearance_m;
}

bool BuildLeafShape(const LeafKeypoints& k, LeafShape* shape, std::string* error) {
  const Eigen::Vector3d* all[5] = {&k.centre, &k.tip, &k.base, &k.left, &k.right};
  for (const Eigen::Vector3d* p : all) {
    if (!p->allFinite()) {
      *error = "a leaf keypoint is not finite";
      return false;
    }
  }
  if (!k.normal.allFinite() || std::abs(k.normal.norm() - 1.0) > 1e-6) {
    *error = "normal: not a unit vector";
    return false;
  }
  const Eigen::Vector3d& n = k.normal;
  auto in_plane = [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d r = p - k.centre;
    return Eigen::Vector3d(r - r.dot(n) * n);
  };
  const Eigen::Vector3d t = in_plane(k.tip);
  const double rho_t = t.norm();
  if (!(rho_t > 1e-6)) {
    *error = "tip: at the leaf centre";
    return false;
  }
  const Eigen::Vector3d e_y = t / rho_t;
  const Eigen::Vector3d e_x = e_y.cross(n);
  auto polar = [&](const Eigen::Vector3d& p, double* rho, double* theta) {
    const Eigen::Vector3d r = in_plane(p);
    const double x = r.dot(e_x), y = r.dot(e_y);
    *rho = std::hypot(x, y);
    *theta = std::atan2(y, x);
    if (*theta < 0) *theta += kTwoPi;  // [0, 2π); the tip is at π/2
  };
  double rho_l, th_l, rho_r, th_r, rho_b, th_b;
  polar(k.left, &rho_l, &th_l);
  polar(k.right, &rho_r, &th_r);
  polar(k.base, &rho_b, &th_b);
  if (!(rho_b > 1e-6)) {
    *error = "base: at the leaf centre";
    return false;
  }
  // The two side lobes, by side of the tip–base line (which of them a
  // person calls left depends on which face of the leaf they see).
  double rho_a = rho_l, th_a = th_l, rho_c = rho_r, th_c = th_r;
  if (th_a < M_PI / 2 || th_a > 1.5 * M_PI) {
    std::swap(rho_a, rho_c);
    std::swap(th_a, th_c);
  }
  if (th_c < M_PI / 2) th_c += kTwoPi;  // the side right of the tip, in (3π/2, 5π/2)
  const bool a_ok = th_a > M_PI / 2 && th_a < 1.5 * M_PI;
  const bool c_ok = th_c > 1.5 * M_PI && th_c < 2.5 * M_PI;
  if (!a_ok || !c_ok || !(rho_a > 1e-6) || !(rho_c > 1e-6)) {
    *error = "left/right: the side lobes are not on the two sides of the tip";
    return false;
  }
  if (!(th_b > th_a && th_b < th_c)) {
    *error = "base: not between the side lobes, opposite the tip";
    return false;
  }
  // Lower lobes: one lobe spacing past the side lobes, kept between the
  // side lobe and the base when the spacing is wide.
  double th_la = 2 * th_a - M_PI / 2;
  if (!(th_la < th_b)) th_la = 0.5 * (th_a + th_b);
  double th_lc = 2 * th_c - 2.5 * M_PI;
  if (!(th_lc > th_b)) th_lc = 0.5 * (th_b + th_c);
  auto point = [](double rho, double theta) { return Eigen::Vector2d(rho * std::cos(theta), rho * std::sin(theta)); };
  shape->vertices_m = {point(rho_t, M_PI / 2), point(rho_a, th_a),  point(rho_a, th_la),
                       point(rho_b, th_b),     point(rho_c, th_lc), point(rho_c, th_c)};
  shape->radius_m = rho_t;
  return true;
}

std::array<Eigen::Vector3d, kLeafPolygonVertices> PlaceLeafShape(const LeafShape& shape,
                                                                 const Eigen::Vector3d& centre_world,
                                                                 const Eigen::Vector3d& normal_world,
                                                                 const Eigen::Vector3d& tip_direction_world,
                                                                 double scale) {
  const Eigen::Vector3d n = normal_world.normalized();
  Eigen::Vector3d e_y = tip_direction_world - tip_direction_world.dot(n) * n;
  if (!(e_y.norm() > 1e-12)) e_y = n.unitOrthogonal();
  e_y.normalize();
  const Eigen::Vector3d e_x = e_y.cross(n);
  std::array<Eigen::Vector3d, kLeafPolygonVertices> out;
  for (int i = 0; i < kLeafPolygonVertices; ++i) {
    out[i] = centre_world + scale * (shape.vertices_m[i].x() * e_x + shape.vertices_m[i].y() * e_y);
  }
  return out;
}

bool PolygonModelOptions::IsValid(std::string* error) const {
  if (!(visible_fraction_min > 0.0 && visible_fraction_min <= 1.0)) {
    *error = "visible fraction minimum (v_min) must be in (0, 1]";
    return false;
  }
  if (!(closest_reach_m >= 0.0) || !std::isfinite(closest_reach_m)) {
    *error = "closest reach must be a non-negative number";
    return false;
  }
  return true;
}

double CirclePolygonOverlapArea(double radius, std::span<const Eigen::Vector2d> vertices) {
  if (vertices.size() < 3 || !(radius > 0)) return 0.0;
  double area = 0;
  for (size_t i = 0; i < vertices.size(); ++i) {
    area += TriangleCircleArea(vertices[i], vertices[(i + 1) % vertices.size()], radius);
  }
  return std::abs(area);
}

namespace {

// The polygon in the axial frame of (camera, target); -1 when it has more
// vertices than the fixed-size path takes.
int ToAxial(const AxisFrame& f, const Eigen::Vector3d& target, std::span<const Eigen::Vector3d> polygon,
            std::array<Eigen::Vector3d, kMaxClipped>* axial) {
  if (polygon.size() > static_cast<size_t>(kMaxInput)) return -1;
  int n = 0;
  for (const Eigen::Vector3d& p : polygon) {
    const Eigen::Vector3d r = p - target;
    (*axial)[n++] = Eigen::Vector3d(-r.dot(f.u), r.dot(f.a), r.dot(f.b));
  }
  return n;
}

}  // namespace

double PolygonHiddenFraction(const Eigen::Vector3d& camera_world, const Eigen::Vector3d& target_world,
                             double target_radius_m, std::span<const Eigen::Vector3d> polygon_world) {
  const PolygonSignResult r = EvaluatePolygonLeaf(camera_world, target_world, target_radius_m, polygon_world,
                                                  PolygonModelOptions{1.0, 0.0, false});
  return r.hidden_fraction;
}

PolygonSignResult EvaluatePolygonLeaf(const Eigen::Vector3d& camera_world, const Eigen::Vector3d& target_world,
                                      double target_radius_m, std::span<const Eigen::Vector3d> polygon_world,
                                      const PolygonModelOptions& options) {
  PolygonSignResult r;
  r.d_star_m = kInfinity;
  bool finite = camera_world.allFinite() && target_world.allFinite() && std::isfinite(target_radius_m);
  for (const Eigen::Vector3d& p : polygon_world) finite = finite && p.allFinite();
  if (!finite) {
    r.status = CriterionStatus::kNonFiniteInput;
    return r;
  }
  if (target_radius_m < 0) {
    r.status = CriterionStatus::kNegativeRadius;
    return r;
  }
  const double d = (target_world - camera_world).norm();
  if (!(d >= kMinCameraDistance_m)) {
    r.status = CriterionStatus::kCameraAtTarget;
    return r;
  }
  const AxisFrame f = MakeFrame(camera_world, target_world);
  r.d_m = d;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : polygon_world) centroid += p;
  if (!polygon_world.empty()) centroid /= static_cast<double>(polygon_world.size());
  const Eigen::Vector3d pb = centroid - target_world;
  r.L_m = -pb.dot(f.u);
  r.delta_L_m = (pb - pb.dot(f.u) * f.u).norm();

  std::array<Eigen::Vector3d, kMaxClipped> axial_buf;
  std::vector<Eigen::Vector3d> axial_big;
  std::span<const Eigen::Vector3d> axial;
  const int n_axial = ToAxial(f, target_world, polygon_world, &axial_buf);
  if (n_axial >= 0) {
    axial = std::span<const Eigen::Vector3d>(axial_buf.data(), n_axial);
  } else {
    // Large polygons (tests approximating a disk): the general path.
    axial_big.reserve(polygon_world.size());
    for (const Eigen::Vector3d& p : polygon_world) {
      const Eigen::Vector3d q = p - target_world;
      axial_big.emplace_back(-q.dot(f.u), q.dot(f.a), q.dot(f.b));
    }
    axial = axial_big;
  }
  auto shadow = [&](double d_cam) {
    if (axial.size() <= static_cast<size_t>(kMaxInput)) return Shadow(axial, d_cam, target_radius_m);
    // Unbounded variant for large polygons.
    ShadowAt s;
    std::vector<Eigen::Vector3d> scratch_a, scratch_b;
    std::vector<Eigen::Vector2d> poly;
    ShadowPolygonAnySize(axial, d_cam, &scratch_a, &scratch_b, &poly);
    if (poly.empty()) return s;
    s.num_vertices = static_cast<int>(poly.size());
    s.contains_axis = ContainsOrigin(poly);
    s.hidden_fraction =
        target_radius_m > 0
            ? std::clamp(CirclePolygonOverlapArea(target_radius_m, poly) / (M_PI * target_radius_m * target_radius_m),
                         0.0, 1.0)
            : (s.contains_axis ? 1.0 : 0.0);
    return s;
  };

  const ShadowAt now = shadow(d);
  if (now.num_vertices == 0) {
    r.regime = LeafRegime::kNotCandidate;
    return r;
  }
  // The overlap sums one term per edge, so a shadow that misses the target
  // still leaves rounding of ~1e-16 of its area: a part per billion is the
  // least that counts as hidden (v_min = 1 means "any overlap" above that).
  const double threshold = std::max(1.0 - options.visible_fraction_min, 1e-9);
  r.hidden_fraction = now.hidden_fraction;
  r.hidden = now.hidden_fraction > threshold;
  r.crosses_axis = now.contains_axis;
  if (!r.hidden) {
    r.regime = r.crosses_axis ? LeafRegime::kNearAxis : LeafRegime::kDistant;
    return r;
  }
  if (r.crosses_axis) {
    r.regime = LeafRegime::kNearAxis;
    r.sign = ApproachSign::kHurts;
    return r;
  }
  r.regime = LeafRegime::kLateral;
  const double reach = options.closest_reach_m;
  if (!(reach < d) || shadow(reach).hidden_fraction > threshold) {
    r.sign = ApproachSign::kHurts;  // still hidden where the arm stops
    return r;
  }
  r.sign = ApproachSign::kHelps;
  if (options.compute_d_star) {
    double lo = reach, hi = d;  // clear at lo, hidden at hi
    while (hi - lo > 1e-4 * hi) {
      const double mid = 0.5 * (lo + hi);
      (shadow(mid).hidden_fraction > threshold ? hi : lo) = mid;
    }
    r.has_d_star = true;
    r.d_star_m = lo;
  }
  return r;
}

namespace {

// The shadow of a polygon on the target plane from the camera at distance
// d_cam on the axis of `f` (the part of the leaf strictly between the
// planes, as Shadow), any vertex count.
void ShadowOf(const AxisFrame& f, const Eigen::Vector3d& target, std::span<const Eigen::Vector3d> polygon, double d_cam,
              std::vector<Eigen::Vector3d>* axial, std::vector<Eigen::Vector3d>* scratch_a,
              std::vector<Eigen::Vector3d>* scratch_b, std::vector<Eigen::Vector2d>* shadow) {
  axial->clear();
  for (const Eigen::Vector3d& p : polygon) {
    const Eigen::Vector3d r = p - target;
    axial->emplace_back(-r.dot(f.u), r.dot(f.a), r.dot(f.b));
  }
  ShadowPolygonAnySize(*axial, d_cam, scratch_a, scratch_b, shadow);
}

}  // namespace

double PolygonsHiddenFraction(const Eigen::Vector3d& camera_world, const Eigen::Vector3d& target_world,
                              double target_radius_m,
                              std::span<const std::span<const Eigen::Vector3d>> polygons_world) {
  const double r = target_radius_m;
  if (!(r > 0)) return 0.0;
  const AxisFrame f = MakeFrame(camera_world, target_world);
  // Reused across calls: the belief calls this per sample in its rare
  // graze cases.
  thread_local std::vector<std::vector<Eigen::Vector2d>> shadows;
  thread_local std::vector<Eigen::Vector3d> axial, scratch_a, scratch_b;
  thread_local std::vector<std::pair<double, double>> intervals;
  thread_local std::vector<double> crossings;
  if (shadows.size() < polygons_world.size()) shadows.resize(polygons_world.size());
  for (size_t j = 0; j < polygons_world.size(); ++j) {
    ShadowOf(f, target_world, polygons_world[j], f.d, &axial, &scratch_a, &scratch_b, &shadows[j]);
  }
  const double h = 2.0 * r / kUnionChords;
  double covered = 0, total = 0;
  for (int c = 0; c < kUnionChords; ++c) {
    const double y = -r + (c + 0.5) * h;
    const double half = std::sqrt(std::max(0.0, r * r - y * y));
    total += 2.0 * half;
    intervals.clear();
    for (size_t j = 0; j < polygons_world.size(); ++j) {
      const std::vector<Eigen::Vector2d>& poly = shadows[j];
      crossings.clear();
      for (size_t i = 0, k = poly.size() - 1; i < poly.size(); k = i++) {
        const Eigen::Vector2d& a = poly[i];
        const Eigen::Vector2d& b = poly[k];
        if ((a.y() > y) != (b.y() > y)) crossings.push_back(a.x() + (y - a.y()) * (b.x() - a.x()) / (b.y() - a.y()));
      }
      std::sort(crossings.begin(), crossings.end());
      // Even–odd: inside between the 1st and 2nd crossing, 3rd and 4th, ...
      for (size_t i = 0; i + 1 < crossings.size(); i += 2) {
        const double lo = std::max(crossings[i], -half), hi = std::min(crossings[i + 1], half);
        if (hi > lo) intervals.emplace_back(lo, hi);
      }
    }
    std::sort(intervals.begin(), intervals.end());
    double end = -kInfinity;
    for (const auto& [lo, hi] : intervals) {
      if (hi <= end) continue;
      covered += hi - std::max(lo, end);
      end = hi;
    }
  }
  return total > 0 ? std::clamp(covered / total, 0.0, 1.0) : 0.0;
}

ApproachSign CombinePolygonLeaves(const Eigen::Vector3d& camera_world, const Eigen::Vector3d& target_world,
                                  double target_radius_m,
                                  std::span<const std::span<const Eigen::Vector3d>> polygons_world,
                                  std::span<const PolygonSignResult> per_leaf, const PolygonModelOptions& options) {
  ApproachSign combined = ApproachSign::kNone;
  for (const PolygonSignResult& r : per_leaf) combined = CombineSigns(combined, r.sign);
  // A leaf that hurts alone hurts in any union; "any overlap" and a point
  // target are decided by single leaves.
  if (combined == ApproachSign::kHurts || options.visible_fraction_min >= 1.0 || !(target_radius_m > 0)) {
    return combined;
  }
  const double threshold = 1.0 - options.visible_fraction_min;
  thread_local std::vector<std::span<const Eigen::Vector3d>> shading;
  shading.clear();
  double sum_now = 0, max_now = 0;
  for (size_t j = 0; j < per_leaf.size(); ++j) {
    if (per_leaf[j].hidden_fraction > 0) {
      shading.push_back(polygons_world[j]);
      sum_now += per_leaf[j].hidden_fraction;
      max_now = std::max(max_now, per_leaf[j].hidden_fraction);
    }
  }
  if (shading.size() < 2) return combined;
  const bool hidden_alone = max_now > threshold;
  if (!hidden_alone && (sum_now <= threshold ||
                        PolygonsHiddenFraction(camera_world, target_world, target_radius_m, shading) <= threshold)) {
    return ApproachSign::kNone;
  }
  // Hidden now, by one leaf (each hiding leaf clears at the end of the
  // approach: combined is +1) or by the union only.
  const double d = (target_world - camera_world).norm();
  const double reach = options.closest_reach_m;
  if (!(reach < d)) return ApproachSign::kHurts;
  const Eigen::Vector3d camera_at_reach = target_world - reach * (target_world - camera_world) / d;
  double sum_reach = 0;
  for (const std::span<const Eigen::Vector3d>& polygon : shading) {
    sum_reach += PolygonHiddenFraction(camera_at_reach, target_world, target_radius_m, polygon);
  }
  if (sum_reach > threshold &&
      PolygonsHiddenFraction(camera_at_reach, target_world, target_radius_m, shading) > threshold) {
    return ApproachSign::kHurts;
  }
  return ApproachSign::kHelps;
}

}  // namespace seereach
