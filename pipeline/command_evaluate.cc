// `seereach evaluate SESSION --recon RECON_DIR` or
// `seereach evaluate SESSION --colmap-model MODEL_DIR [--colmap-map FILE]`:
// reconstruction accuracy against the simulator's ground truth, for our
// reconstruction or for the points of `colmap point_triangulator` run on
// `seereach export colmap --database` (scripts/colmap-compare).

#include <cstdio>

#include "core/session.h"
#include "io/colmap_io.h"
#include "pipeline/commands.h"
#include "pipeline/evaluate.h"
#include "reconstruction/reconstruction_io.h"

namespace seereach::cli {
namespace {

struct EvaluateCommandOptions {
  std::string session;
  std::string recon;
  std::string colmap_model;
  std::string colmap_map;
  std::string json_out;
  bool match_by_position = false;
  double match_distance_m = 0.05;
};

}  // namespace

void SetupEvaluateCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto o = std::make_shared<EvaluateCommandOptions>();
  CLI::App* sub =
      app.add_subcommand("evaluate", "accuracy of a reconstruction against a simulated session's ground truth");
  sub->add_option("session", o->session, "simulated session directory (has ground_truth.json)")->required();
  CLI::Option* recon =
      sub->add_option("--recon", o->recon, "reconstruction directory written by `seereach triangulate`");
  CLI::Option* colmap_model = sub->add_option(
      "--colmap-model", o->colmap_model,
      "COLMAP model directory (points3D.txt or .bin) triangulated from `seereach export colmap --database`");
  sub->add_option("--colmap-map", o->colmap_map,
                  "keypoint_map.json of that export (default: MODEL_DIR/../keypoint_map.json)")
      ->needs(colmap_model);
  recon->excludes(colmap_model);
  sub->add_option("--json", o->json_out, "also write the report as JSON to this file");
  sub->add_flag("--match-by-position", o->match_by_position,
                "match objects to the truth by position (for sessions associated without identity)");
  sub->add_option("--match-distance", o->match_distance_m, "largest distance for --match-by-position, m")
      ->capture_default_str();
  AddGlobalOptions(sub, globals, /*with_seed=*/false);
  *run = [o]() {
    if (o->recon.empty() == o->colmap_model.empty()) throw UsageError("evaluate: give --recon or --colmap-model");
    const Session session = LoadSession(o->session, LoadOptions{.load_annotations = false});
    if (!session.ground_truth) {
      throw InputError(Issue{(std::filesystem::path(o->session) / kSessionFileName).string(), "", "/ground_truth",
                             "session has no ground truth (only simulated sessions do)"});
    }
    const ReconstructionTruth truth = LoadReconstructionTruth(session.root / *session.ground_truth);
    if (!o->colmap_model.empty()) {
      std::filesystem::path model_dir = std::filesystem::path(o->colmap_model).lexically_normal();
      if (model_dir.filename().empty()) model_dir = model_dir.parent_path();  // "DIR/triangulated/"
      const std::filesystem::path map_file = o->colmap_map.empty() ? model_dir.parent_path() / kColmapKeypointMapFile
                                                                   : std::filesystem::path(o->colmap_map);
      const ColmapKeypointMap map = ReadColmapKeypointMap(map_file);
      if (map.session_id != session.session_id) {
        throw InputError(
            Issue{map_file.string(), "", "/session_id",
                  "keypoint map is of session '" + map.session_id + "', not '" + session.session_id + "'"});
      }
      const ColmapEvaluation evaluation = EvaluateColmapModel(model_dir, map, truth);
      std::printf("%s", evaluation.ToText().c_str());
      if (!o->json_out.empty()) WriteJsonFile(o->json_out, evaluation.ToJson());
      return ExitCode::kSuccess;
    }
    Reconstruction recon = ReadReconstruction(o->recon);
    if (recon.session_id != session.session_id) {
      throw InputError(
          Issue{(std::filesystem::path(o->recon) / kReconstructionFileName).string(), "", "/session_id",
                "reconstruction is of session '" + recon.session_id + "', not '" + session.session_id + "'"});
    }
    std::map<int64_t, Eigen::Matrix3d> bounds;
    std::string bound_note = "objects matched by position: the tracks carry association ids, not the truth's";
    if (o->match_by_position) {
      MatchInstancesToTruth(truth, o->match_distance_m, &recon);
    } else {
      bounds = CutPointCramerRaoBounds(session, recon, truth, MeasurementSigmaPx(session, recon.sigma_px), &bound_note);
    }
    EvaluationReport report = EvaluateReconstruction(recon, truth);
    AddCutPointBounds(bounds, bound_note, &report);
    std::printf("%s", report.ToText().c_str());
    if (!o->json_out.empty()) WriteJsonFile(o->json_out, EvaluationJson(report));
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
