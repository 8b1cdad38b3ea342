#pragma once
// Synthetic capture sessions with known geometry, the backbone of the tests
// (COLMAP's scene/synthetic.h is the model). Known 3D bunch and leaf points,
// known cameras and poses, exact projections: tests can assert numbers.
//
// This is not the vineyard simulator (sim/): images are flat drawings of
// the keypoints, depth is the exact z-depth of a background plane plus the
// keypoint discs, and nothing occludes anything.

#include <array>
#include <cstdint>
#include <filesystem>
#include <vector>

#include <Eigen/Core>

#include "core/session.h"

namespace seereach {

struct SyntheticSessionOptions {
  int num_views = 6;
  int num_bunches = 2;
  int leaves_per_bunch = 1;
  int width = 320;
  int height = 240;
  // OPENCV has mild distortion; OPENCV_FISHEYE and FOV a wide-angle lens.
  CameraModelType camera_model = CameraModelType::kOpenCV;
  bool with_depth = true;
  bool with_annotations = true;
  bool with_identity = true;  // instance ids on annotations
  bool with_pose_covariance = true;
  double sigma_rotation_rad = 0.0035;  // ~0.2 degrees, recorded as the pose covariance
  double sigma_translation_m = 0.002;
  double standoff_min_m = 0.5;  // camera-to-row distance range
  double standoff_max_m = 0.9;
  uint64_t seed = 1;

  bool IsValid(std::string* error) const;
};

struct SyntheticBunch {
  int64_t instance_id = 0;
  Eigen::Vector3d cut_point;
  Eigen::Vector3d peduncle_top;
  Eigen::Vector3d centre;
  double radius_m = 0;
};

struct SyntheticLeaf {
  int64_t instance_id = 0;
  Eigen::Vector3d centre;
  Eigen::Vector3d normal;
  double radius_m = 0;
  // Rim points tip, base, left, right (the named leaf keypoints).
  std::array<Eigen::Vector3d, 4> rim;
};

struct SyntheticSession {
  Session session;
  std::vector<SyntheticBunch> bunches;
  std::vector<SyntheticLeaf> leaves;
};

// Builds the session in memory (root left empty). Every annotated keypoint
// is the exact projection of its 3D point (rim points of a bunch: the
// centre's projection offset by the projected radius). Keypoints that fall
// outside the image get visibility 0.
SyntheticSession MakeSyntheticSession(const SyntheticSessionOptions& options);

// Writes the session (session.json, annotations.json, images, depth) into
// `dir`, which must not exist; the directory appears atomically.
void WriteSyntheticSession(const SyntheticSession& synthetic, const std::filesystem::path& dir);

}  // namespace seereach
