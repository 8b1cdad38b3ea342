#pragma once
// A pose as every file that stores one writes it:
//   {"rotation_wxyz": [w, x, y, z], "translation_m": [x, y, z]}
// (a_from_b: maps b-coordinates to a-coordinates; docs/design.md §2).

#include "core/json.h"
#include "core/quaternion.h"
#include "core/session.h"

namespace seereach {

inline Json PoseToJson(const Pose& pose) {
  const Eigen::Quaterniond& q = pose.rotation;
  return Json{{"rotation_wxyz", {q.w(), q.x(), q.y(), q.z()}},
              {"translation_m", {pose.translation.x(), pose.translation.y(), pose.translation.z()}}};
}

// The rotation through UnitQuaternionFromWxyz, so a written pose reads back
// bit for bit. Checks structure only as far as nlohmann's at(): callers
// validate against their schema (and the quaternion's norm where a file's
// contract requires it) first.
inline Pose PoseFromJson(const Json& j) {
  const Json& q = j.at("rotation_wxyz");
  const Json& t = j.at("translation_m");
  Pose pose;
  pose.rotation = UnitQuaternionFromWxyz(q.at(0).get<double>(), q.at(1).get<double>(), q.at(2).get<double>(),
                                         q.at(3).get<double>());
  pose.translation = Eigen::Vector3d(t.at(0).get<double>(), t.at(1).get<double>(), t.at(2).get<double>());
  return pose;
}

}  // namespace seereach
