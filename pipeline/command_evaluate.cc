// `seereach evaluate SESSION --recon RECON_DIR`: reconstruction accuracy
// against the simulator's ground truth.

#include <cstdio>

#include "core/session.h"
#include "pipeline/commands.h"
#include "pipeline/evaluate.h"
#include "reconstruction/reconstruction_io.h"

namespace seereach::cli {
namespace {

struct EvaluateCommandOptions {
  std::string session;
  std::string recon;
  std::string json_out;
  bool match_by_position = false;
  double match_distance_m = 0.05;
};

}  // namespace

void SetupEvaluateCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto o = std::make_shared<EvaluateCommandOptions>();
  CLI::App* sub = app.add_subcommand(
      "evaluate", "accuracy of a reconstruction against a simulated session's ground truth");
  sub->add_option("session", o->session, "simulated session directory (has ground_truth.json)")->required();
  sub->add_option("--recon", o->recon, "reconstruction directory written by `seereach triangulate`")->required();
  sub->add_option("--json", o->json_out, "also write the report as JSON to this file");
  sub->add_flag("--match-by-position", o->match_by_position,
                "match objects to the truth by position (for sessions associated without identity)");
  sub->add_option("--match-distance", o->match_distance_m, "largest distance for --match-by-position, m")
      ->capture_default_str();
  AddGlobalOptions(sub, globals, /*with_seed=*/false);
  *run = [o]() {
    const Session session = LoadSession(o->session, LoadOptions{.load_annotations = false});
    if (!session.ground_truth) {
      throw InputError(Issue{(std::filesystem::path(o->session) / kSessionFileName).string(), "", "/ground_truth",
                             "session has no ground truth (only simulated sessions do)"});
    }
    const ReconstructionTruth truth = LoadReconstructionTruth(session.root / *session.ground_truth);
    Reconstruction recon = ReadReconstruction(o->recon);
    if (recon.session_id != session.session_id) {
      throw InputError(Issue{(std::filesystem::path(o->recon) / kReconstructionFileName).string(), "",
                             "/session_id",
                             "reconstruction is of session '" + recon.session_id + "', not '" +
                                 session.session_id + "'"});
    }
    if (o->match_by_position) MatchInstancesToTruth(truth, o->match_distance_m, &recon);
    const EvaluationReport report = EvaluateReconstruction(recon, truth);
    std::printf("%s", report.ToText().c_str());
    if (!o->json_out.empty()) WriteJsonFile(o->json_out, report.ToJson());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
