// `seereach label SESSION --belief BELIEF_DIR --out LABEL_DIR`: soft sign
// labels (docs/design.md §3) from a belief (labeling/soft_label.h).

#include <cstdio>
#include <memory>

#include "labeling/soft_label.h"
#include "pipeline/commands.h"
#include "pipeline/option_flags.h"

namespace seereach::cli {

void SetupLabelCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  struct Paths {
    std::string session;
    std::string belief;
    std::string out;
    std::string recon;
    bool no_progress = false;
  };
  auto paths = std::make_shared<Paths>();
  CLI::App* sub = app.add_subcommand("label", "soft sign labels (helps / hurts / ambiguous) from a belief");
  sub->footer(
      "Per view x bunch: P+, P-, P0, m = min(P+, P-), the target (P+ - m, P- - m, P0 + 2m), the hard\n"
      "label (argmax, ties to ambiguous), u, entropy, d and the d* band. Writes LABEL_DIR/labels.jsonl,\n"
      "labels.csv and label_summary.json. --inflate-cov recomputes the belief from the reconstruction it\n"
      "was made from (found through belief.json, or --recon). See docs/labels.md.");
  sub->add_option("session", paths->session, "session directory (holds session.json)")->required();
  sub->add_option("--belief", paths->belief, "belief directory (belief.json)")->required();
  sub->add_option("--out", paths->out, "output directory (labels.jsonl, labels.csv, label_summary.json)")->required();
  sub->add_option("--recon", paths->recon,
                  "reconstruction directory for a recomputed belief (default: the one belief.json names)");
  const auto apply = AddOptionFlags(sub, LabelOptionTable());
  sub->add_flag("--no-progress", paths->no_progress, "do not show progress");
  AddGlobalOptions(sub, globals, /*with_seed=*/false);
  *run = [paths, apply, globals]() {
    LabelOptions o;
    apply(&o);
    o.session_dir = paths->session;
    o.belief_dir = paths->belief;
    o.output_dir = paths->out;
    o.recon_dir = paths->recon;
    o.num_threads = ResolveThreads(globals->threads);
    o.show_progress = !paths->no_progress;
    const LabelSummary summary = RunLabel(o);
    std::printf("%s\n", summary.ToText().c_str());
    std::printf("wrote %s\n", summary.labels_file.string().c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
