#pragma once
// Reading stored rotations back exactly.

#include <Eigen/Geometry>

namespace seereach {

// A quaternion from stored (w, x, y, z). One that is unit to rounding
// (|q|^2 within 1e-15 of 1, as a normalised quaternion is) is kept bit for
// bit, since normalising again can change its last bits and a written pose
// would not read back identical; any other is normalised.
Eigen::Quaterniond UnitQuaternionFromWxyz(double w, double x, double y, double z);

}  // namespace seereach
