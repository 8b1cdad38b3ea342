// `seereach belief SESSION --recon RECON_DIR --out BELIEF_DIR`: Monte Carlo
// beliefs over the approach geometry of every view × bunch (labeling/belief.h).

#include <cstdio>
#include <memory>

#include "labeling/belief.h"
#include "pipeline/commands.h"

namespace seereach::cli {
namespace {

struct BeliefCommandOptions {
  std::string session;
  std::string recon;
  std::string out;
  std::string target;
  double target_radius_m = -1;
  std::string occluder_model = OccluderModelName(BeliefOptions{}.occluder_model);
  bool no_progress = false;
};

}  // namespace

void SetupBeliefCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto opts = std::make_shared<BeliefCommandOptions>();
  auto options = std::make_shared<BeliefOptions>();
  CLI::App* sub = app.add_subcommand(
      "belief", "sample the reconstruction's posterior and evaluate the approach criterion per view x bunch");
  sub->footer(
      "Per view x bunch whose target projects into the view: K draws of (B, r_B, P, r_L) from the\n"
      "reconstruction's Gaussian posterior (joint with the leaf/bunch cross-covariances when the\n"
      "reconstruction has them), each evaluated by the criterion of docs/design.md §2; writes\n"
      "BELIEF_DIR/belief.json (and samples.bin with --keep-samples). See docs/belief.md.");
  sub->add_option("session", opts->session, "session directory (holds session.json)")->required();
  sub->add_option("--recon", opts->recon, "reconstruction directory (reconstruction.json)")->required();
  sub->add_option("--out", opts->out, "output directory (belief.json)")->required();
  sub->add_option("--samples", options->num_samples, "samples K per view x bunch")->capture_default_str();
  sub->add_option("--target", opts->target,
                  "cut_zone or bunch (default: what the session's ground truth names, else cut_zone)");
  sub->add_option("--target-radius-m", opts->target_radius_m,
                  "fixed target radius r_B, metres (default: cut zone from ground truth or 0.012; bunch radius sampled)");
  sub->add_option("--inflate-cov", options->inflate_cov, "multiply every covariance by this (sensitivity)")
      ->capture_default_str();
  sub->add_flag("--partial-leaves,!--no-partial-leaves", options->partial_leaves,
                "also evaluate leaves the reconstruction rejected but whose centre and rim were triangulated "
                "(docs/belief.md)")
      ->capture_default_str();
  sub->add_option("--occluder-model", opts->occluder_model,
                  "how a leaf hides the target: depth_outline (the leaf's outline measured from depth), "
                  "lobed_polygon (the leaf's keypoints in its fitted plane) or disk (the circumscribed disk of the "
                  "criterion); docs/criterion.md")
      ->capture_default_str()
      ->check(CLI::IsMember(OccluderModelNames()));
  sub->add_flag("--occluder-fallback", options->occluder_fallback,
                "polygon models: judge a leaf lacking a depth outline by its lobed polygon, one lacking a keypoint "
                "track or plane by the disk, with a warning recorded (default: an error naming the leaf and the "
                "field)");
  sub->add_option("--v-min", options->visible_fraction_min,
                  "polygon models: the target counts as visible when at least this fraction of it is")
      ->capture_default_str();
  sub->add_option("--closest-reach-m", options->closest_reach_m,
                  "polygon models: the closest camera-to-target distance the arm reaches, m")
      ->capture_default_str();
  sub->add_option("--leaf-clearance-m", options->leaf_clearance_m,
                  "polygon models: the camera stops this far in front of a leaf whose disk its approach line "
                  "crosses, m")
      ->capture_default_str();
  sub->add_flag("--keep-samples", options->keep_samples, "also write every draw to BELIEF_DIR/samples.bin");
  sub->add_flag("--no-progress", opts->no_progress, "do not show progress");
  AddGlobalOptions(sub, globals, /*with_seed=*/true);
  *run = [opts, options, globals, sub]() {
    BeliefOptions o = *options;
    o.session_dir = opts->session;
    o.recon_dir = opts->recon;
    o.output_dir = opts->out;
    o.seed = globals->seed;
    o.num_threads = ResolveThreads(globals->threads);
    o.show_progress = !opts->no_progress;
    if (!opts->target.empty()) {
      o.target = BeliefTargetFromName(opts->target);
      if (!o.target) throw UsageError("--target must be cut_zone or bunch, not '" + opts->target + "'");
    }
    if (sub->count("--target-radius-m") > 0) o.target_radius_m = opts->target_radius_m;
    o.occluder_model = *OccluderModelFromName(opts->occluder_model);
    const BeliefSummary summary = RunBelief(o);
    std::printf("%s\n", summary.ToText().c_str());
    std::printf("wrote %s\n", summary.belief_file.string().c_str());
    if (!summary.samples_file.empty()) std::printf("wrote %s\n", summary.samples_file.string().c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
