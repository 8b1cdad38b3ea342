// The harvest world and one episode's state: kinematics, swaying leaves,
// collisions, the cut, observations (sim/harvest.h, docs/harvest.md).

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>

#include <fmt/format.h>
#include <Eigen/Geometry>

#include "core/error.h"
#include "core/math.h"
#include "core/rng.h"
#include "labeling/criterion.h"
#include "labeling/sample_plan.h"
#include "sim/harvest.h"
#include "sim/srgb.h"

namespace seereach::sim {
namespace {

// Rng stream tags of an episode seed.
constexpr uint64_t kSwayTag = 0x5357;
constexpr uint64_t kEstimateTag = 0x4553;
constexpr uint64_t kDepthNoiseTag = 0x444e;
constexpr uint64_t kDamageTag = 0x444d;
// The leaf outline mask: cells over the unit leaf's [-1, 1]^2.
constexpr int kMaskSize = 512;
// Shading of the drawn leaves: the renderer's default ambient share.
constexpr float kAmbient = 0.3f;

bool PointInTriangle(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b,
                     const Eigen::Vector2d& c) {
  auto cross = [](const Eigen::Vector2d& u, const Eigen::Vector2d& v) { return u.x() * v.y() - u.y() * v.x(); };
  const double d1 = cross(b - a, p - a), d2 = cross(c - b, p - b), d3 = cross(a - c, p - c);
  const bool neg = d1 < 0 || d2 < 0 || d3 < 0;
  const bool pos = d1 > 0 || d2 > 0 || d3 > 0;
  return !(neg && pos);
}

}  // namespace

Camera WristCamera(const HarvestOptions& o) {
  Camera c;
  c.id = 1;
  c.width = o.image_width;
  c.height = o.image_height;
  c.fx = c.fy = 0.5 * o.image_width / std::tan(0.5 * o.horizontal_fov_deg * kRadiansPerDegree);
  c.cx = 0.5 * (o.image_width - 1);
  c.cy = 0.5 * (o.image_height - 1);
  return c;
}

const char* HarvestOptionName(HarvestOption option) {
  switch (option) {
    case HarvestOption::kApproach: return "approach";
    case HarvestOption::kLeanIn: return "lean_in";
    case HarvestOption::kReposition: return "reposition";
    case HarvestOption::kBackOff: return "back_off";
    case HarvestOption::kReconfigureWrist: return "reconfigure_wrist";
    case HarvestOption::kPause: return "pause";
    case HarvestOption::kSkip: return "skip";
    case HarvestOption::kCut: return "cut";
  }
  return "?";
}

const char* EpisodeResultName(EpisodeResult result) {
  switch (result) {
    case EpisodeResult::kSuccess: return "success";
    case EpisodeResult::kBlindCut: return "blind_cut";
    case EpisodeResult::kOutOfReachCut: return "out_of_reach_cut";
    case EpisodeResult::kSkipped: return "skipped";
    case EpisodeResult::kTimeout: return "timeout";
  }
  return "?";
}

const std::vector<std::string>& HarvestVocabulary() {
  static const std::vector<std::string> vocabulary = {
      "<pad>", "<unk>",  "<bos>", "<eos>",  "harvest", "the",   "bunch",   "left",   "right", "of",    "post", "from",
      "first", "second", "third", "fourth", "fifth",   "sixth", "seventh", "eighth", "ninth", "tenth", "next"};
  return vocabulary;
}

std::vector<int32_t> TokenizeInstruction(const std::string& text) {
  const auto& vocabulary = HarvestVocabulary();
  auto id_of = [&](const std::string& word) {
    const auto it = std::find(vocabulary.begin(), vocabulary.end(), word);
    return static_cast<int32_t>(it == vocabulary.end() ? 1 : it - vocabulary.begin());
  };
  std::vector<int32_t> tokens = {2};
  size_t i = 0;
  while (i < text.size()) {
    while (i < text.size() && text[i] == ' ') ++i;
    size_t j = i;
    while (j < text.size() && text[j] != ' ') ++j;
    if (j > i) tokens.push_back(id_of(text.substr(i, j - i)));
    i = j;
  }
  tokens.push_back(3);
  return tokens;
}

bool HarvestOptions::IsValid(std::string* error) const {
  auto positive = [&](double v, const char* name) {
    if (v > 0.0 && std::isfinite(v)) return true;
    *error = fmt::format("{} must be positive, got {}", name, v);
    return false;
  };
  auto nonneg = [&](double v, const char* name) {
    if (v >= 0.0 && std::isfinite(v)) return true;
    *error = fmt::format("{} must not be negative, got {}", name, v);
    return false;
  };
  if (!positive(tick_hz, "tick_hz") || !positive(slow_hz, "slow_hz")) return false;
  if (slow_hz > tick_hz) {
    *error = fmt::format("slow_hz ({}) must not exceed tick_hz ({})", slow_hz, tick_hz);
    return false;
  }
  if (image_width < 8 || image_height < 8 || image_width > 1024 || image_height > 1024) {
    *error = fmt::format("image size must be in [8, 1024], got {}x{}", image_width, image_height);
    return false;
  }
  if (!(horizontal_fov_deg > 1.0 && horizontal_fov_deg < 170.0)) {
    *error = "horizontal_fov_deg must be in (1, 170)";
    return false;
  }
  if (!nonneg(depth_sigma_mm_at_1m, "depth_sigma_mm_at_1m") ||
      !nonneg(target_estimate_sigma_mm, "target_estimate_sigma_mm"))
    return false;
  if (!(depth_hole_rate >= 0.0 && depth_hole_rate <= 1.0)) {
    *error = "depth_hole_rate must be in [0, 1]";
    return false;
  }
  if (!positive(reach_limit_m, "reach_limit_m") || !positive(dexterity_cone_deg, "dexterity_cone_deg") ||
      !positive(base_min_standoff_m, "base_min_standoff_m") || !positive(closest_reach_m, "closest_reach_m") ||
      !positive(cut_reach_m, "cut_reach_m") || !nonneg(obstacle_clearance_m, "obstacle_clearance_m"))
    return false;
  if (cut_reach_m < closest_reach_m) {
    *error = "cut_reach_m must not be below closest_reach_m";
    return false;
  }
  if (!(visible_fraction_min > 0.0 && visible_fraction_min <= 1.0)) {
    *error = "visible_fraction_min must be in (0, 1]";
    return false;
  }
  if (!positive(approach_speed_mps, "approach_speed_mps") || !positive(lean_speed_mps, "lean_speed_mps") ||
      !positive(lateral_speed_mps, "lateral_speed_mps") || !positive(backoff_speed_mps, "backoff_speed_mps") ||
      !positive(yaw_rate_max_radps, "yaw_rate_max_radps") || !positive(wrist_rate_max_radps, "wrist_rate_max_radps"))
    return false;
  for (int i = 0; i < kNumHarvestOptions; ++i) {
    if (!nonneg(restoration_s[i], "restoration_s")) return false;
  }
  if (!nonneg(sway_amplitude_fraction, "sway_amplitude_fraction") || !nonneg(sway_tilt_rad, "sway_tilt_rad") ||
      !positive(sway_period_min_s, "sway_period_min_s") || !positive(sway_period_max_s, "sway_period_max_s"))
    return false;
  if (sway_period_max_s < sway_period_min_s) {
    *error = "sway_period_max_s must not be below sway_period_min_s";
    return false;
  }
  if (!(blind_damage_probability_base >= 0.0 && blind_damage_probability_base <= 1.0) ||
      !(blind_damage_loss_max >= 0.0 && blind_damage_loss_max <= 1.0)) {
    *error = "blind_damage_probability_base and blind_damage_loss_max must be in [0, 1]";
    return false;
  }
  if (!positive(max_episode_s, "max_episode_s") || !positive(expert_budget_s, "expert_budget_s")) return false;
  if (!(expert_cut_margin_m >= 0.0 && expert_cut_margin_m <= cut_reach_m - closest_reach_m)) {
    *error = "expert_cut_margin_m must be in [0, cut_reach_m - closest_reach_m]";
    return false;
  }
  if ((slow_latency_ms && !nonneg(*slow_latency_ms, "slow_latency_ms")) ||
      (fast_latency_ms && !nonneg(*fast_latency_ms, "fast_latency_ms")))
    return false;
  if (!positive(start_distance_min_m, "start_distance_min_m") || start_distance_max_m < start_distance_min_m) {
    *error = "start distances must satisfy 0 < start_distance_min_m <= start_distance_max_m";
    return false;
  }
  if (start_distance_min_m < closest_reach_m) {
    *error = "start_distance_min_m must not be below closest_reach_m";
    return false;
  }
  if (!nonneg(start_lateral_max_m, "start_lateral_max_m") || !nonneg(start_height_max_m, "start_height_max_m") ||
      !nonneg(start_extension_min_m, "start_extension_min_m") || start_extension_max_m < start_extension_min_m ||
      start_extension_max_m > reach_limit_m) {
    *error = "start extensions must satisfy 0 <= start_extension_min_m <= start_extension_max_m <= reach_limit_m";
    return false;
  }
  if (bunches_per_scene < 1 || bunches_per_scene > 50 || episodes_per_bunch < 1) {
    *error = "bunches_per_scene must be in [1, 50] and episodes_per_bunch >= 1";
    return false;
  }
  if (!(start_band_fraction >= 0.0 && start_band_fraction <= 1.0)) {
    *error = "start_band_fraction must be in [0, 1]";
    return false;
  }
  if (!(band_eps > 0.0 && band_eps < 1.0)) {
    *error = "band_eps must be in (0, 1)";
    return false;
  }
  return true;
}

Json HarvestOptions::ToJson() const {
  Json restoration = Json::object();
  for (int i = 0; i < kNumHarvestOptions; ++i) {
    restoration[HarvestOptionName(static_cast<HarvestOption>(i))] = restoration_s[i];
  }
  return Json{{"tick_hz", tick_hz},
              {"slow_hz", slow_hz},
              {"image_width", image_width},
              {"image_height", image_height},
              {"horizontal_fov_deg", horizontal_fov_deg},
              {"depth_sigma_mm_at_1m", depth_sigma_mm_at_1m},
              {"depth_hole_rate", depth_hole_rate},
              {"target_estimate_sigma_mm", target_estimate_sigma_mm},
              {"reach_limit_m", reach_limit_m},
              {"dexterity_cone_deg", dexterity_cone_deg},
              {"base_min_standoff_m", base_min_standoff_m},
              {"closest_reach_m", closest_reach_m},
              {"cut_reach_m", cut_reach_m},
              {"obstacle_clearance_m", obstacle_clearance_m},
              {"visible_fraction_min", visible_fraction_min},
              {"approach_speed_mps", approach_speed_mps},
              {"lean_speed_mps", lean_speed_mps},
              {"lateral_speed_mps", lateral_speed_mps},
              {"backoff_speed_mps", backoff_speed_mps},
              {"yaw_rate_max_radps", yaw_rate_max_radps},
              {"wrist_rate_max_radps", wrist_rate_max_radps},
              {"restoration_s", restoration},
              {"sway_amplitude_fraction", sway_amplitude_fraction},
              {"sway_tilt_rad", sway_tilt_rad},
              {"sway_period_min_s", sway_period_min_s},
              {"sway_period_max_s", sway_period_max_s},
              {"blind_damage_probability_base", blind_damage_probability_base},
              {"blind_damage_loss_max", blind_damage_loss_max},
              {"max_episode_s", max_episode_s},
              {"charge_latency", charge_latency},
              {"slow_latency_ms", slow_latency_ms ? Json(*slow_latency_ms) : Json(nullptr)},
              {"fast_latency_ms", fast_latency_ms ? Json(*fast_latency_ms) : Json(nullptr)},
              {"start_distance_min_m", start_distance_min_m},
              {"start_distance_max_m", start_distance_max_m},
              {"start_lateral_max_m", start_lateral_max_m},
              {"start_height_max_m", start_height_max_m},
              {"start_extension_min_m", start_extension_min_m},
              {"start_extension_max_m", start_extension_max_m},
              {"start_band_fraction", start_band_fraction},
              {"bunches_per_scene", bunches_per_scene},
              {"episodes_per_bunch", episodes_per_bunch},
              {"band_eps", band_eps},
              {"expert_budget_s", expert_budget_s},
              {"expert_cut_margin_m", expert_cut_margin_m}};
}

// ---- World ---------------------------------------------------------------

HarvestWorld::HarvestWorld(const Cultivar& cultivar, const SceneOptions& scene_options)
    : scene_(GenerateVineyardRow(cultivar, scene_options)) {
  std::set<int32_t> swaying;
  for (const Leaf& leaf : scene_.leaves) {
    if (leaf.bunch_id) swaying.insert(leaf.instance_id);
  }
  RenderScene fixed;
  fixed.sky_rgb = scene_.render.sky_rgb;
  fixed.sun_direction_world = scene_.render.sun_direction_world;
  const TriangleMesh* leaf_mesh = nullptr;
  for (const RenderObject& obj : scene_.render.objects) {
    if (!swaying.count(obj.instance_id)) {
      fixed.objects.push_back(obj);
      continue;
    }
    leaf_mesh = obj.mesh.get();
    const Eigen::Matrix3d linear = obj.world_from_object.linear();
    SwayLeafBase s;
    s.instance_id = obj.instance_id;
    s.leaf_id = obj.instance_id - kLeafInstanceBase;
    s.centre_world = obj.world_from_object.translation();
    s.scale_m = linear.col(0).norm();
    s.axes = linear / s.scale_m;
    s.albedo = obj.albedo;
    sway_leaves_.push_back(s);
  }
  RendererOptions ro;
  ro.num_build_threads = 1;
  static_renderer_ = std::make_unique<Renderer>(fixed, ro);

  // The unit leaf's outline, rasterised once: a point of the leaf plane is
  // on the leaf when its cell is covered by a triangle of the mesh.
  mask_size_ = kMaskSize;
  mask_.assign(static_cast<size_t>(kMaskSize) * kMaskSize, 0);
  if (leaf_mesh) {
    for (const Eigen::Vector3i& tri : leaf_mesh->triangles) {
      const Eigen::Vector2d a = leaf_mesh->vertices[tri[0]].head<2>().cast<double>();
      const Eigen::Vector2d b = leaf_mesh->vertices[tri[1]].head<2>().cast<double>();
      const Eigen::Vector2d c = leaf_mesh->vertices[tri[2]].head<2>().cast<double>();
      auto cell = [](double v) { return std::clamp(static_cast<int>((v + 1.0) * 0.5 * kMaskSize), 0, kMaskSize - 1); };
      const int x0 = cell(std::min({a.x(), b.x(), c.x()})), x1 = cell(std::max({a.x(), b.x(), c.x()}));
      const int y0 = cell(std::min({a.y(), b.y(), c.y()})), y1 = cell(std::max({a.y(), b.y(), c.y()}));
      for (int y = y0; y <= y1; ++y) {
        for (int x = x0; x <= x1; ++x) {
          const Eigen::Vector2d p((x + 0.5) * 2.0 / kMaskSize - 1.0, (y + 0.5) * 2.0 / kMaskSize - 1.0);
          if (PointInTriangle(p, a, b, c)) mask_[static_cast<size_t>(y) * kMaskSize + x] = 1;
        }
      }
    }
  }
}

HarvestWorld::~HarvestWorld() = default;

bool HarvestWorld::InsideLeafOutline(double x, double y) const {
  if (!(x > -1.0 && x < 1.0 && y > -1.0 && y < 1.0)) return false;
  const int cx = static_cast<int>((x + 1.0) * 0.5 * mask_size_);
  const int cy = static_cast<int>((y + 1.0) * 0.5 * mask_size_);
  return mask_[static_cast<size_t>(std::min(cy, mask_size_ - 1)) * mask_size_ + std::min(cx, mask_size_ - 1)] != 0;
}

// ---- Occlusion: static renderer plus the leaves frozen at one instant ------

struct FrozenLeaf {
  Eigen::Vector3d centre, ex, ey, normal;
  double scale = 0.0;
  int32_t instance_id = 0;
  Eigen::Vector3f albedo;
};

class HarvestOccluder : public SegmentOccluder {
 public:
  HarvestOccluder(const HarvestEpisodeSim& sim, double t_s) : world_(*sim.world_), fixed_(world_.static_renderer()) {
    const HarvestOptions& o = *sim.options_;
    const auto& base = world_.sway_leaves();
    leaves_.reserve(base.size());
    for (size_t k = 0; k < base.size(); ++k) {
      const auto& b = base[k];
      const auto& p = sim.sway_[k];
      const double amp = o.sway_amplitude_fraction * b.scale_m;
      const double tilt = o.sway_tilt_rad * std::sin(p.w[2] * t_s + p.phase[2]);
      const Eigen::Matrix3d rot = Eigen::AngleAxisd(tilt, b.axes.col(0)).toRotationMatrix() * b.axes;
      FrozenLeaf f;
      f.centre = b.centre_world + amp * std::sin(p.w[0] * t_s + p.phase[0]) * b.axes.col(0) +
                 amp * std::sin(p.w[1] * t_s + p.phase[1]) * b.axes.col(1);
      f.ex = rot.col(0);
      f.ey = rot.col(1);
      f.normal = rot.col(2);
      f.scale = b.scale_m;
      f.instance_id = b.instance_id;
      f.albedo = b.albedo;
      leaves_.push_back(f);
    }
  }

  // Distance along the ray (unit or z-scaled direction) to leaf k, or +inf.
  double Hit(size_t k, const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double t_max) const {
    const FrozenLeaf& f = leaves_[k];
    const double denom = dir.dot(f.normal);
    if (std::abs(denom) < 1e-12) return std::numeric_limits<double>::infinity();
    const double t = (f.centre - origin).dot(f.normal) / denom;
    if (!(t > 0.0 && t <= t_max)) return std::numeric_limits<double>::infinity();
    const Eigen::Vector3d q = origin + t * dir - f.centre;
    const double x = q.dot(f.ex) / f.scale, y = q.dot(f.ey) / f.scale;
    if (x * x + y * y > 1.0 || !world_.InsideLeafOutline(x, y)) return std::numeric_limits<double>::infinity();
    return t;
  }

  void Occluded(const Eigen::Vector3d& from_world, std::span<const Eigen::Vector3d> to_world,
                std::span<const int32_t> excluded, double clearance_m, std::vector<uint8_t>* blocked) const override {
    fixed_.Occluded(from_world, to_world, excluded, clearance_m, blocked);
    std::vector<size_t> active;
    for (size_t k = 0; k < leaves_.size(); ++k) {
      if (std::find(excluded.begin(), excluded.end(), leaves_[k].instance_id) == excluded.end()) active.push_back(k);
    }
    for (size_t i = 0; i < to_world.size(); ++i) {
      if ((*blocked)[i]) continue;
      const Eigen::Vector3d seg = to_world[i] - from_world;
      const double len = seg.norm() - clearance_m;
      if (len <= 0.0) continue;
      const Eigen::Vector3d dir = seg.normalized();
      for (size_t k : active) {
        if (std::isfinite(Hit(k, from_world, dir, len))) {
          (*blocked)[i] = 1;
          break;
        }
      }
    }
  }

  const std::vector<FrozenLeaf>& leaves() const { return leaves_; }

 private:
  const HarvestWorld& world_;
  RendererOccluder fixed_;
  std::vector<FrozenLeaf> leaves_;
};

// ---- Episode ---------------------------------------------------------------

HarvestEpisodeSim::HarvestEpisodeSim(const HarvestWorld& world, const EpisodeSpec& spec, const HarvestOptions& options)
    : world_(&world), spec_(&spec), options_(&options) {
  const VineyardScene& scene = world.scene();
  if (spec.target_bunch < 0 || spec.target_bunch >= static_cast<int>(scene.bunches.size())) {
    throw InputError(Issue{"", fmt::format("episode {}", spec.episode_id), "target_bunch",
                           fmt::format("no bunch {} in the scene", spec.target_bunch)});
  }
  const Bunch& bunch = scene.bunches[spec.target_bunch];
  target_ = bunch.peduncle.cut_point_world;
  target_ids_ = {bunch.instance_id, bunch.peduncle.instance_id};
  Rng estimate_rng(MixSeed(spec.seed, kEstimateTag));
  const double s = options.target_estimate_sigma_mm * 1e-3;
  // One draw per statement, in the order GCC gives the expression they
  // replace (core/rng.h).
  Eigen::Vector3d estimate_error;
  for (int i = 2; i >= 0; --i) estimate_error[i] = estimate_rng.Normal(0, s);
  target_estimate_ = target_ + estimate_error;
  for (const auto& leaf : world.sway_leaves()) {
    Rng rng(MixSeed(spec.seed, kSwayTag), static_cast<uint64_t>(leaf.leaf_id));
    SwayParams p;
    for (int i = 0; i < 3; ++i) {
      p.w[i] = 2.0 * M_PI / rng.Uniform(options.sway_period_min_s, options.sway_period_max_s);
      p.phase[i] = rng.Uniform(0.0, 2.0 * M_PI);
    }
    sway_.push_back(p);
  }

  // The start: the camera at the given centre, on the line from the
  // estimated target through the arm root, wrist yaw 0.
  const std::string item = fmt::format("episode {}", spec.episode_id);
  auto impossible = [&](const std::string& field, const std::string& why) {
    throw InputError(Issue{"", item, field, "impossible start: " + why});
  };
  const Eigen::Vector3d c0 = spec.start.camera_centre_world;
  const Eigen::Vector3d n0 = c0 - target_estimate_;
  const double rho0 = n0.norm();
  if (!c0.allFinite()) impossible("start/camera_centre_m", "not finite");
  if (rho0 < options.closest_reach_m - 1e-9) {
    impossible("start/camera_centre_m",
               fmt::format("camera {:.3f} m from the target, closer than the closest reach {} m", rho0,
                           options.closest_reach_m));
  }
  const Eigen::Vector2d h0(n0.x(), n0.y());
  if (h0.norm() < 1e-6 * rho0) impossible("start/camera_centre_m", "camera straight above or below the target");
  const double pitch = std::asin(std::clamp(n0.z() / rho0, -1.0, 1.0));
  if (std::abs(pitch) > options.dexterity_cone_deg * kRadiansPerDegree + 1e-9) {
    impossible("start/camera_centre_m",
               fmt::format("line of sight {:.1f} deg from level, outside the {} deg dexterity cone",
                           pitch / kRadiansPerDegree, options.dexterity_cone_deg));
  }
  const double e = spec.start.extension_m;
  if (!(e >= 0.0 && e <= options.reach_limit_m)) {
    impossible("start/extension_m", fmt::format("arm extension {} m outside [0, {}]", e, options.reach_limit_m));
  }
  const Eigen::Vector2d h = h0.normalized();
  const Eigen::Vector2d root = target_estimate_.head<2>() + (rho0 + e) * h;
  if (root.y() < options.base_min_standoff_m - 1e-9) {
    impossible("start/camera_centre_m", fmt::format("the base would stand {:.3f} m from the row plane, inside the row "
                                                    "(it keeps {} m)",
                                                    root.y(), options.base_min_standoff_m));
  }
  const double row = world.row_length_m();
  if (root.x() < 0.0 || root.x() > row || c0.x() < 0.0 || c0.x() > row) {
    impossible("start/camera_centre_m", fmt::format("beyond the row (x in [0, {:.2f}] m)", row));
  }
  if (c0.y() <= 0.0) impossible("start/camera_centre_m", "camera behind the row plane");
  for (const Post& post : scene.posts) {
    const double r = std::hypot(c0.x() - post.base_world.x(), c0.y() - post.base_world.y());
    if (r < post.radius_m + options.obstacle_clearance_m && c0.z() <= post.height_m) {
      impossible("start/camera_centre_m", fmt::format("camera inside post {}", post.id));
    }
  }
  state_.base_x_m = root.x();
  state_.base_y_m = root.y();
  state_.heading_rad = std::atan2(-h.y(), -h.x()) + spec.start.heading_offset_rad;
  state_.extension_m = e;
  state_.wrist_yaw_rad = 0.0;
  state_.wrist_pitch_rad = pitch;
}

Eigen::Vector3d HarvestEpisodeSim::CameraCentreOf(const RobotState& s) const {
  const Eigen::Vector2d rel(s.base_x_m - target_estimate_.x(), s.base_y_m - target_estimate_.y());
  const double d = rel.norm();
  const Eigen::Vector2d h = d > 1e-12 ? Eigen::Vector2d(rel / d) : Eigen::Vector2d(0.0, 1.0);
  const double cy = std::cos(s.wrist_yaw_rad), sy = std::sin(s.wrist_yaw_rad);
  const Eigen::Vector2d hr(cy * h.x() - sy * h.y(), sy * h.x() + cy * h.y());
  const double cp = std::cos(s.wrist_pitch_rad), sp = std::sin(s.wrist_pitch_rad);
  const Eigen::Vector3d dir(cp * hr.x(), cp * hr.y(), sp);
  return target_estimate_ + (d - s.extension_m) * dir;
}

Pose HarvestEpisodeSim::CameraPose() const { return LookAtPose(CameraCentre(), target_estimate_); }

Proprioception HarvestEpisodeSim::Proprio() const {
  Proprioception p;
  p.time_s = t_;
  p.base_x_m = state_.base_x_m;
  p.base_y_m = state_.base_y_m;
  p.base_heading_rad = state_.heading_rad;
  p.arm_extension_m = state_.extension_m;
  p.wrist_yaw_rad = state_.wrist_yaw_rad;
  p.wrist_pitch_rad = state_.wrist_pitch_rad;
  p.target_estimate_m = {target_estimate_.x(), target_estimate_.y(), target_estimate_.z()};
  p.camera_to_target_estimate_m = (CameraCentre() - target_estimate_).norm();
  p.current_option = static_cast<int>(mode_);
  p.option_elapsed_s = mode_elapsed_s_;
  p.restoring = restore_left_s_ > 1e-12;
  return p;
}

double HarvestEpisodeSim::VisibleFraction() const {
  const HarvestOccluder occluder(*this, t_);
  const double radius = world_->scene().bunches[spec_->target_bunch].peduncle.cut_zone_radius_m;
  return DiskVisibleFraction(occluder, CameraCentre(), target_, radius, target_ids_, DiskSampling{}, 1e-4);
}

ApproachSignResult HarvestEpisodeSim::PhysicalSign() const {
  const HarvestOccluder occluder(*this, t_);
  ApproachSignOptions so;
  so.visible_fraction_min = options_->visible_fraction_min;
  so.closest_reach_m = options_->closest_reach_m;
  so.obstacle_clearance_m = options_->obstacle_clearance_m;
  const double radius = world_->scene().bunches[spec_->target_bunch].peduncle.cut_zone_radius_m;
  return PhysicalApproachSign(occluder, CameraCentre(), target_, radius, target_ids_, so);
}

StartClass HarvestEpisodeSim::Classify() const {
  StartClass c;
  c.sign = PhysicalSign();
  c.s_phys = c.sign.sign;
  c.visible_fraction = c.sign.visible_fraction_now;
  const Eigen::Vector3d cam = CameraCentre();
  c.d_m = (target_ - cam).norm();
  c.d_star_m = LateralOnsetDistance(*world_, spec_->target_bunch, (cam - target_).normalized());
  if (c.d_star_m) c.in_band = std::abs(c.d_m - *c.d_star_m) <= options_->band_eps * *c.d_star_m;
  return c;
}

std::optional<double> LateralOnsetDistance(const HarvestWorld& world, int bunch, const Eigen::Vector3d& direction) {
  const Bunch& b = world.scene().bunches.at(bunch);
  const Eigen::Vector3d target = b.peduncle.cut_point_world;
  // L and ΔL do not depend on the distance along the axis; a far camera
  // makes every leaf in front of the target a candidate.
  const Eigen::Vector3d far = target + 100.0 * direction.normalized();
  double d_star = std::numeric_limits<double>::infinity();
  for (const Leaf& leaf : world.scene().leaves) {
    const SignResult s =
        EvaluateLeaf(ComputeLeafGeometry(far, target, leaf.centre_world), b.peduncle.cut_zone_radius_m, leaf.radius_m);
    if (s.regime == LeafRegime::kLateral && s.has_d_star) d_star = std::min(d_star, s.d_star_m);
  }
  if (!std::isfinite(d_star)) return std::nullopt;
  return d_star;
}

std::string HarvestEpisodeSim::Instruction() const {
  const VineyardScene& scene = world_->scene();
  const Bunch& target = scene.bunches[spec_->target_bunch];
  // Seen from the robot (facing -y), its left is +x.
  const Post* nearest = nullptr;
  for (const Post& post : scene.posts) {
    if (!nearest || std::abs(post.base_world.x() - target.centre_world.x()) <
                        std::abs(nearest->base_world.x() - target.centre_world.x())) {
      nearest = &post;
    }
  }
  if (nearest && std::abs(nearest->base_world.x() - target.centre_world.x()) <= 1.0) {
    const bool left = target.centre_world.x() > nearest->base_world.x();
    bool closest_on_side = true;
    for (const Bunch& b : scene.bunches) {
      const bool same_side = (b.centre_world.x() > nearest->base_world.x()) == left;
      if (b.id != target.id && same_side &&
          std::abs(b.centre_world.x() - nearest->base_world.x()) <
              std::abs(target.centre_world.x() - nearest->base_world.x())) {
        closest_on_side = false;
      }
    }
    if (closest_on_side) return std::string("harvest the bunch ") + (left ? "left" : "right") + " of the post";
  }
  static const char* kOrdinals[] = {"first", "second",  "third",  "fourth", "fifth",
                                    "sixth", "seventh", "eighth", "ninth",  "tenth"};
  int rank = 0;  // counted from the robot's left (+x end)
  for (const Bunch& b : scene.bunches) rank += b.centre_world.x() > target.centre_world.x();
  return std::string("harvest the ") + (rank < 10 ? kOrdinals[rank] : "next") + " bunch from the left";
}

Observation HarvestEpisodeSim::Observe(int index) const {
  const HarvestOptions& o = *options_;
  const Camera camera = WristCamera(o);
  const Pose pose = CameraPose();
  RenderOptions ro;
  ro.num_threads = 1;
  ro.ambient = kAmbient;
  RenderOutput r = world_->static_renderer().Render(camera, pose, ro);
  const HarvestOccluder occluder(*this, t_);
  const Eigen::Matrix3d rot = pose.rotation.toRotationMatrix();
  const Eigen::Vector3d origin = pose.translation;
  const Eigen::Vector3d sun = world_->scene().render.sun_direction_world.normalized();
  const SrgbEncoder& srgb = Srgb();
  // Only leaves whose bounding sphere meets the view cone can be drawn.
  const Eigen::Vector3d axis = rot.col(2);
  const double half_diagonal = std::atan(std::hypot(camera.width, camera.height) * 0.5 / camera.fx);
  std::vector<size_t> in_view;
  for (size_t k = 0; k < occluder.leaves().size(); ++k) {
    const FrozenLeaf& f = occluder.leaves()[k];
    const Eigen::Vector3d rel = f.centre - origin;
    const double dist = rel.norm();
    if (dist <= f.scale) {
      in_view.push_back(k);
      continue;
    }
    const double angle = std::acos(std::clamp(rel.dot(axis) / dist, -1.0, 1.0));
    if (angle <= half_diagonal + std::asin(f.scale / dist)) in_view.push_back(k);
  }
  const size_t num_leaves = occluder.leaves().size();
  Observation obs;
  obs.width = camera.width;
  obs.height = camera.height;
  obs.time_s = t_;
  obs.rgb.resize(static_cast<size_t>(camera.width) * camera.height * 3);
  obs.depth_mm.resize(static_cast<size_t>(camera.width) * camera.height);
  Rng noise(MixSeed(spec_->seed, kDepthNoiseTag), static_cast<uint64_t>(index));
  for (int y = 0; y < camera.height; ++y) {
    const uint8_t* bgr = r.bgr.ptr<uint8_t>(y);
    const uint16_t* depth = r.depth_mm.ptr<uint16_t>(y);
    for (int x = 0; x < camera.width; ++x) {
      const size_t i = static_cast<size_t>(y) * camera.width + x;
      // z = 1 in the camera frame, so the ray parameter is the z-depth.
      const Eigen::Vector3d dir = rot * Eigen::Vector3d((x - camera.cx) / camera.fx, (y - camera.cy) / camera.fy, 1.0);
      const double t_static = depth[x] > 0 ? depth[x] * 1e-3 : std::numeric_limits<double>::infinity();
      double best = t_static;
      size_t best_leaf = num_leaves;
      for (size_t k : in_view) {
        const double t = occluder.Hit(k, origin, dir, best);
        if (t < best) {
          best = t;
          best_leaf = k;
        }
      }
      uint8_t* out = &obs.rgb[3 * i];
      uint16_t depth_mm = depth[x];
      if (best_leaf < num_leaves) {
        const FrozenLeaf& f = occluder.leaves()[best_leaf];
        Eigen::Vector3d n = f.normal;
        if (n.dot(dir) > 0.0) n = -n;  // two-sided, as the renderer shades leaves
        const float shade = kAmbient + (1.0f - kAmbient) * static_cast<float>(std::max(0.0, n.dot(sun)));
        out[0] = srgb(f.albedo.x() * shade);
        out[1] = srgb(f.albedo.y() * shade);
        out[2] = srgb(f.albedo.z() * shade);
        const double mm = best * 1000.0 + 0.5;
        depth_mm = mm < 65536.0 ? static_cast<uint16_t>(mm) : 0;
      } else {
        out[0] = bgr[3 * x + 2];
        out[1] = bgr[3 * x + 1];
        out[2] = bgr[3 * x + 0];
      }
      // The capture's depth model: holes, then noise growing with z^2.
      if (depth_mm > 0) {
        if (o.depth_hole_rate > 0 && noise.Bernoulli(o.depth_hole_rate)) {
          depth_mm = 0;
        } else if (o.depth_sigma_mm_at_1m > 0) {
          const double z = depth_mm * 1e-3;
          const double noisy = depth_mm + noise.Normal(0.0, o.depth_sigma_mm_at_1m * z * z);
          depth_mm = static_cast<uint16_t>(std::clamp(std::lround(noisy), 1L, 65535L));
        }
      }
      obs.depth_mm[i] = depth_mm;
    }
  }
  obs.proprio = Proprio();
  obs.instruction_tokens = TokenizeInstruction(Instruction());
  return obs;
}

void HarvestEpisodeSim::Finish(EpisodeResult result, double end_time_s) {
  ended_ = true;
  outcome_.result = result;
  outcome_.success = result == EpisodeResult::kSuccess;
  outcome_.cycle_time_s = end_time_s;
}

void HarvestEpisodeSim::DoCut() {
  const HarvestOptions& o = *options_;
  const double distance = (CameraCentre() - target_).norm();
  const double visible = VisibleFraction();
  outcome_.cut_visible_fraction = visible;
  outcome_.cut_distance_m = distance;
  const double end = t_ + o.restoration_s[static_cast<int>(HarvestOption::kCut)];
  if (distance > o.cut_reach_m) {
    Finish(EpisodeResult::kOutOfReachCut, end);
    return;
  }
  if (visible >= o.visible_fraction_min) {
    Finish(EpisodeResult::kSuccess, end);
    return;
  }
  // Blind cut: the shears close on what the camera did not see.
  const double hidden = 1.0 - visible;
  Rng rng(MixSeed(spec_->seed, kDamageTag));
  const double u_damage = rng.Uniform();
  const double u_loss = rng.Uniform();
  const bool damaged = u_damage < o.blind_damage_probability_base + (1.0 - o.blind_damage_probability_base) * hidden;
  if (damaged) {
    const int berries = static_cast<int>(world_->scene().bunches[spec_->target_bunch].berries.size());
    const double loss = o.blind_damage_loss_max * (0.25 + 0.75 * u_loss) * (0.5 + 0.5 * hidden);
    outcome_.berries_lost = std::max(1, static_cast<int>(std::ceil(loss * berries)));
    outcome_.berry_loss_fraction = static_cast<double>(outcome_.berries_lost) / std::max(1, berries);
    outcome_.undamaged = false;
  }
  Finish(EpisodeResult::kBlindCut, end);
}

HarvestOption ChosenOption(const Action& action) {
  int best = static_cast<int>(HarvestOption::kPause);
  double best_p = -std::numeric_limits<double>::infinity();
  for (int i = 0; i < kNumHarvestOptions; ++i) {
    const double p = action.option_probabilities[i];
    if (p > best_p) {  // NaN never wins
      best_p = p;
      best = i;
    }
  }
  return static_cast<HarvestOption>(best);
}

bool HarvestEpisodeSim::Step(const Action& action, TickRecord* record) {
  if (ended_) return false;
  const HarvestOptions& o = *options_;
  const double dt = o.tick_s();
  const HarvestOption option = ChosenOption(action);
  const int best = static_cast<int>(option);
  if (option != mode_ || outcome_.num_ticks == 0) {
    if (option != mode_) {
      mode_ = option;
      mode_elapsed_s_ = 0.0;
      restore_left_s_ = o.restoration_s[best];
    }
    ++outcome_.num_options;
  }
  ++outcome_.num_ticks;
  if (record) {
    record->t_s = t_;
    record->option = option;
    record->action = action;
    record->restoring = restore_left_s_ > 1e-12;
    record->contact = false;
  }
  auto finish_record = [&] {
    if (record) {
      record->state = state_;
      record->camera_world = CameraCentre();
    }
  };
  if (option == HarvestOption::kCut) {
    DoCut();
    finish_record();
    return true;
  }
  if (option == HarvestOption::kSkip) {
    Finish(EpisodeResult::kSkipped, t_);
    finish_record();
    return true;
  }

  const double move_dt = std::max(0.0, dt - restore_left_s_);
  restore_left_s_ = std::max(0.0, restore_left_s_ - dt);
  if (move_dt > 0.0 && option != HarvestOption::kPause) {
    RobotState next = state_;
    const Eigen::Vector2d rel(state_.base_x_m - target_estimate_.x(), state_.base_y_m - target_estimate_.y());
    const double d = rel.norm();
    const Eigen::Vector2d h = rel / std::max(d, 1e-12);
    auto set_root_distance = [&](double d_new) {
      next.base_x_m = target_estimate_.x() + d_new * h.x();
      next.base_y_m = target_estimate_.y() + d_new * h.y();
    };
    // The base keeps its standoff from the row plane.
    const double d_min_base = h.y() > 1e-9 ? (o.base_min_standoff_m - target_estimate_.y()) / h.y() : d;
    const auto& b = action.base_command;
    const auto& a = action.arm_command;
    switch (option) {
      case HarvestOption::kApproach: {
        const double v = std::clamp(std::isfinite(b[0]) ? b[0] : 0.0, 0.0, o.approach_speed_mps);
        double d_new = d - v * move_dt;
        d_new = std::max({d_new, std::min(d, d_min_base), state_.extension_m + o.closest_reach_m});
        set_root_distance(std::min(d_new, d));
        next.heading_rad = std::atan2(-h.y(), -h.x());
        break;
      }
      case HarvestOption::kLeanIn: {
        const double v = std::clamp(std::isfinite(a[0]) ? a[0] : 0.0, 0.0, o.lean_speed_mps);
        next.extension_m = std::max(
            state_.extension_m, std::min({state_.extension_m + v * move_dt, o.reach_limit_m, d - o.closest_reach_m}));
        break;
      }
      case HarvestOption::kReposition: {
        const double v = std::clamp(std::isfinite(b[1]) ? b[1] : 0.0, -o.lateral_speed_mps, o.lateral_speed_mps);
        const double w = std::clamp(std::isfinite(b[2]) ? b[2] : 0.0, -o.yaw_rate_max_radps, o.yaw_rate_max_radps);
        next.base_x_m = std::clamp(state_.base_x_m + v * move_dt, 0.0, world_->row_length_m());
        next.heading_rad = state_.heading_rad + w * move_dt;
        const double d_new = std::hypot(next.base_x_m - target_estimate_.x(), next.base_y_m - target_estimate_.y());
        next.extension_m = std::clamp(std::min(state_.extension_m, d_new - o.closest_reach_m), 0.0, o.reach_limit_m);
        break;
      }
      case HarvestOption::kBackOff: {
        const double v = std::clamp(std::isfinite(b[0]) ? -b[0] : 0.0, 0.0, o.backoff_speed_mps);
        const double r = std::clamp(std::isfinite(a[0]) ? -a[0] : 0.0, 0.0, o.lean_speed_mps);
        set_root_distance(d + v * move_dt);
        next.extension_m = std::max(0.0, state_.extension_m - r * move_dt);
        break;
      }
      case HarvestOption::kReconfigureWrist: {
        const double wy = std::clamp(std::isfinite(a[1]) ? a[1] : 0.0, -o.wrist_rate_max_radps, o.wrist_rate_max_radps);
        const double wp = std::clamp(std::isfinite(a[2]) ? a[2] : 0.0, -o.wrist_rate_max_radps, o.wrist_rate_max_radps);
        double yaw = state_.wrist_yaw_rad + wy * move_dt, pitch = state_.wrist_pitch_rad + wp * move_dt;
        const double cone = o.dexterity_cone_deg * kRadiansPerDegree;
        const double norm = std::hypot(yaw, pitch);
        if (norm > cone) {
          yaw *= cone / norm;
          pitch *= cone / norm;
        }
        next.wrist_yaw_rad = yaw;
        next.wrist_pitch_rad = pitch;
        break;
      }
      default: break;
    }
    // The camera may not pass through anything: stop an obstacle clearance
    // before the first object on the way (leaves frozen at this tick).
    const Eigen::Vector3d c0 = CameraCentreOf(state_), c1 = CameraCentreOf(next);
    const double len = (c1 - c0).norm();
    if (len > 1e-9) {
      const HarvestOccluder occluder(*this, t_);
      const auto hit = FirstObstacleDistance(occluder, c0, (c1 - c0) / len, len + o.obstacle_clearance_m, {});
      if (hit) {
        const double f = std::clamp((*hit - o.obstacle_clearance_m) / len, 0.0, 1.0);
        auto lerp = [f](double x0, double x1) { return x0 + f * (x1 - x0); };
        next.base_x_m = lerp(state_.base_x_m, next.base_x_m);
        next.base_y_m = lerp(state_.base_y_m, next.base_y_m);
        next.heading_rad = lerp(state_.heading_rad, next.heading_rad);
        next.extension_m = lerp(state_.extension_m, next.extension_m);
        next.wrist_yaw_rad = lerp(state_.wrist_yaw_rad, next.wrist_yaw_rad);
        next.wrist_pitch_rad = lerp(state_.wrist_pitch_rad, next.wrist_pitch_rad);
        if (record) record->contact = true;
      }
    }
    state_ = next;
  }
  t_ += dt;
  mode_elapsed_s_ += dt;
  finish_record();
  if (t_ >= o.max_episode_s - 1e-9) Finish(EpisodeResult::kTimeout, t_);
  return true;
}

EpisodeOutcome HarvestLookahead::Rollout(const std::function<Action(const Proprioception&)>& controller,
                                         double horizon_s, double delay_s) const {
  HarvestEpisodeSim copy = sim_;
  const double t0 = copy.time_s();
  Action pause;
  pause.option_probabilities[static_cast<int>(HarvestOption::kPause)] = 1.0;
  while (!copy.ended() && copy.time_s() < t0 + delay_s - 1e-9) copy.Step(pause, nullptr);
  while (!copy.ended() && copy.time_s() < t0 + horizon_s - 1e-9) copy.Step(controller(copy.Proprio()), nullptr);
  EpisodeOutcome out = copy.outcome();
  if (!copy.ended()) {
    out.result = EpisodeResult::kTimeout;
    out.success = false;
    out.cycle_time_s = copy.time_s();
  }
  return out;
}

}  // namespace seereach::sim
