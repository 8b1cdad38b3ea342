// `seereach dataset build` as a library function: plans the episodes of a
// configuration, runs the expert on them with a recording wrapper around
// it, derives the sign targets from the simulator's truth and streams the
// demos into one HDF5 file written atomically (dataset/dataset.h).

#include <fcntl.h>
#include <unistd.h>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <optional>

#include <fmt/format.h>

#include "core/error.h"
#include "core/log.h"
#include "core/parallel.h"
#include "core/progress.h"
#include "core/rng.h"
#include "core/sha256.h"
#include "dataset/dataset.h"
#include "dataset/dataset_io.h"
#include "dataset/reconstruction_targets.h"
#include "labeling/criterion.h"
#include "policy/harvest_adapter.h"

namespace fs = std::filesystem;

namespace seereach::dataset {
namespace {

constexpr uint64_t kEpisodeTag = 0x4450;
constexpr uint64_t kUniformStartTag = 0x5553;
constexpr uint64_t kBoundaryStartTag = 0x4253;
constexpr uint64_t kReconstructionTag = 0x5243;
constexpr uint64_t kSwitchDelayTag = 0x5344;
constexpr uint64_t kRolloutTag = 0x524f;
constexpr int kStartAttempts = 200;
constexpr uint64_t kJsonSeedMask = (1ull << 53) - 1;

static_assert(kProprioSize == sim::kProprioVectorSize, "obs/proprio is the simulator's proprioception vector");

// Wraps the expert and records what it saw and did; the truth of every slow
// tick comes from the lookahead the simulator hands to privileged policies.
// With a switch delay probability, some of the expert's option switches
// run one tick late (DatasetConfig::expert_switch_delay_probability). With
// an executor (a rollout episode), the executor's actions run and the
// expert only labels. What is recorded as the label is always the expert's
// own action.
class RecordingPolicy : public sim::HarvestPolicy {
 public:
  RecordingPolicy(std::unique_ptr<sim::HarvestPolicy> inner, std::unique_ptr<sim::HarvestPolicy> executor,
                  double band_eps, double switch_delay_probability, DemoRecord* demo, std::vector<Pose>* world_from_cam)
      : inner_(std::move(inner)),
        executor_(std::move(executor)),
        band_eps_(band_eps),
        switch_delay_probability_(switch_delay_probability),
        demo_(demo),
        world_from_cam_(world_from_cam) {}
  std::string Name() const override { return inner_->Name(); }
  void BeginEpisode(const sim::EpisodeContext& context) override {
    inner_->BeginEpisode(context);
    if (executor_) executor_->BeginEpisode(context);
    delay_rng_.emplace(MixSeed(context.seed, kSwitchDelayTag), 0);
    executed_.reset();
    demo_->rollout = executor_ != nullptr;
  }
  bool WantsPrivileged() const override { return true; }
  void Privileged(const sim::PrivilegedInfo& info) override {
    if (inner_->WantsPrivileged()) inner_->Privileged(info);
    const sim::HarvestEpisodeSim& s = info.lookahead->sim();
    const double radius = s.world().scene().bunches[s.spec().target_bunch].peduncle.cut_zone_radius_m;
    const ViewTruth v = ClassifyView(s.world().scene(), s.CameraCentre(), s.target_world(), radius, band_eps_);
    world_from_cam_->push_back(s.CameraPose());
    // Exact geometry: the soft target is one-hot on the physical sign.
    const int sign = info.s_phys;
    demo_->sign_target.push_back(sign > 0 ? 1.0f : 0.0f);
    demo_->sign_target.push_back(sign < 0 ? 1.0f : 0.0f);
    demo_->sign_target.push_back(sign == 0 ? 1.0f : 0.0f);
    demo_->gate_target.push_back(static_cast<float>(sign));
    demo_->s_phys.push_back(static_cast<int8_t>(sign));
    demo_->d_m.push_back(static_cast<float>(v.d_m));
    demo_->d_star_m.push_back(v.d_star_m ? static_cast<float>(*v.d_star_m) : std::nanf(""));
    demo_->in_band.push_back(v.in_band ? 1 : 0);
    demo_->regime.push_back(static_cast<uint8_t>(v.regime));
    demo_->visible_fraction.push_back(static_cast<float>(info.visible_fraction));
  }
  sim::SlowResult Slow(const sim::Observation& obs) override {
    demo_->width = obs.width;
    demo_->height = obs.height;
    demo_->slow_t_s.push_back(obs.time_s);
    demo_->slow_fast_index.push_back(static_cast<int32_t>(demo_->fast_t_s.size()));
    demo_->rgb.insert(demo_->rgb.end(), obs.rgb.begin(), obs.rgb.end());
    demo_->depth_mm.insert(demo_->depth_mm.end(), obs.depth_mm.begin(), obs.depth_mm.end());
    const auto p = sim::ProprioVector(obs.proprio);
    demo_->proprio.insert(demo_->proprio.end(), p.begin(), p.end());
    for (int k = 0; k < kInstructionLength; ++k) {
      demo_->instruction_tokens.push_back(
          k < static_cast<int>(obs.instruction_tokens.size()) ? obs.instruction_tokens[k] : 0);
    }
    sim::SlowResult expert = inner_->Slow(obs);
    // The expert's fast calls read only whether a result arrived, so the
    // result the simulator caches (and delays) is the executor's.
    return executor_ ? executor_->Slow(obs) : expert;
  }
  sim::Action Fast(const sim::SlowResult& cached, const sim::Proprioception& p) override {
    const sim::Action a = inner_->Fast(cached, p);
    demo_->fast_t_s.push_back(p.time_s);
    const auto pv = sim::ProprioVector(p);
    demo_->fast_proprio.insert(demo_->fast_proprio.end(), pv.begin(), pv.end());
    for (double v : a.base_command) demo_->fast_command.push_back(v);
    for (double v : a.arm_command) demo_->fast_command.push_back(v);
    demo_->fast_option.push_back(static_cast<int8_t>(sim::ChosenOption(a)));
    demo_->fast_slow_index.push_back(static_cast<int32_t>(demo_->slow_t_s.size()) - 1);
    if (executor_) {
      const sim::Action x = executor_->Fast(cached, p);
      demo_->executed_option.push_back(static_cast<int8_t>(sim::ChosenOption(x)));
      for (double v : x.base_command) demo_->executed_command.push_back(v);
      for (double v : x.arm_command) demo_->executed_command.push_back(v);
      return x;
    }
    // One draw per tick, whether or not it switches: the stream does not
    // depend on the switches before it.
    const bool delay = switch_delay_probability_ > 0.0 && delay_rng_->Uniform() < switch_delay_probability_;
    if (delay && executed_ && sim::ChosenOption(*executed_) != sim::ChosenOption(a)) return *executed_;
    executed_ = a;
    return a;
  }

 private:
  std::unique_ptr<sim::HarvestPolicy> inner_;
  std::unique_ptr<sim::HarvestPolicy> executor_;  // null: the expert's own episode
  double band_eps_;
  double switch_delay_probability_;
  std::optional<Rng> delay_rng_;
  std::optional<sim::Action> executed_;  // what the simulator ran at the last tick
  DemoRecord* demo_;
  std::vector<Pose>* world_from_cam_;  // the wrist camera at each slow tick
};

// Action chunks: the commands of the `chunk` fast ticks from each slow tick on.
void FillChunks(int chunk, DemoRecord* d) {
  const int n = d->num_fast();
  for (int j = 0; j < d->num_slow(); ++j) {
    const int f0 = d->slow_fast_index[j];
    d->option.push_back(f0 < n ? d->fast_option[f0] : static_cast<int8_t>(-1));
    for (int k = 0; k < chunk; ++k) {
      const int f = f0 + k;
      const bool exists = f < n;
      d->action_mask.push_back(exists ? 1 : 0);
      d->option_chunk.push_back(exists ? d->fast_option[f] : static_cast<int8_t>(-1));
      for (int c = 0; c < kCommandSize; ++c) {
        d->actions.push_back(exists ? static_cast<float>(d->fast_command[f * kCommandSize + c]) : 0.0f);
      }
    }
  }
}

bool StartPossible(const sim::HarvestWorld& world, const sim::EpisodeSpec& spec, const sim::HarvestOptions& o) {
  try {
    sim::HarvestEpisodeSim check(world, spec, o);
    return true;
  } catch (const InputError&) {
    return false;
  }
}

// The uniform start: the harvest command's draw (distance, offsets across
// the approach axis, extension, heading).
bool DrawUniformStart(const sim::HarvestWorld& world, const sim::HarvestOptions& o, Rng* rng, sim::EpisodeSpec* spec) {
  for (int attempt = 0; attempt < kStartAttempts; ++attempt) {
    const double d = rng->Uniform(o.start_distance_min_m, o.start_distance_max_m);
    const double lateral = rng->Uniform(-o.start_lateral_max_m, o.start_lateral_max_m);
    const double height = rng->Uniform(-o.start_height_max_m, o.start_height_max_m);
    const double e = rng->Uniform(o.start_extension_min_m, o.start_extension_max_m);
    const double heading = rng->Normal(0.0, 0.05);
    spec->start = sim::StartAroundAxis(world, spec->target_bunch, d, lateral, height, e, o);
    spec->start.heading_offset_rad = heading;
    if (StartPossible(world, *spec, o)) return true;
  }
  return false;
}

// The boundary start. The lateral regime is a thin annulus about the line
// of sight (r_L < dL < r_L + r_B, r_B the cut zone's radius), so lines drawn
// at random rarely have one; instead a leaf ahead of the bunch is picked and
// the line of sight turned so that the leaf's offset falls in the annulus,
// then the distance is drawn inside (1 +- eps) d* of that leaf. The start is
// kept when the re-check at the start (every leaf) finds it in band.
bool DrawBoundaryStart(const sim::HarvestWorld& world, const sim::HarvestOptions& o, double eps, Rng* rng,
                       sim::EpisodeSpec* spec) {
  const sim::Bunch& b = world.scene().bunches[spec->target_bunch];
  const Eigen::Vector3d cut = b.peduncle.cut_point_world;
  const double r_b = b.peduncle.cut_zone_radius_m;
  const Eigen::Vector3d towards_camera = -b.approach_dir_world.normalized();
  Eigen::Vector3d e1 = b.approach_dir_world.cross(Eigen::Vector3d::UnitZ());
  if (e1.norm() < 1e-6) e1 = b.approach_dir_world.cross(Eigen::Vector3d::UnitX());
  e1.normalize();
  const Eigen::Vector3d e2 = b.approach_dir_world.cross(e1).normalized();
  std::vector<const sim::Leaf*> ahead;
  for (const sim::Leaf& leaf : world.scene().leaves) {
    const Eigen::Vector3d w = leaf.centre_world - cut;
    if (w.norm() < o.start_distance_max_m && w.dot(towards_camera) > 0.3 * w.norm()) ahead.push_back(&leaf);
  }
  if (ahead.empty()) return false;
  for (int attempt = 0; attempt < kStartAttempts; ++attempt) {
    const sim::Leaf& leaf = *ahead[rng->UniformInt(ahead.size())];
    const Eigen::Vector3d w = leaf.centre_world - cut;
    const double delta_l = leaf.radius_m + rng->Uniform(0.05, 0.95) * r_b;
    const double angle = rng->Uniform(0.0, 2.0 * M_PI);
    const double e = rng->Uniform(o.start_extension_min_m, o.start_extension_max_m);
    const double heading = rng->Normal(0.0, 0.05);
    const double u = rng->Uniform(1.0 - eps, 1.0 + eps);
    if (delta_l >= w.norm()) continue;
    // dir at angle theta from w (sin theta = dL / |w|), rotated about w by `angle`.
    const Eigen::Vector3d wh = w.normalized();
    Eigen::Vector3d n1 = wh.cross(Eigen::Vector3d::UnitZ());
    if (n1.norm() < 1e-6) n1 = wh.cross(Eigen::Vector3d::UnitX());
    n1.normalize();
    const Eigen::Vector3d n2 = wh.cross(n1);
    const double sin_t = delta_l / w.norm(), cos_t = std::sqrt(1.0 - sin_t * sin_t);
    const Eigen::Vector3d dir = (cos_t * wh + sin_t * (std::cos(angle) * n1 + std::sin(angle) * n2)).normalized();
    const double along = dir.dot(towards_camera);
    if (along < 0.5) continue;
    const double l = w.dot(dir);
    const double d_star = r_b * l / (r_b + leaf.radius_m - delta_l);
    const double d = d_star * u;
    if (d < o.start_distance_min_m || d > o.start_distance_max_m || l >= d) continue;
    // The same line as offsets across the bunch's approach axis at distance d.
    const double lateral = d * dir.dot(e1) / along, height = d * dir.dot(e2) / along;
    spec->start = sim::StartAroundAxis(world, spec->target_bunch, d, lateral, height, e, o);
    spec->start.heading_offset_rad = heading;
    const ViewTruth at = ClassifyView(world.scene(), spec->start.camera_centre_world, cut, r_b, eps);
    if (!at.in_band) continue;
    if (StartPossible(world, *spec, o)) return true;
  }
  return false;
}

void FsyncFile(const fs::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

}  // namespace

const char* ViewRegimeName(ViewRegime regime) {
  switch (regime) {
    case ViewRegime::kNone: return "none";
    case ViewRegime::kLateral: return "lateral";
    case ViewRegime::kNearAxis: return "near_axis";
  }
  return "none";
}

const std::vector<std::string>& ProprioNames() {
  static const std::vector<std::string> names = {"time_s",
                                                 "base_x_m",
                                                 "base_y_m",
                                                 "base_heading_rad",
                                                 "arm_extension_m",
                                                 "wrist_yaw_rad",
                                                 "wrist_pitch_rad",
                                                 "target_estimate_x_m",
                                                 "target_estimate_y_m",
                                                 "target_estimate_z_m",
                                                 "camera_to_target_estimate_m",
                                                 "current_option",
                                                 "option_elapsed_s",
                                                 "restoring"};
  return names;
}

ViewTruth ClassifyView(const sim::VineyardScene& scene, const Eigen::Vector3d& camera_world,
                       const Eigen::Vector3d& target_world, double target_radius_m, double band_eps) {
  ViewTruth v;
  v.d_m = (target_world - camera_world).norm();
  bool near_axis = false;
  double d_star = std::numeric_limits<double>::infinity();
  for (const sim::Leaf& leaf : scene.leaves) {
    const SignResult s = EvaluateLeaf(ComputeLeafGeometry(camera_world, target_world, leaf.centre_world),
                                      target_radius_m, leaf.radius_m);
    if (s.regime == LeafRegime::kNearAxis && s.occluded) near_axis = true;
    if (s.regime == LeafRegime::kLateral && s.has_d_star) d_star = std::min(d_star, s.d_star_m);
  }
  if (std::isfinite(d_star)) {
    v.d_star_m = d_star;
    v.in_band = std::abs(v.d_m - d_star) <= band_eps * d_star;
  }
  v.regime = near_axis ? ViewRegime::kNearAxis : (v.d_star_m ? ViewRegime::kLateral : ViewRegime::kNone);
  return v;
}

bool DatasetBuildOptions::IsValid(std::string* error) const {
  if (out_file.empty()) {
    *error = "--out is required";
    return false;
  }
  if (num_threads < 1) {
    *error = "--threads must be at least 1";
    return false;
  }
  if (shard_count < 1 || shard_index < 0 || shard_index >= shard_count) {
    *error = fmt::format("shard {} of {}: need 0 <= index < count", shard_index, shard_count);
    return false;
  }
  return config.IsValid(error);
}

std::string DatasetBuildSummary::ToText() const {
  const std::string parts = fmt::format("{} parts built, {} reused", parts_built, parts_reused);
  if (!assembled) {
    return fmt::format(
        "dataset shard: {} in {:.2f} s; the dataset is assembled by `seereach dataset merge` once every "
        "shard has run",
        parts, total_time_s);
  }
  std::string splits;
  for (const auto& [k, v] : demos_per_split) splits += fmt::format("{}{} {}", splits.empty() ? "" : ", ", k, v);
  const double mb = static_cast<double>(file_bytes) / 1e6;
  const std::string rollouts =
      rollout_episodes ? fmt::format("; {} rollout episodes, the model harvested {} ({:.1f} %)", rollout_episodes,
                                     rollout_successes, 100.0 * rollout_successes / rollout_episodes)
                       : "";
  return fmt::format(
      "dataset: {} episodes ({}), {} slow ticks, {} fast ticks; boundary starts {} ({} fell back to "
      "uniform){}; in band: {:.1f} % of starts, {:.1f} % of samples; {:.2f} MB; {:.2f} s ({:.2f} "
      "episodes/s, {:.2f} MB/s); {}",
      episodes, splits, slow_ticks, fast_ticks, boundary_starts, boundary_fallbacks, rollouts,
      100.0 * start_in_band_share, 100.0 * sample_in_band_share, mb, total_time_s,
      episodes / std::max(total_time_s, 1e-9), mb / std::max(total_time_s, 1e-9), parts);
}

namespace {

// One scene of the build: the unit of parts, resume and shards.
struct Unit {
  int index = 0;  // cultivar-major, then scene seed
  int cultivar_index = 0;
  int scene_index = 0;
};

std::vector<Unit> Units(const DatasetConfig& c) {
  std::vector<Unit> units;
  for (size_t ci = 0; ci < c.cultivars.size(); ++ci) {
    for (size_t si = 0; si < c.scene_seeds.size(); ++si) {
      units.push_back(Unit{static_cast<int>(units.size()), static_cast<int>(ci), static_cast<int>(si)});
    }
  }
  return units;
}

fs::path PartPath(const fs::path& work_dir, const DatasetConfig& c, const Unit& u) {
  return work_dir /
         fmt::format("part-{:05d}-{}-{}.h5", u.index, c.cultivars[u.cultivar_index], c.scene_seeds[u.scene_index]);
}

// Plans the scene's episodes and runs the expert on them. Episode ids and
// seeds are functions of the scene's position only, so any subset of scenes
// can be built alone.
std::vector<DemoRecord> SimulateUnit(const DatasetConfig& c, const Unit& u, const fs::path& work_dir, int num_threads,
                                     const std::shared_ptr<const policy::PolicyModel>& rollout_model,
                                     Progress* progress, std::vector<bool>* fallbacks,
                                     ReconstructionTargetStats* reconstruction) {
  const sim::HarvestOptions& ho = c.harvest;
  const sim::Cultivar cultivar = sim::LoadCultivar(c.cultivars[u.cultivar_index]);
  sim::SceneOptions so;
  so.num_bunches = c.bunches_per_scene;
  so.seed = c.scene_seeds[u.scene_index];
  const sim::HarvestWorld world(cultivar, so);
  if (static_cast<int>(world.scene().bunches.size()) != c.bunches_per_scene) {
    throw std::logic_error(fmt::format("scene {} of {} has {} bunches, {} requested", so.seed, cultivar.name,
                                       world.scene().bunches.size(), c.bunches_per_scene));
  }
  int64_t index = static_cast<int64_t>(u.index) * c.bunches_per_scene * c.episodes_per_bunch;
  std::vector<EpisodePlan> plans;
  for (int b = 0; b < c.bunches_per_scene; ++b) {
    for (int k = 0; k < c.episodes_per_bunch; ++k, ++index) {
      EpisodePlan p;
      p.cultivar_index = u.cultivar_index;
      p.scene_index = u.scene_index;
      p.spec.episode_id = index + 1;
      p.spec.scene_seed = so.seed;
      p.spec.target_bunch = b;
      p.spec.seed = MixSeed(MixSeed(c.seed, kEpisodeTag), static_cast<uint64_t>(index)) & kJsonSeedMask;
      // Exactly round(F * n) of the first n episodes start in band, spread evenly.
      const double f = c.strategy == StartStrategy::kBoundary ? c.boundary_fraction : 0.0;
      p.boundary = std::floor((index + 1) * f) > std::floor(index * f);
      bool ok = false;
      if (p.boundary) {
        Rng rng(MixSeed(c.seed, kBoundaryStartTag), static_cast<uint64_t>(index));
        ok = DrawBoundaryStart(world, ho, c.band_eps, &rng, &p.spec);
        p.boundary_fallback = !ok;
      }
      if (!ok) {
        Rng rng(MixSeed(c.seed, kUniformStartTag), static_cast<uint64_t>(index));
        if (!DrawUniformStart(world, ho, &rng, &p.spec)) {
          throw UsageError(
              fmt::format("dataset build: no possible start for episode {} (cultivar {}, scene {}, "
                          "bunch {}) in {} attempts with the sampling options",
                          index + 1, cultivar.name, so.seed, b, kStartAttempts));
        }
      }
      p.split = BunchSplit(c, cultivar.name, so.seed, b);
      // A hash of its own, so the starts and splits are those of the same
      // configuration without rollouts.
      const uint64_t h = MixSeed(MixSeed(c.seed, kRolloutTag), static_cast<uint64_t>(index));
      p.rollout = c.rollout_fraction > 0.0 && static_cast<double>(h >> 11) * 0x1.0p-53 < c.rollout_fraction;
      plans.push_back(std::move(p));
    }
  }
  std::vector<DemoRecord> demos(plans.size());
  std::vector<std::vector<Pose>> world_from_cam(plans.size());
  ParallelFor(static_cast<int>(plans.size()), num_threads, [&](int i) {
    DemoRecord& d = demos[i];
    const EpisodePlan& p = plans[i];
    RecordingPolicy policy(
        p.rollout ? sim::MakeReplanningExpert(ho) : sim::MakeReferencePolicy(sim::ReferencePolicy::kExpert, ho),
        p.rollout ? std::make_unique<policy::RuntimeHarvestPolicy>(rollout_model, policy::WatchdogOptions{}, "rollout")
                  : nullptr,
        c.band_eps, c.expert_switch_delay_probability, &d, &world_from_cam[i]);
    const sim::EpisodeLog log = sim::RunEpisode(world, p.spec, ho, &policy, cultivar.name);
    d.episode_id = p.spec.episode_id;
    d.cultivar = cultivar.name;
    d.scene_seed = p.spec.scene_seed;
    d.target_bunch = p.spec.target_bunch;
    d.target_bunch_instance_id = log.target_bunch_instance_id;
    d.episode_seed = p.spec.seed;
    d.start_kind = p.boundary && !p.boundary_fallback ? "boundary" : "uniform";
    d.split = p.split;
    d.instruction = log.instruction;
    d.result = sim::EpisodeResultName(log.outcome.result);
    d.success = log.outcome.success;
    d.cycle_time_s = log.outcome.cycle_time_s;
    const Eigen::Vector3d& cc = p.spec.start.camera_centre_world;
    d.start_camera_centre_m = {cc.x(), cc.y(), cc.z()};
    d.start_extension_m = p.spec.start.extension_m;
    d.start_heading_offset_rad = p.spec.start.heading_offset_rad;
    FillChunks(c.action_chunk, &d);
    progress->Advance();
  });
  fallbacks->clear();
  for (const EpisodePlan& p : plans) fallbacks->push_back(p.boundary_fallback);
  if (c.sign_source == "reconstruction") {
    const fs::path scratch = work_dir / fmt::format(".part-{:05d}-recon.tmp-{}", u.index, ::getpid());
    *reconstruction = ReplaceTargetsFromReconstruction(
        c, cultivar, so, world.scene(), MixSeed(MixSeed(c.seed, kReconstructionTag), static_cast<uint64_t>(u.index)),
        world_from_cam, scratch, num_threads, &demos);
  }
  return demos;
}

// Removes what a killed process left: hidden temporaries named
// .<name>.tmp-<pid> in `dir` whose name starts with `prefix`.
void RemoveStaleTemporaries(const fs::path& dir, const std::string& prefix) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("." + prefix, 0) == 0 && name.find(".tmp-") != std::string::npos) fs::remove_all(entry.path(), ec);
  }
}

// Moves a finished temporary into place, durably.
void CommitFile(const fs::path& temp, const fs::path& final_path) {
  FsyncFile(temp);
  std::error_code ec;
  fs::rename(temp, final_path, ec);
  if (ec)
    throw InputError(Issue{final_path.string(), "", "", "cannot move the finished file into place: " + ec.message()});
  FsyncFile(final_path.parent_path().empty() ? fs::path(".") : final_path.parent_path());
}

struct TempGuard {
  fs::path path;
  bool keep = false;
  ~TempGuard() {
    std::error_code ec;
    if (!keep) fs::remove(path, ec);
  }
};

fs::path TemporaryBeside(const fs::path& file) {
  const fs::path dir = file.parent_path().empty() ? fs::path(".") : file.parent_path();
  return dir / ("." + file.filename().string() + ".tmp-" + std::to_string(::getpid()));
}

// The part of `unit` is in place and belongs to this configuration.
bool PartPresent(const fs::path& part, const std::string& config_hash, const Unit& u) {
  if (!fs::exists(part)) return false;
  const Json info = ReadPartInfo(part);
  if (info.at("config_hash").get<std::string>() != config_hash) {
    throw InputError(Issue{part.string(), "", "config_hash",
                           fmt::format("this part was built from another configuration (hash {}, this one {}): use "
                                       "the configuration it was built with, or remove the work directory",
                                       info.at("config_hash").get<std::string>(), config_hash)});
  }
  if (info.at("unit_index").get<int>() != u.index) {
    throw InputError(Issue{part.string(), "", "unit_index", "the part's scene index does not match its file name"});
  }
  return true;
}

void WritePart(const fs::path& part, const DatasetConfig& c, const std::string& config_hash, const Unit& u,
               const std::vector<DemoRecord>& demos, const std::vector<bool>& fallbacks,
               const ReconstructionTargetStats& reconstruction) {
  const fs::path temp = TemporaryBeside(part);
  TempGuard guard{temp};
  {
    WriterSettings ws;
    ws.action_chunk = c.action_chunk;
    ws.gzip_level = 0;  // parts are temporary: stored uncompressed, compressed once when assembled
    ws.frames_per_chunk = c.frames_per_chunk;
    DatasetWriter writer(temp, ws);
    Json ids = Json::array(), fb = Json::array();
    for (const DemoRecord& d : demos) {
      writer.WriteDemo(d);
      ids.push_back(d.episode_id);
    }
    for (bool f : fallbacks) fb.push_back(f);
    Json info{{"format", "seereach.dataset_part"},
              {"format_version", 1},
              {"config_hash", config_hash},
              {"unit_index", u.index},
              {"cultivar", c.cultivars[u.cultivar_index]},
              {"scene_seed", c.scene_seeds[u.scene_index]},
              {"episode_ids", ids},
              {"boundary_fallbacks", fb}};
    if (c.sign_source == "reconstruction") {
      info["reconstruction_targets"] = Json{{"labelled", reconstruction.labelled}, {"missing", reconstruction.missing}};
    }
    RequireJsonSchema(info, "dataset_part.schema.json", part.string());
    writer.FinishPart(info);
  }
  CommitFile(temp, part);
  guard.keep = true;
}

// Writes the dataset file from the parts of every scene, in scene order.
DatasetBuildSummary Assemble(const DatasetBuildOptions& options, const fs::path& work_dir,
                             const std::string& config_hash, const Json& effective) {
  const DatasetConfig& c = options.config;
  const sim::HarvestOptions& ho = c.harvest;
  const fs::path out = options.out_file;
  const std::vector<Unit> units = Units(c);
  std::vector<std::string> missing;
  for (const Unit& u : units) {
    if (!PartPresent(PartPath(work_dir, c, u), config_hash, u))
      missing.push_back(PartPath(work_dir, c, u).filename().string());
  }
  if (!missing.empty()) {
    std::string list;
    for (size_t i = 0; i < std::min<size_t>(missing.size(), 5); ++i) list += (i ? ", " : "") + missing[i];
    throw InputError(Issue{work_dir.string(), "", "",
                           fmt::format("{} of {} parts are missing ({}{}): run the shards that build them, or "
                                       "`seereach dataset build --resume`",
                                       missing.size(), units.size(), list, missing.size() > 5 ? ", ..." : "")});
  }
  RemoveStaleTemporaries(out.parent_path().empty() ? fs::path(".") : out.parent_path(), out.filename().string());
  const fs::path temp = TemporaryBeside(out);
  TempGuard guard{temp};
  WriterSettings ws;
  ws.action_chunk = c.action_chunk;
  ws.gzip_level = c.gzip_level;
  ws.frames_per_chunk = c.frames_per_chunk;
  ws.env_args = Json{{"env_name", "seereach.harvest"}, {"type", "seereach"}, {"env_kwargs", effective}};
  DatasetWriter writer(temp, ws);

  DatasetBuildSummary summary;
  summary.out_file = out;
  std::map<std::string, std::vector<std::string>> masks;
  for (const char* s : {"train", "valid", "test"}) masks[s];
  if (!c.held_out_cultivar.empty()) masks["heldout_cultivar"];
  int64_t in_band_samples = 0;
  int start_in_band = 0;
  std::array<int64_t, 3> sign_counts = {0, 0, 0};
  ReconstructionTargetStats reconstruction;
  for (const Unit& u : units) {
    Json info;
    const std::vector<DemoRecord> demos = ReadPartDemos(PartPath(work_dir, c, u), &info);
    const Json& fallbacks = info.at("boundary_fallbacks");
    if (info.contains("reconstruction_targets")) {
      reconstruction.labelled += info["reconstruction_targets"].at("labelled").get<int64_t>();
      reconstruction.missing += info["reconstruction_targets"].at("missing").get<int64_t>();
    }
    for (size_t i = 0; i < demos.size(); ++i) {
      const DemoRecord& d = demos[i];
      writer.WriteDemo(d);
      masks[d.split].push_back(fmt::format("demo_{}", d.episode_id));
      ++summary.episodes;
      summary.slow_ticks += d.num_slow();
      summary.fast_ticks += d.num_fast();
      summary.boundary_starts += d.start_kind == "boundary";
      summary.boundary_fallbacks += i < fallbacks.size() && fallbacks[i].get<bool>();
      summary.rollout_episodes += d.rollout;
      summary.rollout_successes += d.rollout && d.success;
      if (!d.in_band.empty() && d.in_band[0]) ++start_in_band;
      for (int j = 0; j < d.num_slow(); ++j) {
        in_band_samples += d.in_band[j];
        const float* t = &d.sign_target[3 * j];
        sign_counts[std::max_element(t, t + 3) - t]++;
      }
    }
  }
  summary.start_in_band_share = summary.episodes ? static_cast<double>(start_in_band) / summary.episodes : 0.0;
  summary.sample_in_band_share = summary.slow_ticks ? static_cast<double>(in_band_samples) / summary.slow_ticks : 0.0;
  for (const auto& [k, v] : masks) summary.demos_per_split[k] = static_cast<int>(v.size());

  const int chunk = c.action_chunk;
  const int h = ho.image_height, w = ho.image_width;
  auto feature = [](const char* dtype, std::vector<int> shape, Json names) {
    return Json{{"dtype", dtype}, {"shape", shape}, {"names", names}};
  };
  Json sign_names = Json::array({"helps", "hurts", "ambiguous"});
  Json command_names = Json::array({"base_forward_mps", "base_lateral_mps", "base_yaw_radps", "arm_extension_mps",
                                    "wrist_yaw_radps", "wrist_pitch_radps"});
  // Names: one per element for vectors, the axes for images (LeRobot's convention).
  Json chunk_names = Json::array(), step_names = Json::array(), token_names = Json::array();
  for (int k = 0; k < chunk; ++k) {
    step_names.push_back(fmt::format("step_{}", k));
    for (const Json& n : command_names) chunk_names.push_back(fmt::format("{}@{}", n.get<std::string>(), k));
  }
  for (int k = 0; k < kInstructionLength; ++k) token_names.push_back(fmt::format("token_{}", k));
  Json features{{"obs/rgb", feature("uint8", {h, w, 3}, Json::array({"height", "width", "channel"}))},
                {"obs/depth_mm", feature("uint16", {h, w}, Json::array({"height", "width"}))},
                {"obs/proprio", feature("float32", {kProprioSize}, ProprioNames())},
                {"obs/instruction_tokens", feature("int32", {kInstructionLength}, token_names)},
                {"actions", feature("float32", {chunk * kCommandSize}, chunk_names)},
                {"action_mask", feature("uint8", {chunk}, step_names)},
                {"option", feature("int8", {}, Json::array())},
                {"dones", feature("uint8", {}, Json::array())},
                {"option_chunk", feature("int8", {chunk}, step_names)},
                {"sign/target", feature("float32", {3}, sign_names)},
                {"sign/gate_target", feature("float32", {}, Json::array())},
                {"sign/s_phys", feature("int8", {}, Json::array())},
                {"sign/d_m", feature("float32", {}, Json::array())},
                {"sign/d_star_m", feature("float32", {}, Json::array())},
                {"sign/in_band", feature("uint8", {}, Json::array())},
                {"sign/regime", feature("uint8", {}, Json::array({"none", "lateral", "near_axis"}))},
                {"sign/visible_fraction", feature("float32", {}, Json::array())},
                {"slow/t_s", feature("float64", {}, Json::array())},
                {"slow/fast_index", feature("int32", {}, Json::array())},
                {"fast/t_s", feature("float64", {}, Json::array())},
                {"fast/proprio", feature("float32", {kProprioSize}, ProprioNames())},
                {"fast/command", feature("float64", {kCommandSize}, command_names)},
                {"fast/option", feature("int8", {}, Json::array())},
                {"fast/slow_index", feature("int32", {}, Json::array())}};
  if (c.rollout_fraction > 0.0) {
    features["fast/executed_option"] = feature("int8", {}, Json::array());
    features["fast/executed_command"] = feature("float64", {kCommandSize}, command_names);
  }
  Json splits_json = Json::object();
  for (const auto& [k, v] : masks) splits_json[k] = static_cast<int>(v.size());
  Json meta{{"format", "seereach.dataset"},
            {"format_version", kDatasetFormatVersion},
            {"codebase_version", SEEREACH_VERSION},
            {"program_version", std::string("seereach ") + SEEREACH_VERSION},
            {"name", c.name},
            {"config_hash", config_hash},
            {"config", effective},
            {"robot_type", "quadruped_arm"},
            {"total_episodes", summary.episodes},
            {"total_slow_ticks", summary.slow_ticks},
            {"total_fast_ticks", summary.fast_ticks},
            {"fps", Json{{"slow", ho.slow_hz}, {"fast", ho.tick_hz}}},
            {"cultivars", c.cultivars},
            {"scene_seeds", c.scene_seeds},
            {"seed", c.seed},
            {"sign_source", c.sign_source},
            {"sampling", Json{{"strategy", c.strategy == StartStrategy::kBoundary ? "boundary" : "uniform"},
                              {"boundary_fraction", c.boundary_fraction},
                              {"band_eps", c.band_eps},
                              {"boundary_starts", summary.boundary_starts},
                              {"boundary_fallbacks", summary.boundary_fallbacks},
                              {"start_in_band_share", summary.start_in_band_share},
                              {"sample_in_band_share", summary.sample_in_band_share}}},
            {"sign_counts", Json{{"helps", sign_counts[0]}, {"hurts", sign_counts[1]}, {"ambiguous", sign_counts[2]}}},
            {"splits", splits_json},
            {"option_names",
             [] {
               Json names = Json::array();
               for (int k = 0; k < sim::kNumHarvestOptions; ++k)
                 names.push_back(sim::HarvestOptionName(static_cast<sim::HarvestOption>(k)));
               return names;
             }()},
            {"vocabulary", sim::HarvestVocabulary()},
            {"features", features}};
  if (c.sign_source == "reconstruction") {
    meta["reconstruction_targets"] = Json{{"labelled", reconstruction.labelled}, {"missing", reconstruction.missing}};
  }
  RequireJsonSchema(meta, "dataset_meta.schema.json", out.string());
  writer.Finish(masks, meta);
  CommitFile(temp, out);
  guard.keep = true;
  summary.assembled = true;
  summary.file_bytes = fs::file_size(out);
  if (!options.keep_parts) {
    std::error_code ec;
    fs::remove_all(work_dir, ec);
  }
  return summary;
}

void CheckOutputDirectory(const fs::path& out) {
  const fs::path dir = out.parent_path().empty() ? fs::path(".") : out.parent_path();
  if (!fs::is_directory(dir)) {
    throw InputError(Issue{out.string(), "", "", "the output directory '" + dir.string() + "' does not exist"});
  }
}

}  // namespace

fs::path DatasetBuildOptions::EffectiveWorkDir() const {
  if (!work_dir.empty()) return work_dir;
  return fs::path(out_file.string() + ".parts");
}

std::pair<int, int> ParseShardSpec(const std::string& spec) {
  auto number = [&](const std::string& text, const char* what) {
    size_t used = 0;
    int value = -1;
    try {
      value = std::stoi(text, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != text.size() || text.empty()) {
      throw UsageError(fmt::format("--shard '{}': {} '{}' is not an integer", spec, what, text));
    }
    return value;
  };
  int index = 0, count = 1;
  if (spec == "slurm") {
    const char* id = std::getenv("SLURM_ARRAY_TASK_ID");
    const char* n = std::getenv("SLURM_ARRAY_TASK_COUNT");
    const char* min = std::getenv("SLURM_ARRAY_TASK_MIN");
    if (!id || !n)
      throw UsageError(
          "--shard slurm: SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT are not set (not a Slurm array task)");
    index = number(id, "SLURM_ARRAY_TASK_ID") - (min ? number(min, "SLURM_ARRAY_TASK_MIN") : 0);
    count = number(n, "SLURM_ARRAY_TASK_COUNT");
  } else {
    const size_t slash = spec.find('/');
    if (slash == std::string::npos) throw UsageError(fmt::format("--shard '{}': expected I/N or slurm", spec));
    index = number(spec.substr(0, slash), "I");
    count = number(spec.substr(slash + 1), "N");
  }
  if (count < 1 || index < 0 || index >= count) {
    throw UsageError(fmt::format("--shard '{}': need 0 <= I < N, got I = {}, N = {}", spec, index, count));
  }
  return {index, count};
}

// The rollout model (null without rollouts), checked against the
// configuration: the bytes it was hashed with, the observation size.
std::shared_ptr<const policy::PolicyModel> LoadRolloutModel(const DatasetConfig& c) {
  if (c.rollout_fraction <= 0.0) return nullptr;
  const std::string file = c.rollout_policy_file.string();
  if (!fs::is_regular_file(c.rollout_policy_file)) {
    throw InputError(Issue{file, "", "rollout/policy", "no such model file"});
  }
  if (Sha256OfFile(c.rollout_policy_file) != c.rollout_policy_sha256) {
    throw InputError(
        Issue{file, "", "rollout/policy_sha256", "the model file changed after the configuration was read"});
  }
  std::shared_ptr<const policy::PolicyModel> model;
  try {
    model = policy::PolicyModel::Load(file);
  } catch (const policy::ModelError& e) {
    throw InputError(Issue{e.file(), "model", e.field(), e.message()});
  }
  const policy::ModelConfig& m = model->config();
  if (m.image_width != c.harvest.image_width || m.image_height != c.harvest.image_height) {
    throw InputError(Issue{file, "model", "config/model/image_width",
                           fmt::format("the model takes {}x{} images; the dataset's observation is {}x{}",
                                       m.image_width, m.image_height, c.harvest.image_width, c.harvest.image_height)});
  }
  return model;
}

DatasetBuildSummary BuildDataset(const DatasetBuildOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("dataset build: " + error);
  const auto t_start = std::chrono::steady_clock::now();
  const DatasetConfig& c = options.config;
  const Json effective = c.ToJson();
  const std::string config_hash = Sha256OfBytes(effective.dump());
  CheckOutputDirectory(options.out_file);
  const fs::path work_dir = options.EffectiveWorkDir();
  const bool sharded = options.shard_count > 1;
  std::error_code ec;
  // Shards share the work directory, so for them existing parts are normal;
  // a single build meets them only after an interruption.
  if (!sharded && !options.resume && fs::exists(work_dir) && !fs::is_empty(work_dir, ec)) {
    throw UsageError(
        fmt::format("dataset build: the work directory {} holds parts of an interrupted build: pass "
                    "--resume to continue it, or remove the directory",
                    work_dir.string()));
  }
  fs::create_directories(work_dir, ec);
  if (ec) throw InputError(Issue{work_dir.string(), "", "", "cannot create the work directory: " + ec.message()});
  if (!sharded) RemoveStaleTemporaries(work_dir, "part-");

  std::vector<Unit> to_build;
  int reused = 0;
  for (const Unit& u : Units(c)) {
    if (u.index % options.shard_count != options.shard_index) continue;
    if (PartPresent(PartPath(work_dir, c, u), config_hash, u)) {
      ++reused;
    } else {
      to_build.push_back(u);
    }
  }
  const std::shared_ptr<const policy::PolicyModel> rollout_model = to_build.empty() ? nullptr : LoadRolloutModel(c);
  Progress progress("dataset", to_build.size() * static_cast<size_t>(c.bunches_per_scene * c.episodes_per_bunch));
  for (const Unit& u : to_build) {
    std::vector<bool> fallbacks;
    ReconstructionTargetStats reconstruction;
    const std::vector<DemoRecord> demos =
        SimulateUnit(c, u, work_dir, options.num_threads, rollout_model, &progress, &fallbacks, &reconstruction);
    WritePart(PartPath(work_dir, c, u), c, config_hash, u, demos, fallbacks, reconstruction);
  }
  progress.Finish();

  DatasetBuildSummary summary;
  if (!sharded) summary = Assemble(options, work_dir, config_hash, effective);
  summary.out_file = options.out_file;
  summary.parts_built = static_cast<int>(to_build.size());
  summary.parts_reused = reused;
  summary.total_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  SEEREACH_LOG_INFO("{}", summary.ToText());
  return summary;
}

DatasetBuildSummary MergeDatasetParts(const DatasetBuildOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("dataset merge: " + error);
  const auto t_start = std::chrono::steady_clock::now();
  const Json effective = options.config.ToJson();
  CheckOutputDirectory(options.out_file);
  const fs::path work_dir = options.EffectiveWorkDir();
  if (!fs::is_directory(work_dir)) {
    throw InputError(Issue{work_dir.string(), "", "", "no such work directory (build the shards into it first)"});
  }
  DatasetBuildSummary summary = Assemble(options, work_dir, Sha256OfBytes(effective.dump()), effective);
  summary.parts_reused = static_cast<int>(Units(options.config).size());
  summary.total_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  SEEREACH_LOG_INFO("{}", summary.ToText());
  return summary;
}

}  // namespace seereach::dataset
