// `seereach belief SESSION --recon RECON_DIR --out BELIEF_DIR`: Monte Carlo
// beliefs over the approach geometry of every view × bunch (labeling/belief.h).

#include <cstdio>
#include <memory>

#include "labeling/belief.h"
#include "pipeline/commands.h"
#include "pipeline/option_flags.h"

namespace seereach::cli {

void SetupBeliefCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  struct Paths {
    std::string session;
    std::string recon;
    std::string out;
    bool no_progress = false;
  };
  auto paths = std::make_shared<Paths>();
  CLI::App* sub = app.add_subcommand(
      "belief", "sample the reconstruction's posterior and evaluate the approach criterion per view x bunch");
  sub->footer(
      "Per view x bunch whose target projects into the view: K draws of (B, r_B, P, r_L) from the\n"
      "reconstruction's Gaussian posterior (joint with the leaf/bunch cross-covariances when the\n"
      "reconstruction has them), each evaluated by the criterion of docs/design.md §2; writes\n"
      "BELIEF_DIR/belief.json (and samples.bin with --keep-samples). See docs/belief.md.");
  sub->add_option("session", paths->session, "session directory (holds session.json)")->required();
  sub->add_option("--recon", paths->recon, "reconstruction directory (reconstruction.json)")->required();
  sub->add_option("--out", paths->out, "output directory (belief.json)")->required();
  const auto apply = AddOptionFlags(sub, BeliefOptionTable());
  sub->add_flag("--no-progress", paths->no_progress, "do not show progress");
  AddGlobalOptions(sub, globals, /*with_seed=*/true);
  *run = [paths, apply, globals]() {
    BeliefOptions o;
    apply(&o);
    o.session_dir = paths->session;
    o.recon_dir = paths->recon;
    o.output_dir = paths->out;
    o.seed = globals->seed;
    o.num_threads = ResolveThreads(globals->threads);
    o.show_progress = !paths->no_progress;
    const BeliefSummary summary = RunBelief(o);
    std::printf("%s\n", summary.ToText().c_str());
    std::printf("wrote %s\n", summary.belief_file.string().c_str());
    if (!summary.samples_file.empty()) std::printf("wrote %s\n", summary.samples_file.string().c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
