// `seereach harvest` as a library function: episodes over generated scenes
// or a start plan, run in parallel, logs and summary written atomically
// (sim/harvest.h, docs/harvest.md).

#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>

#include <fmt/format.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/log.h"
#include "core/parallel.h"
#include "core/progress.h"
#include "core/rng.h"
#include "labeling/sample_plan.h"
#include "sim/harvest.h"

namespace fs = std::filesystem;

namespace seereach::sim {
namespace {

constexpr uint64_t kSceneTag = 0x5343;
constexpr uint64_t kEpisodeTag = 0x4550;
constexpr uint64_t kStartTag = 0x5354;
constexpr int kStartAttempts = 50;
constexpr int kBandStartAttempts = 400;
// Seeds written to JSON keep 53 bits, so every JSON reader holds them exactly.
constexpr uint64_t kJsonSeedMask = (1ull << 53) - 1;

// Two unit vectors completing u; the first horizontal (as the scene's).
void Perpendicular(const Eigen::Vector3d& u, Eigen::Vector3d* e1, Eigen::Vector3d* e2) {
  Eigen::Vector3d a = u.cross(Eigen::Vector3d::UnitZ());
  if (a.norm() < 1e-6) a = u.cross(Eigen::Vector3d::UnitX());
  *e1 = a.normalized();
  *e2 = u.cross(*e1).normalized();
}

// The smallest start extension that keeps the base out of the row.
double MinExtension(const Eigen::Vector3d& camera, const Eigen::Vector3d& target, const HarvestOptions& o) {
  const Eigen::Vector3d n = camera - target;
  const Eigen::Vector2d h = Eigen::Vector2d(n.x(), n.y()).normalized();
  if (h.y() <= 1e-9) return o.reach_limit_m + 1.0;
  const double d_needed = (o.base_min_standoff_m + 0.005 - target.y()) / h.y();
  return std::max(0.0, d_needed - n.norm());
}

struct Scene {
  uint64_t seed = 0;
  SceneOptions options;
  std::unique_ptr<HarvestWorld> world;
};

Json GroupStats(const std::vector<const EpisodeLog*>& logs) {
  const int n = static_cast<int>(logs.size());
  if (n == 0) {
    return Json{{"episodes", 0},
                {"success_rate", nullptr},
                {"undamaged_rate", nullptr},
                {"mean_cycle_time_s", nullptr},
                {"blind_cut_rate", nullptr},
                {"skip_rate", nullptr},
                {"mean_berry_loss_fraction", nullptr}};
  }
  double success = 0, undamaged = 0, time = 0, blind = 0, skip = 0, loss = 0;
  for (const EpisodeLog* l : logs) {
    success += l->outcome.success;
    undamaged += l->outcome.undamaged;
    time += l->outcome.cycle_time_s;
    blind += l->outcome.result == EpisodeResult::kBlindCut;
    skip += l->outcome.result == EpisodeResult::kSkipped;
    loss += l->outcome.berry_loss_fraction;
  }
  return Json{{"episodes", n},
              {"success_rate", success / n},
              {"undamaged_rate", undamaged / n},
              {"mean_cycle_time_s", time / n},
              {"blind_cut_rate", blind / n},
              {"skip_rate", skip / n},
              {"mean_berry_loss_fraction", loss / n}};
}

const char* SignKey(int s) { return s > 0 ? "plus1" : (s < 0 ? "minus1" : "zero"); }

}  // namespace

StartState StartAroundAxis(const HarvestWorld& world, int bunch, double d_m, double lateral_m, double height_m,
                           double extension_m, const HarvestOptions& options) {
  const Bunch& b = world.scene().bunches.at(bunch);
  Eigen::Vector3d e1, e2;
  Perpendicular(b.approach_dir_world, &e1, &e2);
  const Eigen::Vector3d cut = b.peduncle.cut_point_world;
  const Eigen::Vector3d dir = (-d_m * b.approach_dir_world + lateral_m * e1 + height_m * e2).normalized();
  StartState start;
  start.camera_centre_world = cut + d_m * dir;
  start.extension_m = std::max(extension_m, MinExtension(start.camera_centre_world, cut, options));
  return start;
}

StartState RandomStartAroundAxis(const HarvestWorld& world, int bunch, const HarvestOptions& options, Rng* rng) {
  // One draw per statement, in the order GCC gave the call they replace
  // (core/rng.h): the last argument first.
  const double extension = rng->Uniform(options.start_extension_min_m, options.start_extension_max_m);
  const double height = rng->Uniform(-options.start_height_max_m, options.start_height_max_m);
  const double lateral = rng->Uniform(-options.start_lateral_max_m, options.start_lateral_max_m);
  const double distance = rng->Uniform(options.start_distance_min_m, options.start_distance_max_m);
  return StartAroundAxis(world, bunch, distance, lateral, height, extension, options);
}

bool HarvestRunOptions::IsValid(std::string* error) const {
  if (!ReferencePolicyFromName(policy) && !policy_factory) {
    *error = fmt::format("--policy: unknown policy '{}' (always-approach, random, expert, oracle-sign)", policy);
    return false;
  }
  if (episodes < 1) {
    *error = fmt::format("--episodes must be at least 1, got {}", episodes);
    return false;
  }
  if (num_threads < 1) {
    *error = "--threads must be at least 1";
    return false;
  }
  if (out_dir.empty()) {
    *error = "--out is required";
    return false;
  }
  if (svg_episodes < 0) {
    *error = "--svg must not be negative";
    return false;
  }
  return harvest.IsValid(error);
}

std::string HarvestRunSummary::ToText() const {
  return fmt::format(
      "harvest: {} episodes, success {:.3f}, undamaged {:.3f}, mean cycle time {:.2f} s, {} ticks, "
      "{:.2f} s ({:.1f} episodes/s, {:.0f} ticks/s)",
      episodes, success_rate, undamaged_rate, mean_cycle_time_s, ticks, total_time_s,
      episodes / std::max(total_time_s, 1e-9), ticks / std::max(total_time_s, 1e-9));
}

Json SummarizeEpisodes(const std::vector<EpisodeLog>& logs, const HarvestRunOptions& options) {
  std::vector<const EpisodeLog*> all;
  std::map<std::string, std::vector<const EpisodeLog*>> by_sign, by_band, by_both;
  for (const char* s : {"plus1", "minus1", "zero"}) {
    by_sign[s];
    for (const char* b : {"in_band", "out_of_band"}) by_both[std::string(s) + "/" + b];
  }
  by_band["in_band"];
  by_band["out_of_band"];
  int64_t ticks = 0;
  for (const EpisodeLog& l : logs) {
    all.push_back(&l);
    const std::string s = SignKey(l.start.s_phys);
    const std::string b = l.start.in_band ? "in_band" : "out_of_band";
    by_sign[s].push_back(&l);
    by_band[b].push_back(&l);
    by_both[s + "/" + b].push_back(&l);
    ticks += l.outcome.num_ticks;
  }
  Json sign_json = Json::object(), band_json = Json::object(), both_json = Json::object();
  for (const auto& [k, v] : by_sign) sign_json[k] = GroupStats(v);
  for (const auto& [k, v] : by_band) band_json[k] = GroupStats(v);
  for (const auto& [k, v] : by_both) {
    const size_t slash = k.find('/');
    both_json[k.substr(0, slash)][k.substr(slash + 1)] = GroupStats(v);
  }
  Json overall = GroupStats(all);
  return Json{{"format", "seereach.harvest_summary"},
              {"format_version", 1},
              {"policy", options.policy},
              {"cultivar", logs.empty() ? options.cultivar : logs.front().cultivar},
              {"seed", options.seed},
              {"episodes", static_cast<int>(logs.size())},
              {"ticks", ticks},
              {"start_plan", options.start_plan.empty() ? Json(nullptr) : Json(options.start_plan.string())},
              {"options", options.harvest.ToJson()},
              {"success_rate", overall["success_rate"]},
              {"undamaged_rate", overall["undamaged_rate"]},
              {"mean_cycle_time_s", overall["mean_cycle_time_s"]},
              {"overall", overall},
              {"by_start_sign", sign_json},
              {"by_band", band_json},
              {"by_start_sign_and_band", both_json}};
}

HarvestRunSummary RunHarvest(const HarvestRunOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("harvest: " + error);
  const auto t_start = std::chrono::steady_clock::now();
  const HarvestOptions& ho = options.harvest;

  // Scenes and episode specs, all checked before anything runs.
  std::vector<Scene> scenes;
  std::vector<EpisodeSpec> specs(options.episodes);
  std::vector<int> scene_of(options.episodes);
  std::string cultivar_name = options.cultivar;
  std::optional<SamplePlan> plan;
  if (!options.start_plan.empty()) {
    plan = ReadSamplePlan(options.start_plan);
    const std::string file = options.start_plan.string();
    const SimProvenance prov = OptionsFromProvenance(plan->session_provenance, file, "/session_provenance");
    if (options.cultivar_given && prov.cultivar != options.cultivar) {
      throw InputError(
          Issue{file, "", "/session_provenance/cultivar",
                fmt::format("the plan is for cultivar '{}', not --cultivar '{}': a start plan from another scene",
                            prov.cultivar, options.cultivar)});
    }
    if (plan->target != "cut_zone") {
      throw InputError(Issue{
          file, "", "/target",
          fmt::format("is '{}'; harvest starts aim at the cut zone (labels with target cut_zone)", plan->target)});
    }
    if (plan->samples.empty()) throw InputError(Issue{file, "", "/samples", "the plan has no samples"});
    cultivar_name = prov.cultivar;
    Scene s;
    s.seed = prov.scene.seed;
    s.options = prov.scene;
    scenes.push_back(std::move(s));
  }
  const Cultivar cultivar = LoadCultivar(cultivar_name);
  cultivar_name = cultivar.name;
  const int per_scene = ho.bunches_per_scene * ho.episodes_per_bunch;
  if (!plan) {
    const int num_scenes = (options.episodes + per_scene - 1) / per_scene;
    for (int j = 0; j < num_scenes; ++j) {
      Scene s;
      s.seed = MixSeed(MixSeed(options.seed, kSceneTag), static_cast<uint64_t>(j)) & kJsonSeedMask;
      s.options.num_bunches = ho.bunches_per_scene;
      s.options.seed = s.seed;
      scenes.push_back(std::move(s));
    }
  }
  ParallelFor(static_cast<int>(scenes.size()), options.num_threads,
              [&](int j) { scenes[j].world = std::make_unique<HarvestWorld>(cultivar, scenes[j].options); });

  std::vector<Issue> issues;
  for (int i = 0; i < options.episodes; ++i) {
    EpisodeSpec& spec = specs[i];
    spec.episode_id = i + 1;
    spec.seed = MixSeed(MixSeed(options.seed, kEpisodeTag), static_cast<uint64_t>(i)) & kJsonSeedMask;
    Rng rng(MixSeed(options.seed, kStartTag), static_cast<uint64_t>(i));
    if (plan) {
      const int k = i % static_cast<int>(plan->samples.size());
      const PlannedSample& sample = plan->samples[k];
      const std::string at = fmt::format("/samples/{}", k);
      const HarvestWorld& world = *scenes[0].world;
      scene_of[i] = 0;
      spec.scene_seed = scenes[0].seed;
      int bunch = -1;
      for (const Bunch& b : world.scene().bunches) {
        if (b.instance_id == sample.bunch_instance_id) bunch = b.id;
      }
      if (bunch < 0) {
        issues.push_back(Issue{
            options.start_plan.string(), fmt::format("sample {}", sample.sample_id), at + "/bunch_instance_id",
            fmt::format("no bunch {} in the plan's scene: a start plan from another scene", sample.bunch_instance_id)});
        continue;
      }
      const Eigen::Vector3d cut = world.scene().bunches[bunch].peduncle.cut_point_world;
      if ((cut - sample.target_centre_m).norm() > 1e-6) {
        issues.push_back(
            Issue{options.start_plan.string(), fmt::format("sample {}", sample.sample_id), at + "/target_centre_m",
                  fmt::format("is {:.4f} m from bunch {}'s cut point in the regenerated scene: a start plan "
                              "from another scene",
                              (cut - sample.target_centre_m).norm(), sample.bunch_instance_id)});
        continue;
      }
      spec.target_bunch = bunch;
      spec.start.camera_centre_world = sample.world_from_cam.translation;
      spec.start.plan_sample_id = sample.sample_id;
      const double lo = std::max(ho.start_extension_min_m, MinExtension(spec.start.camera_centre_world, cut, ho));
      spec.start.extension_m = std::min(ho.reach_limit_m, rng.Uniform(lo, std::max(lo, ho.start_extension_max_m)));
      spec.start.heading_offset_rad = rng.Normal(0.0, 0.05);
      try {
        HarvestEpisodeSim check(world, spec, ho);
      } catch (const InputError& e) {
        for (Issue issue : e.issues()) {
          issue.file = options.start_plan.string();
          issue.item = fmt::format("sample {}", sample.sample_id);
          issue.field = at + "/world_from_cam (" + issue.message + ")";
          issues.push_back(issue);
        }
      }
      continue;
    }
    const int j = i / per_scene;
    scene_of[i] = j;
    spec.scene_seed = scenes[j].seed;
    spec.target_bunch = (i % per_scene) / ho.episodes_per_bunch;
    const HarvestWorld& world = *scenes[j].world;
    bool ok = false;
    std::string last_error;
    const bool band = rng.Bernoulli(ho.start_band_fraction);
    for (int attempt = 0; attempt < (band ? kBandStartAttempts : kStartAttempts) && !ok; ++attempt) {
      double d = rng.Uniform(ho.start_distance_min_m, ho.start_distance_max_m);
      const double lateral = rng.Uniform(-ho.start_lateral_max_m, ho.start_lateral_max_m);
      const double height = rng.Uniform(-ho.start_height_max_m, ho.start_height_max_m);
      const double e_draw = rng.Uniform(ho.start_extension_min_m, ho.start_extension_max_m);
      const double heading = rng.Normal(0.0, 0.05);
      const double in_band = rng.Uniform(1.0 - ho.band_eps, 1.0 + ho.band_eps);
      if (band) {
        // The same axis as the offsets give, at a distance inside its band.
        const StartState probe = StartAroundAxis(world, spec.target_bunch, d, lateral, height, e_draw, ho);
        const Eigen::Vector3d cut = world.scene().bunches[spec.target_bunch].peduncle.cut_point_world;
        const Eigen::Vector3d dir = (probe.camera_centre_world - cut).normalized();
        const auto d_star = LateralOnsetDistance(world, spec.target_bunch, dir);
        if (!d_star || in_band * *d_star < ho.start_distance_min_m || in_band * *d_star > ho.start_distance_max_m)
          continue;
        const double scale = in_band * *d_star / d;
        spec.start =
            StartAroundAxis(world, spec.target_bunch, in_band * *d_star, scale * lateral, scale * height, e_draw, ho);
      } else {
        spec.start = StartAroundAxis(world, spec.target_bunch, d, lateral, height, e_draw, ho);
      }
      spec.start.heading_offset_rad = heading;
      try {
        HarvestEpisodeSim check(world, spec, ho);
        ok = true;
      } catch (const InputError& e) {
        last_error = e.issues().front().message;
      }
    }
    if (!ok && band) {
      // No axis of this bunch has a lateral leaf within reach of the band:
      // a start over the range instead.
      for (int attempt = 0; attempt < kStartAttempts && !ok; ++attempt) {
        spec.start = RandomStartAroundAxis(world, spec.target_bunch, ho, &rng);
        try {
          HarvestEpisodeSim check(world, spec, ho);
          ok = true;
        } catch (const InputError& e) {
          last_error = e.issues().front().message;
        }
      }
    }
    if (!ok) {
      throw UsageError(
          fmt::format("harvest: no possible start for episode {} in {} attempts with the start options "
                      "(--start-distance-min-m/--start-distance-max-m ...): {}",
                      i + 1, kStartAttempts, last_error));
    }
  }
  if (!issues.empty()) throw InputError(std::move(issues));

  // Episodes, in parallel, each into its own slot.
  AtomicDirectory out(options.out_dir, options.overwrite);
  std::vector<EpisodeLog> logs(options.episodes);
  std::vector<std::string> lines(options.episodes);
  const std::optional<ReferencePolicy> reference = ReferencePolicyFromName(options.policy);
  Progress progress("harvest", static_cast<size_t>(options.episodes));
  ParallelFor(options.episodes, options.num_threads, [&](int i) {
    std::unique_ptr<HarvestPolicy> policy = reference ? MakeReferencePolicy(*reference, ho) : options.policy_factory();
    logs[i] = RunEpisode(*scenes[scene_of[i]].world, specs[i], ho, policy.get(), cultivar_name);
    Json j = EpisodeLogToJson(logs[i]);
    RequireJsonSchema(j, "harvest_episode.schema.json", "episodes.jsonl");
    lines[i] = j.dump() + "\n";
    progress.Advance();
  });
  progress.Finish();
  std::string jsonl;
  for (const std::string& line : lines) jsonl += line;
  AtomicWriteFile(out.staging() / "episodes.jsonl", jsonl);

  const Json summary = SummarizeEpisodes(logs, options);
  RequireJsonSchema(summary, "harvest_summary.schema.json", "summary.json");
  WriteJsonFile(out.staging() / "summary.json", summary);
  if (options.svg_episodes > 0) {
    fs::create_directories(out.staging() / "trajectories");
    for (int i = 0; i < std::min(options.svg_episodes, options.episodes); ++i) {
      AtomicWriteFile(out.staging() / "trajectories" / fmt::format("episode_{:06d}.svg", i + 1),
                      EpisodeSvg(logs[i], *scenes[scene_of[i]].world, ho));
    }
  }
  out.Commit();

  HarvestRunSummary s;
  s.episodes = options.episodes;
  s.success_rate = summary["success_rate"].get<double>();
  s.undamaged_rate = summary["undamaged_rate"].get<double>();
  s.mean_cycle_time_s = summary["mean_cycle_time_s"].get<double>();
  s.ticks = summary["ticks"].get<int64_t>();
  s.out_dir = options.out_dir;
  s.summary = summary;
  s.total_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  SEEREACH_LOG_INFO("{}", s.ToText());
  return s;
}

}  // namespace seereach::sim
