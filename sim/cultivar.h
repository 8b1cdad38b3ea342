#pragma once
// Cultivar configurations: the morphology of bunches and leaves, the leaf
// placement statistics relative to each bunch, the canopy density and the
// trellis geometry of one grape variety, as the simulator generates it.
// Files live in data/cultivars/NAME.json (schemas/cultivar.schema.json,
// docs/cultivars.md).
//
// Leaf placement is given in the criterion's own terms (docs/design.md §2): for
// each leaf placed for a bunch, the lateral offset ΔL from the bunch's
// nominal approach axis and the distance L from the bunch along that axis
// towards the robot. The offset range against r_L and r_B + r_L decides how
// many leaves fall into the near-axis, lateral and distant regimes.
//
// Lengths in metres, angles in radians, colours linear RGB in [0, 1].

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/json.h"
#include "core/rng.h"

namespace seereach::sim {

inline constexpr const char* kCultivarSchema = "cultivar.schema.json";
inline constexpr int kCultivarFormatVersion = 1;

// A real-valued distribution: uniform on [min, max], or, when mean and sd
// are given, a normal truncated to [min, max] (drawn by rejection).
struct RealDistribution {
  double min = 0.0;
  double max = 0.0;
  std::optional<double> mean;
  std::optional<double> sd;

  double Sample(Rng* rng) const;
};

// A uniform integer on [min, max], both included.
struct IntDistribution {
  int min = 0;
  int max = 0;

  int Sample(Rng* rng) const;
};

struct BunchSpec {
  RealDistribution radius_m;        // r_B: radius of the sphere that holds the bunch
  RealDistribution berry_radius_m;  // per berry
  IntDistribution berry_count;
  double rachis_radius_m = 0.0;
  RealDistribution peduncle_length_m;  // from the cordon attachment to the bunch top
  double peduncle_radius_m = 0.0;
  double cut_zone_radius_m = 0.0;  // target radius of the cut zone around the cut point
  Eigen::Vector3f berry_albedo = Eigen::Vector3f::Zero();
  double albedo_sd = 0.0;  // per-bunch and per-berry colour variation
};

struct LeafSpec {
  RealDistribution radius_m;  // r_L: radius of the leaf's disk (circumscribed)
  IntDistribution per_bunch;
  RealDistribution offset_m;    // ΔL, >= 0
  RealDistribution distance_m;  // L, positive towards the robot
  double tilt_sd_rad = 0.0;     // tilt of the leaf normal away from facing the robot
  Eigen::Vector3f albedo = Eigen::Vector3f::Zero();
  double albedo_sd = 0.0;
};

// Background leaves, not placed for any bunch.
struct CanopySpec {
  double leaves_per_m = 0.0;  // per metre of row
  RealDistribution height_m;  // leaf centre height relative to the cordon
  RealDistribution depth_m;   // leaf centre y (world), the row plane is y = 0
};

struct TrellisSpec {
  double row_length_m = 0.0;
  double post_spacing_m = 0.0;
  double post_height_m = 0.0;
  double post_radius_m = 0.0;
  double cordon_height_m = 0.0;  // the horizontal cordon the bunches hang from
  double cordon_radius_m = 0.0;
  double shoot_spacing_m = 0.0;  // vertical shoots (canes) rising from the cordon
  double shoot_length_m = 0.0;
  double shoot_radius_m = 0.0;
};

// Resolved absolute paths of the unit meshes (sim/tools/mesh_shapes.h).
struct MeshFiles {
  std::filesystem::path berry, leaf, cane, post, ground;
};

struct Cultivar {
  std::string name;
  std::string description;
  bool held_out = false;  // reserved for transfer experiments: do not train on it
  std::filesystem::path source_file;
  BunchSpec bunch;
  LeafSpec leaves;
  CanopySpec canopy;
  TrellisSpec trellis;
  MeshFiles meshes;
};

// Shipped assets: $SEEREACH_DATA_DIR, else P/share/seereach/data beside P/bin/seereach,
// else (only for executables in the build tree) the source tree's data/.
std::filesystem::path DefaultDataDir();

// Parses and checks a cultivar held in memory. Mesh paths are resolved
// relative to `file`'s directory. Throws InputError (file, JSON pointer)
// for schema violations and for content errors: non-positive radii or
// lengths, min > max, a mean outside [min, max], counts below 1, berries
// that cannot fit in the bunch, colours outside [0, 1], missing mesh files.
Cultivar CultivarFromJson(const Json& json, const std::filesystem::path& file);

// Reads one cultivar file.
Cultivar LoadCultivarFile(const std::filesystem::path& path);

// `name_or_path` is a file path when it names a .json file or contains a
// directory separator, else a cultivar name looked up as
// DATA_DIR/cultivars/NAME.json. An unknown name throws InputError listing
// the available names.
Cultivar LoadCultivar(const std::string& name_or_path, const std::filesystem::path& data_dir = DefaultDataDir());

// Names of the cultivars in DATA_DIR/cultivars, sorted.
std::vector<std::string> ListCultivars(const std::filesystem::path& data_dir = DefaultDataDir());

}  // namespace seereach::sim
