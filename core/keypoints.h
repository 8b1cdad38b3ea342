#pragma once
// The rule of the keypoint layout that the COLMAP export, the association
// and the triangulation share.

#include <string_view>

#include "core/session.h"

namespace seereach {

// A bunch's rim keypoints (rim_top, rim_bottom, rim_left, rim_right) mark
// where its silhouette is in each view, a different 3D point in every view:
// they give the bunch's radius (reconstruction/objects.h) and are never
// triangulated, nor matched across views as one point.
inline bool IsRimKeypoint(ObjectCategory category, std::string_view keypoint) {
  return category == ObjectCategory::kBunch && keypoint.starts_with("rim_");
}

}  // namespace seereach
