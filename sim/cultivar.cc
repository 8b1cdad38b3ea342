#include "sim/cultivar.h"

#include <algorithm>
#include <cstdlib>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "core/error.h"
#include "core/executable_path.h"

namespace seereach::sim {
namespace {

// Truncated-normal rejection gives up after this many draws and clamps, so a
// range far in the tail of the normal still returns (deterministically).
constexpr int kMaxRejectionDraws = 100;

// Reads fields and collects content issues with their JSON pointers.
class Reader {
 public:
  explicit Reader(std::string file) : file_(std::move(file)) {}

  void Fail(const std::string& pointer, const std::string& message) {
    issues_.push_back(Issue{file_, "", pointer, message});
  }

  double Positive(const Json& json, const std::string& pointer) {
    const double v = json.get<double>();
    if (!(v > 0.0)) Fail(pointer, fmt::format("must be positive, got {}", v));
    return v;
  }
  double NonNegative(const Json& json, const std::string& pointer) {
    const double v = json.get<double>();
    if (!(v >= 0.0)) Fail(pointer, fmt::format("must not be negative, got {}", v));
    return v;
  }

  enum class Bound { kAny, kNonNegative, kPositive };

  RealDistribution Real(const Json& json, const std::string& pointer, Bound bound) {
    RealDistribution d;
    d.min = json.at("min").get<double>();
    d.max = json.at("max").get<double>();
    if (bound == Bound::kPositive && !(d.min > 0.0)) {
      Fail(pointer + "/min", fmt::format("must be positive, got {}", d.min));
    }
    if (bound == Bound::kNonNegative && !(d.min >= 0.0)) {
      Fail(pointer + "/min", fmt::format("must not be negative, got {}", d.min));
    }
    if (d.min > d.max) Fail(pointer, fmt::format("min {} > max {}", d.min, d.max));
    if (json.contains("mean")) {
      d.mean = json.at("mean").get<double>();
      d.sd = json.at("sd").get<double>();
      if (*d.mean < d.min || *d.mean > d.max) {
        Fail(pointer + "/mean", fmt::format("mean {} outside [min {}, max {}]", *d.mean, d.min, d.max));
      }
      if (!(*d.sd >= 0.0)) Fail(pointer + "/sd", fmt::format("must not be negative, got {}", *d.sd));
    }
    return d;
  }

  IntDistribution Count(const Json& json, const std::string& pointer) {
    IntDistribution d;
    d.min = json.at("min").get<int>();
    d.max = json.at("max").get<int>();
    if (d.min < 1) Fail(pointer + "/min", fmt::format("count must be at least 1, got {}", d.min));
    if (d.min > d.max) Fail(pointer, fmt::format("min {} > max {}", d.min, d.max));
    return d;
  }

  Eigen::Vector3f Colour(const Json& json, const std::string& pointer) {
    Eigen::Vector3f c;
    for (int i = 0; i < 3; ++i) {
      const double v = json.at(i).get<double>();
      if (!(v >= 0.0 && v <= 1.0)) Fail(pointer + "/" + std::to_string(i), fmt::format("must be in [0, 1], got {}", v));
      c[i] = static_cast<float>(v);
    }
    return c;
  }

  std::filesystem::path Mesh(const Json& json, const std::string& pointer, const std::filesystem::path& base_dir) {
    const std::filesystem::path path = (base_dir / json.get<std::string>()).lexically_normal();
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
      Fail(pointer, "mesh file not found: " + path.string());
    }
    return path;
  }

  void ThrowIfAny() {
    if (!issues_.empty()) throw InputError(std::move(issues_));
  }

 private:
  std::string file_;
  std::vector<Issue> issues_;
};

bool LooksLikePath(const std::string& s) {
  return s.find('/') != std::string::npos || s.find('\\') != std::string::npos ||
         std::filesystem::path(s).extension() == ".json";
}

}  // namespace

double RealDistribution::Sample(Rng* rng) const {
  if (!mean.has_value()) return rng->Uniform(min, max);
  double v = *mean;
  for (int i = 0; i < kMaxRejectionDraws; ++i) {
    v = rng->Normal(*mean, *sd);
    if (v >= min && v <= max) return v;
  }
  return std::clamp(v, min, max);
}

int IntDistribution::Sample(Rng* rng) const {
  return min + static_cast<int>(rng->UniformInt(static_cast<uint64_t>(max - min) + 1));
}

std::filesystem::path DefaultDataDir() {
  if (const char* env = std::getenv("SEEREACH_DATA_DIR"); env != nullptr && env[0] != '\0') {
    return std::filesystem::path(env);
  }
  const std::filesystem::path exe = ExecutablePath();
  if (exe.empty()) return std::filesystem::path(SEEREACH_DEFAULT_DATA_DIR);
  const std::filesystem::path installed = (exe.parent_path() / SEEREACH_BIN_TO_DATADIR / "data").lexically_normal();
  std::error_code ec;
  if (std::filesystem::is_directory(installed, ec)) return installed;
  if (IsWithin(exe, SEEREACH_BUILD_DIR)) return std::filesystem::path(SEEREACH_DEFAULT_DATA_DIR);
  return installed;
}

Cultivar CultivarFromJson(const Json& json, const std::filesystem::path& file) {
  const std::string file_name = file.string();
  RequireJsonSchema(json, kCultivarSchema, file_name);
  Reader r(file_name);
  using B = Reader::Bound;
  Cultivar c;
  c.source_file = file;
  c.name = json.at("name").get<std::string>();
  c.description = json.at("description").get<std::string>();
  c.held_out = json.at("held_out").get<bool>();

  const Json& b = json.at("bunch");
  c.bunch.radius_m = r.Real(b.at("radius_m"), "/bunch/radius_m", B::kPositive);
  c.bunch.berry_radius_m = r.Real(b.at("berry_radius_m"), "/bunch/berry_radius_m", B::kPositive);
  c.bunch.berry_count = r.Count(b.at("berry_count"), "/bunch/berry_count");
  c.bunch.rachis_radius_m = r.Positive(b.at("rachis_radius_m"), "/bunch/rachis_radius_m");
  c.bunch.peduncle_length_m = r.Real(b.at("peduncle_length_m"), "/bunch/peduncle_length_m", B::kPositive);
  c.bunch.peduncle_radius_m = r.Positive(b.at("peduncle_radius_m"), "/bunch/peduncle_radius_m");
  c.bunch.cut_zone_radius_m = r.Positive(b.at("cut_zone_radius_m"), "/bunch/cut_zone_radius_m");
  c.bunch.berry_albedo = r.Colour(b.at("berry_albedo"), "/bunch/berry_albedo");
  c.bunch.albedo_sd = r.NonNegative(b.at("albedo_sd"), "/bunch/albedo_sd");
  // A berry must fit inside the smallest bunch sphere with room to move.
  if (c.bunch.berry_radius_m.max >= c.bunch.radius_m.min) {
    r.Fail("/bunch/berry_radius_m/max", fmt::format("berry radius max {} must be smaller than bunch radius min {}",
                                                    c.bunch.berry_radius_m.max, c.bunch.radius_m.min));
  }

  const Json& l = json.at("leaves");
  c.leaves.radius_m = r.Real(l.at("radius_m"), "/leaves/radius_m", B::kPositive);
  c.leaves.per_bunch = r.Count(l.at("per_bunch"), "/leaves/per_bunch");
  c.leaves.offset_m = r.Real(l.at("offset_m"), "/leaves/offset_m", B::kNonNegative);
  c.leaves.distance_m = r.Real(l.at("distance_m"), "/leaves/distance_m", B::kAny);
  c.leaves.tilt_sd_rad = r.NonNegative(l.at("tilt_sd_rad"), "/leaves/tilt_sd_rad");
  c.leaves.albedo = r.Colour(l.at("albedo"), "/leaves/albedo");
  c.leaves.albedo_sd = r.NonNegative(l.at("albedo_sd"), "/leaves/albedo_sd");

  const Json& cp = json.at("canopy");
  c.canopy.leaves_per_m = r.NonNegative(cp.at("leaves_per_m"), "/canopy/leaves_per_m");
  c.canopy.height_m = r.Real(cp.at("height_m"), "/canopy/height_m", B::kAny);
  c.canopy.depth_m = r.Real(cp.at("depth_m"), "/canopy/depth_m", B::kAny);

  const Json& t = json.at("trellis");
  TrellisSpec& tr = c.trellis;
  tr.row_length_m = r.Positive(t.at("row_length_m"), "/trellis/row_length_m");
  tr.post_spacing_m = r.Positive(t.at("post_spacing_m"), "/trellis/post_spacing_m");
  tr.post_height_m = r.Positive(t.at("post_height_m"), "/trellis/post_height_m");
  tr.post_radius_m = r.Positive(t.at("post_radius_m"), "/trellis/post_radius_m");
  tr.cordon_height_m = r.Positive(t.at("cordon_height_m"), "/trellis/cordon_height_m");
  tr.cordon_radius_m = r.Positive(t.at("cordon_radius_m"), "/trellis/cordon_radius_m");
  tr.shoot_spacing_m = r.Positive(t.at("shoot_spacing_m"), "/trellis/shoot_spacing_m");
  tr.shoot_length_m = r.Positive(t.at("shoot_length_m"), "/trellis/shoot_length_m");
  tr.shoot_radius_m = r.Positive(t.at("shoot_radius_m"), "/trellis/shoot_radius_m");
  if (tr.post_height_m <= tr.cordon_height_m) {
    r.Fail("/trellis/post_height_m",
           fmt::format("post height {} must exceed cordon height {}", tr.post_height_m, tr.cordon_height_m));
  }

  const std::filesystem::path base_dir = file.parent_path();
  const Json& m = json.at("meshes");
  c.meshes.berry = r.Mesh(m.at("berry"), "/meshes/berry", base_dir);
  c.meshes.leaf = r.Mesh(m.at("leaf"), "/meshes/leaf", base_dir);
  c.meshes.cane = r.Mesh(m.at("cane"), "/meshes/cane", base_dir);
  c.meshes.post = r.Mesh(m.at("post"), "/meshes/post", base_dir);
  c.meshes.ground = r.Mesh(m.at("ground"), "/meshes/ground", base_dir);

  r.ThrowIfAny();
  return c;
}

Cultivar LoadCultivarFile(const std::filesystem::path& path) { return CultivarFromJson(ReadJsonFile(path), path); }

std::vector<std::string> ListCultivars(const std::filesystem::path& data_dir) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(data_dir / "cultivars", ec)) {
    if (entry.is_regular_file() && entry.path().extension() == ".json") {
      names.push_back(entry.path().stem().string());
    }
  }
  std::sort(names.begin(), names.end());
  return names;
}

Cultivar LoadCultivar(const std::string& name_or_path, const std::filesystem::path& data_dir) {
  if (LooksLikePath(name_or_path)) return LoadCultivarFile(name_or_path);
  const std::filesystem::path path = data_dir / "cultivars" / (name_or_path + ".json");
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    const std::vector<std::string> names = ListCultivars(data_dir);
    throw InputError(
        Issue{path.string(), name_or_path, "",
              fmt::format("unknown cultivar '{}'; available: {}", name_or_path,
                          names.empty() ? std::string("(none)") : fmt::format("{}", fmt::join(names, ", ")))});
  }
  Cultivar c = LoadCultivarFile(path);
  if (c.name != name_or_path) {
    throw InputError(Issue{path.string(), "", "/name",
                           fmt::format("name '{}' does not match the file name '{}'", c.name, name_or_path)});
  }
  return c;
}

}  // namespace seereach::sim
