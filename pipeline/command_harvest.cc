// `seereach harvest`: closed-loop harvest episodes of a reference policy in
// generated rows or from a start plan (sim/harvest.h, docs/harvest.md), or
// of an exported model (`--policy MODEL.srm`, the edge runtime in policy/).

#include <cstdio>
#include <filesystem>

#include "pipeline/commands.h"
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
};

// `--policy MODEL.srm`: the runtime over the exported model, one policy
// object per episode sharing the mapped weights.
void UseExportedModel(const HarvestCommandOptions& opts, sim::HarvestRunOptions* o) {
  std::shared_ptr<const policy::PolicyModel> model;
  try {
    model = policy::PolicyModel::Load(o->policy);
  } catch (const policy::ModelError& e) {
    throw InputError(Issue{e.file(), "model", e.field(), e.message()});
  }
  const policy::ModelConfig& c = model->config();
  if (c.image_width != opts.image_size || c.image_height != opts.image_size) {
    throw InputError(Issue{o->policy, "model", "config/model/image_width",
                           "the model takes " + std::to_string(c.image_width) + "x" + std::to_string(c.image_height) +
                               " images; --image-size is " + std::to_string(opts.image_size)});
  }
  std::string error;
  if (!opts.watchdog.Check(&error)) throw UsageError("--stale-after-s / --pause-after-s: " + error);
  const std::string name = "model:" + std::filesystem::path(o->policy).filename().string();
  const policy::WatchdogOptions watchdog = opts.watchdog;
  o->policy_factory = [model, watchdog, name]() {
    return std::make_unique<policy::RuntimeHarvestPolicy>(model, watchdog, name);
  };
}

}  // namespace

void SetupHarvestCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto opts = std::make_shared<HarvestCommandOptions>();
  auto options = std::make_shared<sim::HarvestRunOptions>();
  CLI::App* sub = app.add_subcommand(
      "harvest", "closed-loop harvest episodes: a quadruped with an arm, eight options, blind cuts, an expert");
  sub->add_option("--policy", options->policy,
                  "always-approach, random, expert, oracle-sign, or an exported model file (MODEL.srm)")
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
  CLI::Option* cultivar = sub->add_option("--cultivar", options->cultivar, "cultivar name or file")->capture_default_str();
  sub->add_option("--start-plan", opts->start_plan,
                  "start the episodes at the samples of a plan of `seereach sample` (its scene, its cultivar)");
  sub->add_flag("--charge-latency", options->harvest.charge_latency,
                "charge the policy's measured compute time in simulated time");
  CLI::Option* slow_latency = sub->add_option("--slow-latency-ms", opts->slow_latency_ms,
                                              "charge this fixed latency for every slow call instead (deterministic)");
  CLI::Option* fast_latency = sub->add_option("--fast-latency-ms", opts->fast_latency_ms,
                                              "charge this fixed latency for every fast call instead (deterministic)");
  sub->add_option("--tick-hz", options->harvest.tick_hz, "control ticks per second (fast callback)")->capture_default_str();
  sub->add_option("--slow-hz", options->harvest.slow_hz, "observations per second (slow callback)")->capture_default_str();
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
  sub->add_option("--svg", options->svg_episodes, "write trajectory pictures of the first N episodes")->capture_default_str();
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
    if (!sim::ReferencePolicyFromName(o.policy)) {
      if (!std::filesystem::is_regular_file(o.policy)) {
        throw UsageError("--policy: '" + o.policy +
                         "' is neither a built-in policy (always-approach, random, expert, oracle-sign) nor a model file");
      }
      UseExportedModel(*opts, &o);
    }
    const sim::HarvestRunSummary summary = sim::RunHarvest(o);
    std::printf("%s\nwrote %s\n", summary.ToText().c_str(), summary.out_dir.string().c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
