#pragma once
// The least-squares sphere of depth fusion's bunch fit (depth_fusion.h),
// without PCL, and the delete-one-group refits its jackknife needs.

#include <map>
#include <optional>
#include <vector>

#include <Eigen/Core>

namespace seereach {

// Least-squares sphere (centre, radius) through `points[indices]`,
// residual |p - c| - r, by Gauss-Newton from `start` with the analytic
// Jacobian (at most 20 steps; stops below a 1e-9 m step).
Eigen::Vector4d RefineSphere(const std::vector<Eigen::Vector3d>& points, const std::vector<int>& indices,
                             Eigen::Vector4d start);

// Delete-one-group refits of a converged sphere fit by one Gauss-Newton
// step from it: the normal equations at the fit are sums over the groups,
// so without a group they are the totals minus its share. From the
// optimum of all points the optimum without one group is a step of about
// its influence away, and Gauss-Newton's error after one step is that step
// times the residual-to-radius ratio (a few mm over a few cm here), well
// below the spread the jackknife measures; the test compares with the
// converged refits.
class SphereJackknife {
 public:
  // `group[i]` is the group (view) of `points[i]`; `fit` = (centre, radius)
  // refined on all of them.
  SphereJackknife(const std::vector<Eigen::Vector3d>& points, const std::vector<int>& group,
                  const Eigen::Vector4d& fit);

  int NumPointsWithout(int group) const;
  // (centre, radius) without `group`; nullopt when the normal equations of
  // the rest are singular.
  std::optional<Eigen::Vector4d> Without(int group) const;

 private:
  struct Normal {
    int n = 0;
    Eigen::Matrix4d jtj = Eigen::Matrix4d::Zero();
    Eigen::Vector4d jtr = Eigen::Vector4d::Zero();
  };
  Eigen::Vector4d fit_ = Eigen::Vector4d::Zero();
  std::map<int, Normal> groups_;
  Normal total_;
};

}  // namespace seereach
