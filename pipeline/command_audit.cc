// `seereach audit SESSION --labels LABEL_DIR [--recon RECON_DIR]
// [--belief BELIEF_DIR] --out REPORT_DIR`: the label-uncertainty report
// (labeling/audit.h, docs/audit.md).

#include <cstdio>

#include "labeling/audit.h"
#include "pipeline/commands.h"
#include "pipeline/option_flags.h"

namespace seereach::cli {
namespace {

struct AuditCommandOptions {
  std::string session;
  std::string labels;
  std::string recon;
  std::string belief;
  std::string out;
};

}  // namespace

void SetupAuditCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto o = std::make_shared<AuditCommandOptions>();
  CLI::App* sub = app.add_subcommand(
      "audit", "label-uncertainty report: distributions, d vs d*, calibration against the truth, drill-downs");
  sub->add_option("session", o->session, "session directory (holds session.json)")->required();
  sub->add_option("--labels", o->labels, "label directory written by `seereach label`")->required();
  sub->add_option("--recon", o->recon, "reconstruction directory: quality per label, crops with the cut point");
  sub->add_option("--belief", o->belief, "belief directory: leaf regimes and the belief plots of the drill-down");
  sub->add_option("--out", o->out, "report directory (index.html, *.csv, audit.json, crops/)")->required();
  const auto apply = AddOptionFlags(sub, AuditOptionTable());
  AddGlobalOptions(sub, globals, /*with_seed=*/false);
  *run = [o, apply]() {
    AuditOptions opts;
    apply(&opts);
    AuditInput input;
    input.session_dir = o->session;
    input.labels_dir = o->labels;
    if (!o->recon.empty()) input.recon_dir = o->recon;
    if (!o->belief.empty()) input.belief_dir = o->belief;
    opts.inputs.push_back(std::move(input));
    opts.output_dir = o->out;
    const AuditSummary summary = RunAudit(opts);
    std::printf("%s", summary.ToText().c_str());
    std::printf("wrote %s\n", summary.report_file.string().c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
