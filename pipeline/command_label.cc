// `seereach label SESSION --belief BELIEF_DIR --out LABEL_DIR`: soft sign
// labels (docs/design.md §3) from a belief (labeling/soft_label.h).

#include <cstdio>
#include <memory>

#include "labeling/leaf_shape.h"
#include "labeling/soft_label.h"
#include "pipeline/commands.h"

namespace seereach::cli {
namespace {

struct LabelCommandOptions {
  std::string session;
  std::string belief;
  std::string out;
  std::string recon;
  bool no_progress = false;
  std::string occluder_model;
};

}  // namespace

void SetupLabelCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto opts = std::make_shared<LabelCommandOptions>();
  auto options = std::make_shared<LabelOptions>();
  CLI::App* sub = app.add_subcommand("label", "soft sign labels (helps / hurts / ambiguous) from a belief");
  sub->footer(
      "Per view x bunch: P+, P-, P0, m = min(P+, P-), the target (P+ - m, P- - m, P0 + 2m), the hard\n"
      "label (argmax, ties to ambiguous), u, entropy, d and the d* band. Writes LABEL_DIR/labels.jsonl,\n"
      "labels.csv and label_summary.json. --inflate-cov recomputes the belief from the reconstruction it\n"
      "was made from (found through belief.json, or --recon). See docs/labels.md.");
  sub->add_option("session", opts->session, "session directory (holds session.json)")->required();
  sub->add_option("--belief", opts->belief, "belief directory (belief.json)")->required();
  sub->add_option("--out", opts->out, "output directory (labels.jsonl, labels.csv, label_summary.json)")
      ->required();
  sub->add_option("--band-eps", options->band_eps, "band half-width: in band when |d - d*| <= eps d*")
      ->capture_default_str();
  sub->add_option("--inflate-cov", options->inflate_cov,
                  "recompute the belief with every covariance times this (sensitivity)")
      ->capture_default_str();
  sub->add_option("--recon", opts->recon,
                  "reconstruction directory for --inflate-cov (default: the one belief.json names)");
  sub->add_option("--occluder-model", opts->occluder_model,
                  "depth_outline, lobed_polygon or disk (default: the belief's); another model than the belief's "
                  "recomputes the belief from its reconstruction")
      ->check(CLI::IsMember(OccluderModelNames()));
  sub->add_flag("--occluder-fallback", options->occluder_fallback,
                "with a recomputed polygon-model belief: leaves lacking a depth outline fall back to the lobed "
                "polygon, those lacking keypoints to the disk, with a warning recorded in label_summary.json");
  sub->add_flag("--no-progress", opts->no_progress, "do not show progress");
  AddGlobalOptions(sub, globals, /*with_seed=*/false);
  *run = [opts, options, globals]() {
    LabelOptions o = *options;
    o.session_dir = opts->session;
    o.belief_dir = opts->belief;
    o.output_dir = opts->out;
    o.recon_dir = opts->recon;
    o.num_threads = ResolveThreads(globals->threads);
    o.show_progress = !opts->no_progress;
    if (!opts->occluder_model.empty()) o.occluder_model = OccluderModelFromName(opts->occluder_model);
    const LabelSummary summary = RunLabel(o);
    std::printf("%s\n", summary.ToText().c_str());
    std::printf("wrote %s\n", summary.labels_file.string().c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
