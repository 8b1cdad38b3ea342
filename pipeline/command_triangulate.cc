// `seereach triangulate SESSION --out RECON_DIR`: robust triangulation,
// bundle adjustment with pose priors and covariances (reconstruction/triangulate.h).

#include <cstdio>
#include <memory>
#include <string>

#include "pipeline/commands.h"
#include "pipeline/option_flags.h"
#include "reconstruction/triangulate.h"

namespace seereach::cli {

void SetupTriangulateCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  struct Paths {
    std::string session;
    std::string out;
    bool no_progress = false;
  };
  auto paths = std::make_shared<Paths>();
  CLI::App* sub = app.add_subcommand(
      "triangulate", "triangulate keypoint tracks, bundle-adjust with pose priors, write geometry with covariances");
  sub->add_option("session", paths->session, "session directory (holds session.json)")->required();
  sub->add_option("--out", paths->out, "output directory (reconstruction.json, rejects.json)")->required();
  const auto apply = AddOptionFlags(sub, TriangulateOptionTable());
  sub->add_flag("--no-progress", paths->no_progress, "do not show progress");
  AddGlobalOptions(sub, globals, /*with_seed=*/true);
  *run = [paths, apply, globals]() {
    TriangulateOptions o;
    apply(&o);
    o.session_dir = paths->session;
    o.output_dir = paths->out;
    o.seed = globals->seed;
    o.num_threads = ResolveThreads(globals->threads);
    o.show_progress = !paths->no_progress;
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
