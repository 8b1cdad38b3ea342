#pragma once
// A leaf's outline measured from its depth points, for occluder models that
// need the leaf's shape rather than its circumscribed disk.
//
// The plane inliers of a leaf are projected into its fitted plane; from
// the disk centre `num_rays` rays at equal angles are cast, and along
// each the farthest point within a narrow strip about the ray (half width
// `half_width_m`, about the point spacing) gives the outline's distance in
// that direction. The points, in angular order, are the vertices of a
// star-shaped polygon: a grape leaf's blade is star-shaped about its
// centre (every lobe and sinus is met once by a ray from the centre), so
// with rays closer than the sinuses are wide the polygon follows lobes and
// sinuses alike. (The farthest point of a whole angular sector would not:
// in a sector that holds a sinus it lies on the lobe beside it, and the
// sinus is filled.) A ray without a point in its strip (the part of the
// leaf that no view saw, or that the image border cut) is left out: the
// polygon then runs straight across it, and `num_rays` minus the
// vertex count says how many there were.
//
// Views are registered against each other before the edges are taken: a
// view's pose error shifts all its points of the leaf alike, and a shift
// across a sinus moves that view's edge out along the sinus's ray by the
// shift over the tangent of the sinus's half angle — several times the
// shift — so the median of misregistered views fills the sinuses and
// rounds the lobe tips. Each view's in-plane shift is fitted to the
// consensus outline on the rays where its edge agrees with it, the
// shifts' mean is removed (the leaf stays where the views together put
// it), and the edges are taken again.

#include <string>
#include <vector>

#include <Eigen/Core>

namespace seereach {

// 64 rays are 5.6 degrees apart, 1 cm of arc at 10 cm from the centre:
// closer than most sinuses of a grape leaf are wide.
inline constexpr int kDefaultLeafOutlineRays = 64;

struct LeafOutline {
  int num_rays = 0;  // rays cast (equal angles from frame_x); some may have found no point
  // In-plane unit vector the angles are measured from, towards
  // normal × frame_x (right-handed about the leaf's normal).
  Eigen::Vector3d frame_x_world = Eigen::Vector3d::UnitX();
  std::vector<double> angle_rad;  // strictly increasing, in [-π, π)
  std::vector<double> radius_m;   // distance from the disk centre, > 0

  // The vertices in the world, about `centre_world` in the plane spanned by
  // frame_x_world and normal_world × frame_x_world.
  std::vector<Eigen::Vector3d> VerticesWorld(const Eigen::Vector3d& centre_world,
                                             const Eigen::Vector3d& normal_world) const;
};

struct LeafOutlineOptions {
  int num_rays = kDefaultLeafOutlineRays;
  // Half width of the strip about each ray: about the point spacing.
  double half_width_m = 0.002;
  // A view's edge along a ray counts when it is within this of the
  // farthest view's: views whose edge is nearer saw a leaf or the image
  // border in front of the outline there.
  double view_tolerance_m = 0.015;
  // Rounds of registering each view's points to the consensus outline
  // (0: edges as the views' poses put them).
  int align_rounds = 2;
};

// The outline of `points_world` (the leaf's plane inliers; view_of_point
// the view each came from, 0-based) about `centre_world` in the plane of
// unit `normal_world`. Along each ray every view's farthest point in the
// strip is its edge there; the outline's distance is the median edge of
// the views within view_tolerance_m of the farthest one, after
// align_rounds rounds of shifting each view onto that median. frame_x is the
// world's up direction (z) projected into the plane, or x when the leaf
// lies flat; the first ray is along it.
LeafOutline MeasureLeafOutline(const std::vector<Eigen::Vector3d>& points_world, const std::vector<int>& view_of_point,
                               const Eigen::Vector3d& centre_world, const Eigen::Vector3d& normal_world,
                               const LeafOutlineOptions& options);

// Empty when `outline` is usable with `normal_world`, else what is wrong
// (for messages naming the field): ray count, sizes, angle order and
// range, radii, a frame_x that is not a unit vector in the plane.
std::string CheckLeafOutline(const LeafOutline& outline, const Eigen::Vector3d& normal_world);

}  // namespace seereach
