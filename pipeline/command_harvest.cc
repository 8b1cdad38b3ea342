// `seereach harvest`: closed-loop harvest episodes of a reference policy in
// generated rows or from a start plan (sim/harvest.h, docs/harvest.md), of
// an exported model (`--policy MODEL.srm`, the edge runtime in policy/), or
// of the active-viewpoint baseline over either (`--policy active-viewpoint
// --inner-policy ...`, planner/active_viewpoint.h, docs/planner.md).

#include <cstdio>
#include <filesystem>

#include "core/json.h"
#include "pipeline/commands.h"
#include "planner/active_viewpoint.h"
#include "policy/harvest_adapter.h"
#include "sim/harvest.h"

namespace seereach::cli {
namespace {

struct HarvestCommandOptions {
  std::string out;
  std::string start_plan;
  double slow_latency_ms = 0;
  double fast_latency_ms = 0;
  int image_size = 96;
  policy::WatchdogOptions watchdog;
  std::string inner_policy = "always-approach";
  planner::ActiveViewpointOptions nbv;
};

using PolicyFactory = std::function<std::unique_ptr<sim::HarvestPolicy>()>;

// An exported model file: the runtime over it, one policy object per
// episode sharing the mapped weights.
PolicyFactory ExportedModelFactory(const HarvestCommandOptions& opts, const std::string& path) {
  std::shared_ptr<const policy::PolicyModel> model;
  try {
    model = policy::PolicyModel::Load(path);
  } catch (const policy::ModelError& e) {
    throw InputError(Issue{e.file(), "model", e.field(), e.message()});
  }
  const policy::ModelConfig& c = model->config();
  if (c.image_width != opts.image_size || c.image_height != opts.image_size) {
    throw InputError(Issue{path, "model", "config/model/image_width",
                           "the model takes " + std::to_string(c.image_width) + "x" + std::to_string(c.image_height) +
                               " images; --image-size is " + std::to_string(opts.image_size)});
  }
  std::string error;
  if (!opts.watchdog.IsValid(&error)) throw UsageError("--stale-after-s / --pause-after-s: " + error);
  const std::string name = "model:" + std::filesystem::path(path).filename().string();
  const policy::WatchdogOptions watchdog = opts.watchdog;
  return [model, watchdog, name]() { return std::make_unique<policy::RuntimeHarvestPolicy>(model, watchdog, name); };
}

// `--policy active-viewpoint`: the planner over `--inner-policy` (a
// reference policy or an exported model); every episode's report goes to
// `sink`.
PolicyFactory ActiveViewpointFactory(const HarvestCommandOptions& opts, const sim::HarvestOptions& harvest,
                                     std::shared_ptr<planner::ActiveViewpointReportSink> sink) {
  std::string error;
  if (!opts.nbv.IsValid(&error)) throw UsageError("--nbv-*: " + error);
  PolicyFactory inner;
  if (const auto reference = sim::ReferencePolicyFromName(opts.inner_policy)) {
    inner = [reference, harvest]() { return sim::MakeReferencePolicy(*reference, harvest); };
  } else if (std::filesystem::is_regular_file(opts.inner_policy)) {
    inner = ExportedModelFactory(opts, opts.inner_policy);
  } else {
    throw UsageError("--inner-policy: '" + opts.inner_policy +
                     "' is neither a built-in policy (always-approach, random, expert, oracle-sign) nor a model file");
  }
  const planner::ActiveViewpointOptions nbv = opts.nbv;
  return [inner, nbv, harvest, sink]() { return planner::MakeActiveViewpointPolicy(inner(), nbv, harvest, sink); };
}

}  // namespace

void SetupHarvestCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto opts = std::make_shared<HarvestCommandOptions>();
  auto options = std::make_shared<sim::HarvestRunOptions>();
  CLI::App* sub = app.add_subcommand(
      "harvest", "closed-loop harvest episodes: a quadruped with an arm, eight options, blind cuts, an expert");
  sub->add_option("--policy", options->policy,
                  "always-approach, random, expert, oracle-sign, an exported model file (MODEL.srm), or "
                  "active-viewpoint (the next-best-view planner over --inner-policy; docs/planner.md)")
      ->capture_default_str();
  sub->add_option("--inner-policy", opts->inner_policy,
                  "active-viewpoint: the policy in control while the target is visible (a built-in one or MODEL.srm)")
      ->capture_default_str();
  planner::ActiveViewpointOptions& nbv = opts->nbv;
  sub->add_option("--nbv-voxel-size-m", nbv.voxel_size_m, "active-viewpoint: occupancy voxel edge")
      ->capture_default_str();
  sub->add_option("--nbv-region-radius-m", nbv.target_region_radius_m,
                  "active-viewpoint: unknown voxels within this of the estimated target count as gain")
      ->capture_default_str();
  sub->add_option("--nbv-rays-per-axis", nbv.rays_per_axis,
                  "active-viewpoint: gain rays per candidate = this squared, over the target region")
      ->capture_default_str();
  sub->add_option("--nbv-max-range-m", nbv.ray_max_range_m, "active-viewpoint: gain rays end here")
      ->capture_default_str();
  sub->add_option("--nbv-integration-range-m", nbv.integration_max_range_m,
                  "active-viewpoint: depth readings fused into the map up to this range")
      ->capture_default_str();
  sub->add_option("--nbv-cost-per-m", nbv.cost_per_m,
                  "active-viewpoint: movement cost, voxels per metre of camera travel")
      ->capture_default_str();
  sub->add_option("--nbv-cost-per-rad", nbv.cost_per_rad,
                  "active-viewpoint: movement cost, voxels per radian of wrist turn")
      ->capture_default_str();
  sub->add_option("--nbv-cost-per-s", nbv.cost_per_s,
                  "active-viewpoint: movement cost, voxels per second of the option's restoration time")
      ->capture_default_str();
  sub->add_option("--nbv-min-utility", nbv.min_utility_voxels,
                  "active-viewpoint: a move must beat staying by this many voxels")
      ->capture_default_str();
  sub->add_option("--nbv-max-moves", nbv.max_moves_per_episode, "active-viewpoint: NBV moves per episode at most")
      ->capture_default_str();
  sub->add_option("--nbv-occlusion-radius-m", nbv.occlusion_radius_m,
                  "active-viewpoint: the estimated target's image disk, this radius at its depth")
      ->capture_default_str();
  sub->add_option("--nbv-occlusion-margin-m", nbv.occlusion_margin_m,
                  "active-viewpoint: a reading this much closer than the target is an occluder")
      ->capture_default_str();
  sub->add_option("--nbv-occlusion-fraction", nbv.occlusion_fraction_min,
                  "active-viewpoint: occluded when this share of the disk's readings are occluders")
      ->capture_default_str();
  sub->add_option("--nbv-wrist-yaw-offsets-rad", nbv.wrist_yaw_offsets_rad,
                  "active-viewpoint: wrist yaw candidates, offsets from the current yaw")
      ->capture_default_str();
  sub->add_option("--nbv-wrist-pitch-offsets-rad", nbv.wrist_pitch_offsets_rad,
                  "active-viewpoint: wrist pitch candidates, offsets from the current pitch")
      ->capture_default_str();
  sub->add_option("--nbv-base-offsets-m", nbv.base_offsets_m,
                  "active-viewpoint: base reposition candidates, offsets along the row")
      ->capture_default_str();
  sub->add_option("--nbv-back-off-offsets-m", nbv.back_off_offsets_m,
                  "active-viewpoint: back-off candidates, added camera distances")
      ->capture_default_str();
  sub->add_option("--stale-after-s", opts->watchdog.stale_after_s,
                  "exported model: features older than this -> sign treated as ambiguous (g = 0)")
      ->capture_default_str();
  sub->add_option("--pause-after-s", opts->watchdog.pause_after_s,
                  "exported model: features older than this -> the safe option (pause)")
      ->capture_default_str();
  sub->add_option("--episodes", options->episodes, "number of episodes")->capture_default_str();
  sub->add_option("--out", opts->out, "output directory (episodes.jsonl, summary.json, trajectories/)")->required();
  sub->add_flag("--overwrite", options->overwrite, "replace --out if it exists");
  CLI::Option* cultivar =
      sub->add_option("--cultivar", options->cultivar, "cultivar name or file")->capture_default_str();
  sub->add_option("--start-plan", opts->start_plan,
                  "start the episodes at the samples of a plan of `seereach sample` (its scene, its cultivar)");
  sub->add_flag("--charge-latency", options->harvest.charge_latency,
                "charge the policy's measured compute time in simulated time");
  CLI::Option* slow_latency = sub->add_option("--slow-latency-ms", opts->slow_latency_ms,
                                              "charge this fixed latency for every slow call instead (deterministic)");
  CLI::Option* fast_latency = sub->add_option("--fast-latency-ms", opts->fast_latency_ms,
                                              "charge this fixed latency for every fast call instead (deterministic)");
  sub->add_option("--tick-hz", options->harvest.tick_hz, "control ticks per second (fast callback)")
      ->capture_default_str();
  sub->add_option("--slow-hz", options->harvest.slow_hz, "observations per second (slow callback)")
      ->capture_default_str();
  sub->add_option("--image-size", opts->image_size, "wrist camera image width = height, px")->capture_default_str();
  sub->add_option("--bunches-per-scene", options->harvest.bunches_per_scene, "bunches in each generated row")
      ->capture_default_str();
  sub->add_option("--episodes-per-bunch", options->harvest.episodes_per_bunch,
                  "episodes (different starts) per bunch of a generated row")
      ->capture_default_str();
  sub->add_option("--start-distance-min-m", options->harvest.start_distance_min_m, "closest sampled start distance")
      ->capture_default_str();
  sub->add_option("--start-distance-max-m", options->harvest.start_distance_max_m, "farthest sampled start distance")
      ->capture_default_str();
  sub->add_option("--start-band-fraction", options->harvest.start_band_fraction,
                  "share of sampled starts inside (1 ± 0.1) d* of a lateral leaf (without --start-plan)")
      ->capture_default_str();
  sub->add_option("--expert-budget-s", options->harvest.expert_budget_s,
                  "the expert skips when no plan succeeds within this")
      ->capture_default_str();
  sub->add_option("--expert-cut-margin-m", options->harvest.expert_cut_margin_m,
                  "the expert's shorter approach stops this far inside the cut reach before it cuts")
      ->capture_default_str();
  sub->add_option("--svg", options->svg_episodes, "write trajectory pictures of the first N episodes")
      ->capture_default_str();
  AddGlobalOptions(sub, globals, /*with_seed=*/true);
  *run = [opts, options, globals, cultivar, slow_latency, fast_latency]() {
    sim::HarvestRunOptions o = *options;
    o.out_dir = opts->out;
    o.start_plan = opts->start_plan;
    o.seed = globals->seed;
    o.num_threads = ResolveThreads(globals->threads);
    o.cultivar_given = cultivar->count() > 0;
    o.harvest.image_width = o.harvest.image_height = opts->image_size;
    if (slow_latency->count() > 0) o.harvest.slow_latency_ms = opts->slow_latency_ms;
    if (fast_latency->count() > 0) o.harvest.fast_latency_ms = opts->fast_latency_ms;
    std::shared_ptr<planner::ActiveViewpointReportSink> sink;
    if (o.policy == "active-viewpoint") {
      sink = std::make_shared<planner::ActiveViewpointReportSink>();
      o.policy_factory = ActiveViewpointFactory(*opts, o.harvest, sink);
    } else if (!sim::ReferencePolicyFromName(o.policy)) {
      if (!std::filesystem::is_regular_file(o.policy)) {
        throw UsageError("--policy: '" + o.policy +
                         "' is neither a built-in policy (always-approach, random, expert, oracle-sign, "
                         "active-viewpoint) nor a model file");
      }
      o.policy_factory = ExportedModelFactory(*opts, o.policy);
    }
    const sim::HarvestRunSummary summary = sim::RunHarvest(o);
    std::printf("%s\n", summary.ToText().c_str());
    if (sink) {
      // Written after the run's directory appeared: the planner's reports
      // exist only once every episode has run.
      const auto reports = sink->Reports();
      const Json report = planner::ActiveViewpointRunJson(reports, opts->nbv);
      RequireJsonSchema(report, "active_viewpoint_report.schema.json", "active_viewpoint.json");
      WriteJsonFile(summary.out_dir / "active_viewpoint.json", report);
      std::printf("%s\n", planner::ActiveViewpointRunText(reports).c_str());
    }
    std::printf("wrote %s\n", summary.out_dir.string().c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
