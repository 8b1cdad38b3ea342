// `seereach sample --labels LABEL_DIR --out PLAN`: boundary-focused (or
// uniform) camera distances along the labels' approach axes
// (labeling/sample_plan.h, docs/sampling.md).

#include <cstdio>

#include "labeling/sample_plan.h"
#include "pipeline/commands.h"

namespace seereach::cli {
namespace {

struct SampleCommandOptions {
  std::string labels;
  std::string out;
  std::string strategy = "boundary";
  double band_eps = 0.1;
  double min_distance_m = 0;
  double max_distance_m = 0;
};

}  // namespace

void SetupSampleCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto opts = std::make_shared<SampleCommandOptions>();
  auto options = std::make_shared<SamplePlanOptions>();
  CLI::App* sub = app.add_subcommand(
      "sample", "plan camera distances for training data: a share of the budget inside the d* band of the labels");
  sub->add_option("--labels", opts->labels, "label directory (labels.jsonl, label_summary.json)")->required();
  sub->add_option("--out", opts->out, "plan file to write (plan.json)")->required();
  sub->add_flag("--overwrite", options->overwrite, "replace --out if it exists");
  sub->add_option("--strategy", opts->strategy,
                  "boundary: --band-fraction of the budget inside (1 ± ε)·d*, the rest over the range; uniform: "
                  "all over the range")
      ->capture_default_str()
      ->check(CLI::IsMember({"boundary", "uniform"}));
  sub->add_option("--band-fraction", options->band_fraction, "F: share of the budget drawn inside the band")
      ->capture_default_str();
  CLI::Option* eps = sub->add_option("--band-eps", opts->band_eps, "ε of the band (default: the labels' band_eps)");
  sub->add_option("--budget", options->budget, "number of planned samples")->capture_default_str();
  CLI::Option* min_d = sub->add_option("--min-distance-m", opts->min_distance_m,
                                       "closest reachable camera-to-target distance (default: the session's closest reach)");
  CLI::Option* max_d = sub->add_option("--max-distance-m", opts->max_distance_m,
                                       "farthest reachable camera-to-target distance (default: the session's farthest standoff)");
  AddGlobalOptions(sub, globals, /*with_seed=*/true);
  *run = [opts, options, globals, eps, min_d, max_d]() {
    SamplePlanOptions o = *options;
    o.labels_dir = opts->labels;
    o.output_file = opts->out;
    o.strategy = *SampleStrategyFromName(opts->strategy);
    o.seed = globals->seed;
    if (eps->count() > 0) o.band_eps = opts->band_eps;
    if (min_d->count() > 0) o.min_distance_m = opts->min_distance_m;
    if (max_d->count() > 0) o.max_distance_m = opts->max_distance_m;
    const SamplePlanSummary summary = RunSamplePlan(o);
    std::printf("%s\nwrote %s\n", summary.ToText().c_str(), summary.plan_file.string().c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
