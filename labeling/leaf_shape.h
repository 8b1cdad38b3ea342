#pragma once
// A shape-aware occluder model: the leaf as a planar lobed polygon, tilted
// by its fitted normal, instead of the circumscribed disk of
// labeling/criterion.h (which stays the named, selectable "disk" model).
//
// The polygon is built only from what reconstruction estimates on real
// data: the five leaf keypoints (centre, tip, base, left, right) and the
// leaf plane's normal. In the leaf plane (origin at the centre, e_y towards
// the tip) it has six vertices, in angular order:
//   tip, left lobe tip, lower-left lobe tip, base (the petiolar sinus),
//   lower-right lobe tip, right lobe tip.
// The lower lobes are not annotated; they are placed by the palmate
// (five-lobed) layout of a grape leaf: as far past the side lobe as the side
// lobe is from the tip (angle), at the side lobe's distance from the centre.
// The sinuses between the lobes are not annotated either and are not
// guessed: the edges run straight from lobe tip to lobe tip, so the blade
// between two lobes that bulges out of that chord and the sinus cut into it
// cancel to first order (for a palmate leaf whose lobes are as wide as the
// sinuses are deep: docs/criterion.md gives the area of the simulator's
// mesh against it).
//
// Evaluation (the disk criterion's geometry, generalised). For the camera C,
// target centre B (radius r_B, a disk facing the camera) and axis
// u = (B − C)/d, each leaf point Q has an axial distance L_Q = (B − Q)·u and
// a lateral offset q_Q ⊥ u. From C(d') = B − d'u its shadow on the target
// plane is q_Q · d'/(d' − L_Q): central projection maps the planar polygon
// (clipped to 0 < L < d) onto a polygon, whose overlap with the target disk
// is computed in closed form (polygon ∩ circle: one triangle–circle term per
// edge). A point's shadow is inside the target iff d' > d*_Q =
// r_B L_Q / (r_B − |q_Q|), so as the camera approaches the set of occluding
// leaf points only shrinks: "any overlap" is monotone in d', and for a
// parallel disk leaf min_Q d*_Q is the criterion's d*.
//
//   hidden       the shadow covers more than 1 − v_min of the target's area
//                (v_min = 1: any overlap above 1e-9 of it, below the rounding
//                of the area sum: the disk criterion's semantics)
//   crosses axis the approach line C → B meets the polygon (the shadow
//                contains the axis point): the camera would have to pass
//                through the leaf, so approaching cannot clear it
//   sign         0 when not hidden; −1 when hidden and crossing the axis, or
//                hidden still at the closest reach; +1 otherwise
//   d*           the generalised critical distance: the largest d' < d at
//                which the leaf no longer hides the target (bisection on the
//                closed-form overlap, to 1e-4 relative); +inf when none
//
// Cost per evaluation (6 vertices): the sign takes one projection, one
// clip and one circle ∩ polygon overlap, plus one overlap at the closest
// reach when the leaf hides the target laterally, and d* about 14 more
// (bisection). In the belief stage that is 2–2.7× the disk criterion per
// sample (docs/BENCHMARKS.md, "Occluder models").
//
// Not modelled: leaf curl (the leaf is planar), holes, lobes whose shape
// departs from the palmate layout above (the depth outline model measures
// the shape instead), and occluders other than leaves (canes, posts, other
// bunches) unless the caller passes them as polygons.

#include <array>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "labeling/criterion.h"

namespace seereach {

// Which occluder model turns geometry into a sign. kDepthOutline is the
// same evaluation on the leaf's outline measured from depth
// (reconstruction/leaf_outline.h) instead of the keypoints' lobed polygon.
enum class OccluderModel { kDisk, kLobedPolygon, kDepthOutline };
const char* OccluderModelName(OccluderModel model);  // "disk", "lobed_polygon", "depth_outline"
std::optional<OccluderModel> OccluderModelFromName(const std::string& name);
std::vector<std::string> OccluderModelNames();  // every model's name, in enum order

inline constexpr int kLeafPolygonVertices = 6;
// Polygons up to this many vertices are evaluated without allocating.
inline constexpr int kMaxFastPolygonVertices = 128;

// The camera cannot pass through a leaf: the clearance it keeps in front of
// the plane of a leaf whose disk its approach line crosses (the physical
// sign's rule, sim/approach_sign.h, and the polygon models').
inline constexpr double kLeafClearance_m = 0.01;

// Where an approach from `camera_world` towards `target_world` stops in
// front of the leaf disk (centre, normal, radius): the camera-to-target
// distance d − s + clearance, s the distance from the camera at which the
// line meets the leaf's plane within its disk; 0 when the line misses the
// disk between camera and target (the leaf does not stop the approach).
double LeafStopDistance(const Eigen::Vector3d& camera_world, const Eigen::Vector3d& target_world,
                        const Eigen::Vector3d& leaf_centre_world, const Eigen::Vector3d& leaf_normal_world,
                        double leaf_radius_m, double clearance_m);

// The five keypoints (world, metres) and the plane's unit normal.
struct LeafKeypoints {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Vector3d tip = Eigen::Vector3d::Zero();
  Eigen::Vector3d base = Eigen::Vector3d::Zero();
  Eigen::Vector3d left = Eigen::Vector3d::Zero();
  Eigen::Vector3d right = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
};

// The polygon in the leaf frame: vertex i at centre + x_i e_x + y_i e_y,
// e_y the tip direction in the plane, e_x = e_y × normal.
struct LeafShape {
  std::array<Eigen::Vector2d, kLeafPolygonVertices> vertices_m;
  double radius_m = 0;  // |tip − centre| in the plane: the scale the belief resamples
};

// Builds the shape; false (with *error naming the keypoint) when the
// keypoints do not span a lobed leaf: a tip at the centre, a normal that is
// not unit, or left/right/base not on their sides of the tip–base axis.
bool BuildLeafShape(const LeafKeypoints& keypoints, LeafShape* shape, std::string* error);

// The world polygon of `shape` with its centre at `centre_world`, in the
// plane of `normal_world`, e_y along `tip_direction_world` (projected into
// the plane), every vertex scaled by `scale`.
std::array<Eigen::Vector3d, kLeafPolygonVertices> PlaceLeafShape(const LeafShape& shape,
                                                                 const Eigen::Vector3d& centre_world,
                                                                 const Eigen::Vector3d& normal_world,
                                                                 const Eigen::Vector3d& tip_direction_world,
                                                                 double scale = 1.0);

struct PolygonModelOptions {
  double visible_fraction_min = 0.95;  // v_min, as the physical sign
  // The closest camera-to-target distance the approach reaches (the arm's
  // reach, or the stop in front of another leaf: LeafStopDistance): a leaf
  // that still hides the target there makes approaching useless (−1).
  double closest_reach_m = 0.2;
  bool compute_d_star = true;  // else d_star_m stays +inf (the sign does not need it)

  bool IsValid(std::string* error) const;
};

struct PolygonSignResult {
  CriterionStatus status = CriterionStatus::kOk;
  LeafRegime regime = LeafRegime::kInvalid;  // near-axis = crosses the axis; lateral; distant = not hidden
  ApproachSign sign = ApproachSign::kNone;
  bool hidden = false;
  bool crosses_axis = false;
  double hidden_fraction = 0;  // of the target's area, at d
  double d_m = 0;
  double L_m = 0;        // (B − centroid)·u, for reports
  double delta_L_m = 0;  // lateral offset of the centroid
  bool has_d_star = false;
  double d_star_m = 0;  // +inf when !has_d_star
};

// Fraction of the target disk (radius r_B, centre B, facing C) that the
// polygon's shadow covers, for the camera at C. The polygon is clipped to
// the slab strictly between target and camera planes.
double PolygonHiddenFraction(const Eigen::Vector3d& camera_world, const Eigen::Vector3d& target_world,
                             double target_radius_m, std::span<const Eigen::Vector3d> polygon_world);

PolygonSignResult EvaluatePolygonLeaf(const Eigen::Vector3d& camera_world, const Eigen::Vector3d& target_world,
                                      double target_radius_m, std::span<const Eigen::Vector3d> polygon_world,
                                      const PolygonModelOptions& options);

// Several leaves judged together, as the physical sign judges the scene:
// the target is hidden when the union of the leaves' shadows covers more
// than 1 − v_min of it, though no leaf alone may (two leaves grazing it
// from either side). Shadows only shrink as the camera approaches (see
// above), so the union's sign needs the union at two distances only: now
// (d) and where the approach ends (options.closest_reach_m): hidden now and
// still hidden there is −1, hidden now and clear there +1, not hidden 0.
// `per_leaf` holds each polygon's EvaluatePolygonLeaf result with these
// options (only sign and hidden_fraction are read). The union is computed
// only when it can differ from the leaves one at a time: when no leaf alone
// hides the target but their fractions sum to more than 1 − v_min, or when
// the leaves that hide it each clear it at the end of the approach but
// their fractions there sum to more; otherwise the result is CombineSigns
// over per_leaf. v_min = 1 ("any overlap") or a target of radius 0 has no
// such case.
ApproachSign CombinePolygonLeaves(const Eigen::Vector3d& camera_world, const Eigen::Vector3d& target_world,
                                  double target_radius_m,
                                  std::span<const std::span<const Eigen::Vector3d>> polygons_world,
                                  std::span<const PolygonSignResult> per_leaf, const PolygonModelOptions& options);

// Chords across the target that PolygonsHiddenFraction sums over.
inline constexpr int kUnionChords = 128;

// Fraction of the target disk that the union of the polygons' shadows
// covers, for the camera at C: along each of kUnionChords parallel chords
// of the target (at the midpoints of equal strips) the covered length is
// exact (the shadows' crossings, merged); the fraction is their sum over
// the chords' summed length, so a full cover is exactly 1. Against the
// closed form of one polygon it is within 1.5e-3 (the midpoint rule
// over the strips; tests). The target's radius must be positive.
double PolygonsHiddenFraction(const Eigen::Vector3d& camera_world, const Eigen::Vector3d& target_world,
                              double target_radius_m, std::span<const std::span<const Eigen::Vector3d>> polygons_world);

// Area of the intersection of the circle of radius r at the origin and the
// simple polygon `vertices` (either orientation), in closed form.
double CirclePolygonOverlapArea(double radius, std::span<const Eigen::Vector2d> vertices);

}  // namespace seereach
