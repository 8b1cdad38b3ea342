#include "reconstruction/sphere_fit.h"

#include <Eigen/Cholesky>

#include "core/error.h"

namespace seereach {
namespace {

// The residual |p - c| - r and its Jacobian row at x = (c, r); false at the
// centre, where the direction is undefined.
bool Residual(const Eigen::Vector3d& p, const Eigen::Vector4d& x, Eigen::Vector4d* j, double* r) {
  const Eigen::Vector3d d = p - x.head<3>();
  const double len = d.norm();
  if (!(len > 0)) return false;
  *j << -d / len, -1.0;
  *r = len - x(3);
  return true;
}

}  // namespace

Eigen::Vector4d RefineSphere(const std::vector<Eigen::Vector3d>& points, const std::vector<int>& indices,
                             Eigen::Vector4d x) {
  for (int iteration = 0; iteration < 20; ++iteration) {
    Eigen::Matrix4d jtj = Eigen::Matrix4d::Zero();
    Eigen::Vector4d jtr = Eigen::Vector4d::Zero();
    for (const int i : indices) {
      Eigen::Vector4d j;
      double r = 0;
      if (!Residual(points[i], x, &j, &r)) continue;
      jtj += j * j.transpose();
      jtr += j * r;
    }
    const Eigen::LDLT<Eigen::Matrix4d> ldlt(jtj);
    if (ldlt.info() != Eigen::Success) break;
    const Eigen::Vector4d step = -ldlt.solve(jtr);
    if (!step.allFinite()) break;
    x += step;
    if (step.norm() < 1e-9) break;
  }
  return x;
}

SphereJackknife::SphereJackknife(const std::vector<Eigen::Vector3d>& points, const std::vector<int>& group,
                                 const Eigen::Vector4d& fit)
    : fit_(fit) {
  SEEREACH_CHECK(points.size() == group.size(), "one group per point");
  for (size_t i = 0; i < points.size(); ++i) {
    Eigen::Vector4d j;
    double r = 0;
    Normal& g = groups_[group[i]];
    ++g.n;
    ++total_.n;
    if (!Residual(points[i], fit, &j, &r)) continue;
    g.jtj += j * j.transpose();
    g.jtr += j * r;
  }
  for (const auto& [id, g] : groups_) {
    total_.jtj += g.jtj;
    total_.jtr += g.jtr;
  }
}

int SphereJackknife::NumPointsWithout(int group) const {
  const auto it = groups_.find(group);
  return total_.n - (it == groups_.end() ? 0 : it->second.n);
}

std::optional<Eigen::Vector4d> SphereJackknife::Without(int group) const {
  Eigen::Matrix4d jtj = total_.jtj;
  Eigen::Vector4d jtr = total_.jtr;
  if (const auto it = groups_.find(group); it != groups_.end()) {
    jtj -= it->second.jtj;
    jtr -= it->second.jtr;
  }
  const Eigen::LDLT<Eigen::Matrix4d> ldlt(jtj);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive() || !(ldlt.vectorD().minCoeff() > 0)) return std::nullopt;
  const Eigen::Vector4d x = fit_ - ldlt.solve(jtr);
  if (!x.allFinite()) return std::nullopt;
  return x;
}

}  // namespace seereach
