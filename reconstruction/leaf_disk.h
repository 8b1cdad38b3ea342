#pragma once
// The geometry of depth fusion's leaf fit (depth_fusion.h), without PCL:
// the least-squares plane of a leaf's points, its disk (the smallest circle
// enclosing the points projected into the plane), and the delete-one-view
// refits of both that the jackknife covariance needs.

#include <map>
#include <optional>
#include <vector>

#include <Eigen/Core>

namespace seereach {

struct Circle2 {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  double radius = 0;
};

// Andrew's monotone chain: the indices of the convex hull's vertices, in
// order, without collinear points (fewer than 3 points: all of them).
std::vector<int> ConvexHullIndices(const std::vector<Eigen::Vector2d>& points);

// The smallest circle enclosing the points (Welzl on their convex hull, in a
// fixed shuffled order, so the result is reproducible).
Circle2 SmallestEnclosingCircle(const std::vector<Eigen::Vector2d>& points);

// A plane through points (PCA: the normal is the scatter's least
// eigenvector, u its largest, w = normal x u) and the disk of their
// projections: centre in 3D, radius.
struct PlaneDisk {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d u = Eigen::Vector3d::UnitX(), w = Eigen::Vector3d::UnitY();
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double radius = 0;
};
// Requires at least 3 points.
PlaneDisk FitPlaneDisk(const std::vector<Eigen::Vector3d>& points);

// Delete-one-group refits of FitPlaneDisk without refitting: the plane
// without a group follows from the other groups' point sums and scatter, its
// disk from the other groups' outline points only (each group's convex hull
// in the reference plane). Hull membership does not change under the
// in-plane rotation and shift of a refit, only under its tilt δ, which
// moves a point at height h off the reference plane by h·sin δ in
// projection (under 0.03 mm for depth fusion's 4 mm inlier band and a 0.5°
// tilt). Per refit this is a 3x3 eigenproblem and a circle through a few
// hundred points instead of a pass over every point and a sort of them.
class PlaneDiskJackknife {
 public:
  // `group[i]` is the group (view) of `points[i]`; `reference_normal` is the
  // normal of the full fit (the refits' normals are oriented like it).
  PlaneDiskJackknife(const std::vector<Eigen::Vector3d>& points, const std::vector<int>& group,
                     const Eigen::Vector3d& reference_normal);

  int num_points() const { return n_; }
  // Every group's outline points: their convex hull is the hull of all the
  // points (in any plane near the reference one), so the full fit's disk
  // follows from them too.
  std::vector<Eigen::Vector3d> OutlinePoints() const;
  int NumPointsWithout(int group) const;
  // The plane and disk of the points of every other group; nullopt with
  // fewer than 3 points left.
  std::optional<PlaneDisk> Without(int group) const;

 private:
  struct Group {
    int n = 0;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();      // of the points relative to origin_
    Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();  // sum of d d^T, d relative to origin_
    std::vector<Eigen::Vector3d> outline;               // hull points, relative to origin_
  };
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero(), normal_ = Eigen::Vector3d::UnitZ();
  std::map<int, Group> groups_;
  int n_ = 0;
  Eigen::Vector3d sum_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d scatter_ = Eigen::Matrix3d::Zero();
};

}  // namespace seereach
