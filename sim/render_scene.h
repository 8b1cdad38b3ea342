#pragma once
// What the renderer draws: triangle meshes placed in the world, each with an
// instance id, a semantic class and an albedo. Scene generation (sim/scene)
// builds it; the renderer (sim/renderer) ray-casts it. Meshes are shared
// between objects (every berry of a cultivar uses one sphere mesh), so a
// 100-bunch row stays small in memory.

#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace seereach::sim {

// Class ids as written in class masks (8-bit PNG). 0 is background/sky.
enum class SemanticClass : uint8_t {
  kBackground = 0,
  kBerry = 1,
  kRachis = 2,
  kPeduncle = 3,
  kLeaf = 4,
  kCane = 5,
  kPost = 6,
  kGround = 7,
};

struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices;   // object frame, metres
  std::vector<Eigen::Vector3i> triangles;  // indices into vertices, counter-clockwise
};

struct RenderObject {
  std::shared_ptr<const TriangleMesh> mesh;
  Eigen::Affine3d world_from_object = Eigen::Affine3d::Identity();  // may include scale
  int32_t instance_id = 0;                                          // > 0; 0 is reserved for "no object"
  SemanticClass semantic = SemanticClass::kBackground;
  Eigen::Vector3f albedo = Eigen::Vector3f(0.5f, 0.5f, 0.5f);  // linear RGB in [0, 1]
};

struct RenderScene {
  std::vector<RenderObject> objects;
  Eigen::Vector3f sky_rgb = Eigen::Vector3f(0.75f, 0.85f, 0.95f);
  Eigen::Vector3d sun_direction_world = Eigen::Vector3d(0.3, 0.4, 1.0).normalized();  // towards the sun; world z is up
};

}  // namespace seereach::sim
