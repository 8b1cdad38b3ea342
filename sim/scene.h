#pragma once
// Synthetic vineyard rows: the semantic ground truth (bunches with berries,
// rachis and peduncle; leaves; canes; posts) and the RenderScene the
// renderer draws, generated from a cultivar and a seed.
//
// World frame: metres, z up, x along the trellis row (the row starts at
// x = 0), y from the row towards the side the robot stands on; the row
// plane is y = 0 and the ground z = 0.
//
// Each bunch has a nominal approach direction u: the line of sight of a
// camera on the robot side looking at the bunch, roughly -y (with yaw and
// pitch noise). Leaves placed for a bunch sit at
//     P = B - L u + ΔL e,   e a unit vector perpendicular to u,
// with ΔL and L drawn from the cultivar, so the regimes of docs/design.md §2
// (near-axis ΔL <= r_L, lateral r_L < ΔL < r_B + r_L, distant) are under
// the cultivar's control. Canopy (background) leaves are kept out of every
// bunch's approach corridor, so they never stand between the robot and a
// bunch along its nominal axis.
//
// Instance ids (RenderObject::instance_id), all below 65536 so a 16-bit
// instance mask holds them, stable for a given cultivar, options and seed:
//   bunch k (its berries and its rachis)   kBunchInstanceBase + k
//   peduncle of bunch k                    kPeduncleInstanceBase + k
//   leaf j (scene.leaves[j])               kLeafInstanceBase + j
//   cane i (scene.canes[i])                kCaneInstanceBase + i
//   post i (scene.posts[i])                kPostInstanceBase + i
//   ground                                 kGroundInstanceId
// Leaves are ordered bunch by bunch (bunch 0's leaves first), then the
// canopy leaves. A bunch is one instance in the mask; the semantic class
// still tells berry from rachis.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "sim/cultivar.h"
#include "sim/render_scene.h"

namespace seereach::sim {

inline constexpr int32_t kBunchInstanceBase = 1;
inline constexpr int32_t kPeduncleInstanceBase = 10001;
inline constexpr int32_t kLeafInstanceBase = 20001;
inline constexpr int32_t kCaneInstanceBase = 60001;
inline constexpr int32_t kPostInstanceBase = 64001;
inline constexpr int32_t kGroundInstanceId = 65001;
inline constexpr int kMaxBunches = kPeduncleInstanceBase - kBunchInstanceBase - 1;
inline constexpr int kMaxLeaves = kCaneInstanceBase - kLeafInstanceBase - 1;
inline constexpr int kMaxCanes = kPostInstanceBase - kCaneInstanceBase - 1;
inline constexpr int kMaxPosts = kGroundInstanceId - kPostInstanceBase - 1;

struct SceneOptions {
  int num_bunches = 10;
  uint64_t seed = 0;
  // Spread of the nominal approach direction around -y: yaw about z, pitch
  // (positive: the camera above the bunch, looking down).
  double approach_yaw_sd_rad = 0.15;
  double approach_pitch_sd_rad = 0.10;
  bool canopy = true;  // background leaves at the cultivar's density
  bool ground = true;

  bool IsValid(std::string* error) const;
};

struct Segment {
  Eigen::Vector3d start_world = Eigen::Vector3d::Zero();
  Eigen::Vector3d end_world = Eigen::Vector3d::Zero();
  double radius_m = 0.0;
};

struct Berry {
  Eigen::Vector3d centre_world = Eigen::Vector3d::Zero();
  double radius_m = 0.0;
};

struct Peduncle {
  Eigen::Vector3d top_world = Eigen::Vector3d::Zero();        // attachment at the cordon
  Eigen::Vector3d bottom_world = Eigen::Vector3d::Zero();     // top of the bunch, where the rachis starts
  Eigen::Vector3d cut_point_world = Eigen::Vector3d::Zero();  // midway along the peduncle
  double radius_m = 0.0;
  double cut_zone_radius_m = 0.0;
  int32_t instance_id = 0;
};

struct Bunch {
  int id = 0;  // index in VineyardScene::bunches
  int32_t instance_id = 0;
  Eigen::Vector3d centre_world = Eigen::Vector3d::Zero();  // B
  double radius_m = 0.0;                                   // r_B: every berry lies inside
  std::vector<Berry> berries;
  Segment rachis;
  Peduncle peduncle;
  Eigen::Vector3d approach_dir_world = -Eigen::Vector3d::UnitY();  // u, unit, robot towards bunch
};

struct Leaf {
  int id = 0;  // index in VineyardScene::leaves
  int32_t instance_id = 0;
  Eigen::Vector3d centre_world = Eigen::Vector3d::Zero();   // P
  Eigen::Vector3d normal_world = Eigen::Vector3d::UnitY();  // unit; the mesh's +z
  double radius_m = 0.0;                                    // r_L
  std::optional<int> bunch_id;                              // the bunch it was placed for; none for canopy leaves
  // The ΔL and L drawn for a bunch leaf (relative to that bunch's axis).
  std::optional<double> placed_offset_m;
  std::optional<double> placed_distance_m;
};

struct Cane {
  int id = 0;
  int32_t instance_id = 0;
  Segment segment;
  bool cordon = false;  // the horizontal cordon, else a vertical shoot
};

struct Post {
  int id = 0;
  int32_t instance_id = 0;
  Eigen::Vector3d base_world = Eigen::Vector3d::Zero();
  double height_m = 0.0;
  double radius_m = 0.0;
};

struct VineyardSceneSummary {
  double row_length_m = 0.0;
  bool row_extended = false;  // the cultivar's row was too short for num_bunches
  int num_bunches = 0;
  int num_berries = 0;
  int num_bunch_leaves = 0;
  int num_canopy_leaves = 0;
  int canopy_leaves_dropped = 0;  // no free spot outside the approach corridors
  // Bunch leaves by regime relative to their bunch's nominal axis.
  int leaves_near_axis = 0;  // ΔL <= r_L
  int leaves_lateral = 0;    // r_L < ΔL < r_B + r_L
  int leaves_distant = 0;    // ΔL >= r_B + r_L
  int num_render_objects = 0;
};

struct VineyardScene {
  std::string cultivar;
  uint64_t seed = 0;
  std::vector<Bunch> bunches;
  std::vector<Leaf> leaves;
  std::vector<Cane> canes;
  std::vector<Post> posts;
  RenderScene render;
  VineyardSceneSummary summary;
};

// Deterministic in (cultivar, options): each bunch and each canopy leaf
// draws from its own Rng stream. Loads the cultivar's meshes (InputError
// naming the mesh file when one is missing or corrupt); throws UsageError
// when the options are invalid or the scene exceeds the instance-id scheme.
VineyardScene GenerateVineyardRow(const Cultivar& cultivar, const SceneOptions& options);

}  // namespace seereach::sim
