// `seereach audit SESSION --labels LABEL_DIR [--recon RECON_DIR]
// [--belief BELIEF_DIR] --out REPORT_DIR`: the label-uncertainty report
// (labeling/audit.h, docs/audit.md).

#include <cstdio>

#include "core/session.h"
#include "labeling/audit.h"
#include "pipeline/commands.h"
#include "pipeline/evaluate.h"
#include "pipeline/option_flags.h"
#include "reconstruction/reconstruction_io.h"

namespace seereach::cli {
namespace {

struct AuditCommandOptions {
  std::string session;
  std::string labels;
  std::string recon;
  std::string belief;
  std::string out;
  bool match_by_position = false;
  double match_distance_m = 0.05;
};

// Label bunch ids (association track ids) -> the simulator's instance ids,
// by nearest cut point, as `seereach evaluate --match-by-position` does.
std::map<int64_t, int64_t> MatchBunchesByPosition(const std::filesystem::path& session_dir,
                                                  const std::filesystem::path& recon_dir, double max_distance_m) {
  const Session session = LoadSession(session_dir, LoadOptions{.load_annotations = false});
  if (!session.ground_truth) {
    throw InputError(Issue{(session_dir / kSessionFileName).string(), "", "/ground_truth",
                           "--match-by-position needs a session with ground truth"});
  }
  const ReconstructionTruth truth = LoadReconstructionTruth(session.root / *session.ground_truth);
  Reconstruction recon = ReadReconstruction(recon_dir);
  std::vector<int64_t> before;
  for (const BunchGeometry& b : recon.bunches) before.push_back(b.instance_id);
  MatchInstancesToTruth(truth, max_distance_m, &recon);
  std::map<int64_t, int64_t> truth_id;
  for (size_t i = 0; i < before.size(); ++i) truth_id[before[i]] = recon.bunches[i].instance_id;
  return truth_id;
}

}  // namespace

void SetupAuditCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto o = std::make_shared<AuditCommandOptions>();
  CLI::App* sub = app.add_subcommand(
      "audit", "label-uncertainty report: distributions, d vs d*, calibration against the truth, drill-downs");
  sub->add_option("session", o->session, "session directory (holds session.json)")->required();
  sub->add_option("--labels", o->labels, "label directory written by `seereach label`")->required();
  sub->add_option("--recon", o->recon, "reconstruction directory: quality per label, crops with the cut point");
  sub->add_option("--belief", o->belief, "belief directory: leaf regimes and the belief plots of the drill-down");
  sub->add_option("--out", o->out, "report directory (index.html, *.csv, audit.json, crops/)")->required();
  sub->add_flag("--match-by-position", o->match_by_position,
                "match bunches to the ground truth by cut point position (sessions associated without identity; "
                "needs --recon)");
  sub->add_option("--match-distance", o->match_distance_m, "largest distance for --match-by-position, m")
      ->capture_default_str();
  const auto apply = AddOptionFlags(sub, AuditOptionTable());
  AddGlobalOptions(sub, globals, /*with_seed=*/false);
  *run = [o, apply]() {
    AuditOptions opts;
    apply(&opts);
    AuditInput input;
    input.session_dir = o->session;
    input.labels_dir = o->labels;
    if (!o->recon.empty()) input.recon_dir = o->recon;
    if (!o->belief.empty()) input.belief_dir = o->belief;
    if (o->match_by_position) {
      if (!input.recon_dir) throw UsageError("--match-by-position needs --recon");
      input.truth_bunch_id = MatchBunchesByPosition(input.session_dir, *input.recon_dir, o->match_distance_m);
    }
    opts.inputs.push_back(std::move(input));
    opts.output_dir = o->out;
    const AuditSummary summary = RunAudit(opts);
    std::printf("%s", summary.ToText().c_str());
    std::printf("wrote %s\n", summary.report_file.string().c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
