// `seereach export colmap SESSION --out DIR [--database]`: the session's
// cameras, poses and annotated keypoints as a COLMAP text model, or as the
// database + fixed-pose model that `colmap point_triangulator` reads
// (core/colmap_io.h).

#include <cstdio>
#include <memory>

#include "core/colmap_io.h"
#include "pipeline/commands.h"

namespace seereach::cli {
namespace {

struct ExportColmapCommandOptions {
  std::string session, out;
  bool overwrite = false;
  bool database = false;
};

}  // namespace

void SetupExportCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  CLI::App* sub = app.add_subcommand("export", "export a session to other tools' formats (COLMAP)");
  sub->require_subcommand(1);
  auto opts = std::make_shared<ExportColmapCommandOptions>();
  CLI::App* colmap = sub->add_subcommand(
      "colmap", "write cameras.txt, images.txt (with annotated keypoints) and an empty points3D.txt");
  colmap->add_option("session", opts->session, "session directory")->required();
  colmap->add_option("--out", opts->out, "new COLMAP model directory (created atomically)")->required();
  colmap->add_flag("--overwrite", opts->overwrite, "replace --out if it exists");
  colmap->add_flag("--database", opts->database,
                   "write the inputs of `colmap point_triangulator` instead: database.db (keypoints, "
                   "matches by instance identity), keypoint_map.json and sparse/ with empty POINTS2D lines");
  AddGlobalOptions(colmap, globals, /*with_seed=*/false);
  // The CLI prints the help of the top-level command; show the subcommand's there.
  sub->footer([colmap]() { return "\n" + colmap->help(); });

  *run = [opts]() {
    ColmapExportOptions options;
    options.session_dir = opts->session;
    options.output_dir = opts->out;
    options.overwrite = opts->overwrite;
    options.write_database = opts->database;
    const ColmapExportSummary summary = ExportColmapModel(options);
    std::printf("%s: %s\n", opts->out.c_str(), summary.ToString().c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
