// `seereach triangulate SESSION --out RECON_DIR`: robust triangulation,
// bundle adjustment with pose priors and covariances (reconstruction/triangulate.h).

#include <cmath>
#include <cstdio>
#include <string>

#include "reconstruction/triangulate.h"
#include "pipeline/commands.h"

namespace seereach::cli {
namespace {

struct TriangulateCommandOptions {
  std::string session;
  std::string out;
  std::string loss = RobustLossName(BundleAdjustmentOptions{}.loss);
  std::string sigma_px = "auto";
  bool fixed_poses = false;
  bool no_progress = false;
  bool no_depth_fusion = false;
};

double ParseSigmaPx(const std::string& text) {
  size_t used = 0;
  double value = 0;
  try {
    value = std::stod(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || !(value > 0 && std::isfinite(value))) {
    throw UsageError("--sigma-px must be a positive number of pixels or auto, not '" + text + "'");
  }
  return value;
}

}  // namespace

void SetupTriangulateCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto opts = std::make_shared<TriangulateCommandOptions>();
  auto options = std::make_shared<TriangulateOptions>();
  CLI::App* sub = app.add_subcommand(
      "triangulate", "triangulate keypoint tracks, bundle-adjust with pose priors, write geometry with covariances");
  sub->add_option("session", opts->session, "session directory (holds session.json)")->required();
  sub->add_option("--out", opts->out, "output directory (reconstruction.json, rejects.json)")->required();
  sub->add_option("--sigma-px", opts->sigma_px,
                  "keypoint detection noise, pixels (1 sigma), or auto: estimate it per category (bunch, leaf, "
                  "occluded) from the adjustment's residuals and adjust again with it")
      ->capture_default_str();
  sub->add_flag("--no-depth-fusion", opts->no_depth_fusion,
                "do not fit depth maps (PCL) nor write octomap.bt, even when the session has depth and masks");
  sub->add_option("--leaf-outline-rays", options->depth_fusion.leaf_outline_rays,
                  "depth fusion: rays of each leaf's measured outline (the depth_outline occluder model's input; "
                  "0: none)")
      ->capture_default_str();
  sub->add_option("--occluded-sigma-scale", options->occluded_sigma_scale,
                  "use COCO v=1 (occluded) keypoints with sigma-px times this; 0 ignores them")
      ->capture_default_str();
  sub->add_option("--loss", opts->loss, "robust loss: huber, soft_l1, cauchy or none")->capture_default_str();
  sub->add_option("--loss-scale", options->bundle_adjustment.loss_scale, "robust loss scale, in sigmas")
      ->capture_default_str();
  sub->add_option("--create-max-angle-error-deg", options->triangulation.create_max_angle_error_deg,
                  "RANSAC creation threshold, degrees")->capture_default_str();
  sub->add_option("--complete-max-reproj-error-px", options->triangulation.complete_max_reproj_error_px,
                  "inlier threshold on the reprojection error, pixels")->capture_default_str();
  sub->add_option("--complete-max-reproj-error-sigma", options->triangulation.complete_max_reproj_error_sigma,
                  "widen the inlier threshold of an observation with a pose covariance to this many standard "
                  "deviations of its predicted error (0: the fixed threshold only)")->capture_default_str();
  sub->add_option("--min-tri-angle-deg", options->triangulation.min_tri_angle_deg,
                  "minimum triangulation angle, degrees")->capture_default_str();
  sub->add_option("--association-max-depth-m", options->association.max_depth_m,
                  "sessions without instance ids: detections are associated only where their points are at most "
                  "this deep in the views (inf: any depth, every pair of views searched)")
      ->capture_default_str();
  sub->add_flag("--fixed-poses", opts->fixed_poses, "keep every pose fixed, whatever its covariance");
  sub->add_flag("--no-progress", opts->no_progress, "do not show progress");
  AddGlobalOptions(sub, globals, /*with_seed=*/true);
  *run = [opts, options, globals]() {
    TriangulateOptions o = *options;
    o.session_dir = opts->session;
    o.output_dir = opts->out;
    o.seed = globals->seed;
    o.num_threads = ResolveThreads(globals->threads);
    o.show_progress = !opts->no_progress;
    o.fuse_depth = !opts->no_depth_fusion;
    o.sigma_px_auto = opts->sigma_px == "auto";
    if (!o.sigma_px_auto) {
      o.sigma_px = ParseSigmaPx(opts->sigma_px);
    }
    o.bundle_adjustment.refine_poses = !opts->fixed_poses;
    const auto loss = RobustLossFromName(opts->loss);
    if (!loss) throw UsageError("--loss must be huber, soft_l1, cauchy or none, not '" + opts->loss + "'");
    o.bundle_adjustment.loss = *loss;
    const TriangulateSummary summary = RunTriangulate(o);
    std::printf("%s", summary.ToText().c_str());
    std::printf("wrote %s\n", summary.reconstruction_file.string().c_str());
    if (summary.any_rejected()) {
      std::printf("rejected: see %s\n", summary.rejects_file.string().c_str());
      return ExitCode::kRejected;
    }
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
