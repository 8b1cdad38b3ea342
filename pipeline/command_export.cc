// `seereach export colmap SESSION --out DIR [--database]`: the session's
// cameras, poses and annotated keypoints as a COLMAP text model, or as the
// database + fixed-pose model that `colmap point_triangulator` reads
// (io/colmap_io.h).
// `seereach export model CHECKPOINT --format native [--int8] --out DIR`: a
// trainer checkpoint as the edge runtime's native model file, fp32 or int8
// calibrated on the training dataset's valid split (policy_export/; it runs
// in seereach-torch, pipeline/torch_commands.h).
// `seereach export cvat SESSION --labels L --audit A --top N --out DIR`: the
// audit's most likely wrong labels' views as a CVAT review task (labeling/cvat_review.h).

#include <cstdio>
#include <memory>

#include "core/log.h"
#include "io/colmap_io.h"
#include "labeling/cvat_review.h"
#include "pipeline/commands.h"
#include "pipeline/torch_commands.h"

namespace seereach::cli {
namespace {

struct ExportColmapCommandOptions {
  std::string session, out;
  bool overwrite = false;
  bool database = false;
};

struct ExportCvatCommandOptions {
  std::string session;
  CvatReviewExportOptions options;
  std::string labels, audit, out;
};

}  // namespace

void SetupExportCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  CLI::App* sub = app.add_subcommand(
      "export", "export a session to other tools' formats (COLMAP), or a trained policy for the edge runtime");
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

  auto model_opts = std::make_shared<ExportModelCommandOptions>();
  CLI::App* model = sub->add_subcommand(
      "model", "write a trainer checkpoint as the edge runtime's native model file (DIR/model.srm, fp32 or int8)");
  model
      ->add_option("checkpoint", model_opts->checkpoint,
                   "RUN_DIR (its checkpoints/last), RUN_DIR/checkpoints/<step> or its model/ folder")
      ->required();
  model
      ->add_option("--format", model_opts->format,
                   "native (the runtime's mmap-able file) or onnx (slow.onnx and fast.onnx, libonnx; fp32 only)")
      ->check(CLI::IsMember({"native", "onnx"}));
  model->add_flag("--int8", model_opts->int8,
                  "int8 weights (per output channel) and activation scales calibrated on the valid split of the "
                  "dataset the checkpoint was trained on");
  model->add_option("--calibration-dataset", model_opts->calibration_dataset,
                    "--int8: calibrate on this dataset instead (its config_hash must be the model's)");
  model->add_option("--calibration-split", model_opts->calibration_split,
                    "--int8: its split (default: the run's valid split)");
  model
      ->add_option("--calibration-samples", model_opts->calibration_samples,
                   "--int8: evenly spaced samples of the split to calibrate on")
      ->capture_default_str();
  model->add_option("--out", model_opts->out, "new output directory (created atomically)")->required();
  model->add_flag("--overwrite", model_opts->overwrite, "replace --out if it exists");
  AddGlobalOptions(model, globals, /*with_seed=*/false);
  auto cvat_opts = std::make_shared<ExportCvatCommandOptions>();
  CLI::App* cvat = sub->add_subcommand(
      "cvat",
      "write the views of the audit's N most likely wrong labels as a CVAT for images 1.1 task (annotations.xml, "
      "images, review.json); import the corrected XML back with `import cvat --merge`");
  cvat->add_option("session", cvat_opts->session, "session directory")->required();
  cvat->add_option("--labels", cvat_opts->labels, "LABEL_DIR of `seereach label`")->required();
  cvat->add_option("--audit", cvat_opts->audit, "REPORT_DIR of `seereach audit` (or its audit.json)")->required();
  cvat->add_option("--top", cvat_opts->options.top, "labels taken from the audit's ranking")->capture_default_str();
  cvat->add_option("--out", cvat_opts->out, "new task directory (created atomically)")->required();
  cvat->add_flag("--overwrite", cvat_opts->options.overwrite, "replace --out if it exists");
  AddGlobalOptions(cvat, globals, /*with_seed=*/false);
  // The CLI prints the help of the top-level command; show the subcommands' there.
  sub->footer([colmap, model, cvat]() { return "\n" + colmap->help() + "\n" + model->help() + "\n" + cvat->help(); });

  *run = [opts, model_opts, model, cvat, cvat_opts, globals]() {
    if (cvat->parsed()) {
      CvatReviewExportOptions options = cvat_opts->options;
      options.session_dir = cvat_opts->session;
      options.labels_dir = cvat_opts->labels;
      options.audit = cvat_opts->audit;
      options.output_dir = cvat_opts->out;
      const CvatReviewExportSummary summary = ExportCvatReview(options);
      for (const std::string& w : summary.warnings) SEEREACH_LOG_WARN("{}", w);
      std::printf("%s: %s\n", cvat_opts->out.c_str(), summary.ToText().c_str());
      return ExitCode::kSuccess;
    }
    if (model->parsed()) {
      return globals->torch ? globals->torch->export_model(*model_opts, *globals)
                            : ForwardToTorchExecutable("export model");
    }
    ColmapExportOptions options;
    options.session_dir = opts->session;
    options.output_dir = opts->out;
    options.overwrite = opts->overwrite;
    options.write_database = opts->database;
    const ColmapExportSummary summary = ExportColmapModel(options);
    std::printf("%s: %s\n", opts->out.c_str(), summary.ToText().c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
