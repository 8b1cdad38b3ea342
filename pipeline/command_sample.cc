// `seereach sample --labels LABEL_DIR --out PLAN`: boundary-focused (or
// uniform) camera distances along the labels' approach axes
// (labeling/sample_plan.h, docs/sampling.md).

#include <cstdio>

#include "labeling/sample_plan.h"
#include "pipeline/commands.h"
#include "pipeline/option_flags.h"

namespace seereach::cli {

void SetupSampleCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  struct Paths {
    std::string labels;
    std::string out;
    bool overwrite = false;
  };
  auto paths = std::make_shared<Paths>();
  CLI::App* sub = app.add_subcommand(
      "sample", "plan camera distances for training data: a share of the budget inside the d* band of the labels");
  sub->add_option("--labels", paths->labels, "label directory (labels.jsonl, label_summary.json)")->required();
  sub->add_option("--out", paths->out, "plan file to write (plan.json)")->required();
  sub->add_flag("--overwrite", paths->overwrite, "replace --out if it exists");
  const auto apply = AddOptionFlags(sub, SampleOptionTable());
  AddGlobalOptions(sub, globals, /*with_seed=*/true);
  *run = [paths, apply, globals]() {
    SamplePlanOptions o;
    apply(&o);
    o.labels_dir = paths->labels;
    o.output_file = paths->out;
    o.overwrite = paths->overwrite;
    o.seed = globals->seed;
    const SamplePlanSummary summary = RunSamplePlan(o);
    std::printf("%s\nwrote %s\n", summary.ToText().c_str(), summary.plan_file.string().c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
