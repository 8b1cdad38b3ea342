#pragma once
// Small numeric helpers every layer shares: angle units, the skew
// (cross-product) matrix, sample quantiles. Header-only and allocation-free
// except Quantile, which sorts a copy.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <numbers>
#include <vector>

#include <Eigen/Core>

namespace seereach {

inline constexpr double kRadiansPerDegree = std::numbers::pi / 180.0;

constexpr double DegToRad(double deg) { return deg * kRadiansPerDegree; }
constexpr double RadToDeg(double rad) { return rad / kRadiansPerDegree; }

// [v]x: Skew(v) * w == v.cross(w).
inline Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

// The p-quantile of n sorted values as R's type 7 (and NumPy's default)
// defines it: h = (n - 1) p, interpolated linearly between the order
// statistics of ranks lo = floor(h) and hi = min(lo + 1, n - 1). Split in
// ranks and interpolation so that callers that select the two order
// statistics instead of sorting share the definition.
struct QuantileRanks {
  size_t lo = 0;
  size_t hi = 0;
  double h = 0.0;
};

inline QuantileRanks Type7Ranks(size_t n, double p) {
  QuantileRanks r;
  r.h = (static_cast<double>(n) - 1.0) * p;
  r.lo = static_cast<size_t>(std::floor(r.h));
  r.hi = std::min(r.lo + 1, n - 1);
  return r;
}

inline double Type7Interpolate(const QuantileRanks& r, double value_lo, double value_hi) {
  return value_lo + (r.h - static_cast<double>(r.lo)) * (value_hi - value_lo);
}

// Type 7 p-quantile of `values` (any order); 0 when empty.
inline double Quantile(std::vector<double> values, double p) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const QuantileRanks r = Type7Ranks(values.size(), p);
  return Type7Interpolate(r, values[r.lo], values[r.hi]);
}

}  // namespace seereach
