#include "pipeline/run_stages.h"

#include <algorithm>
#include <fstream>
#include <optional>
#include <sstream>

#include "core/atomic_file.h"
#include "core/error.h"
#include "labeling/audit.h"
#include "labeling/belief.h"
#include "labeling/sample_plan.h"
#include "labeling/soft_label.h"
#include "reconstruction/triangulate.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

template <typename T>
T Opt(const Json& options, const char* key) {
  return options.at(key).get<T>();
}

// ---- triangulate ----

Json TriangulateDefaults() {
  const TriangulateOptions d;
  return Json{{"sigma_px", d.sigma_px_auto ? Json("auto") : Json(d.sigma_px)},
              {"occluded_sigma_scale", d.occluded_sigma_scale},
              {"fuse_depth", d.fuse_depth},
              {"leaf_outline_rays", d.depth_fusion.leaf_outline_rays},
              {"loss", RobustLossName(d.bundle_adjustment.loss)},
              {"loss_scale", d.bundle_adjustment.loss_scale},
              {"refine_poses", d.bundle_adjustment.refine_poses},
              {"create_max_angle_error_deg", d.triangulation.create_max_angle_error_deg},
              {"complete_max_reproj_error_px", d.triangulation.complete_max_reproj_error_px},
              {"min_tri_angle_deg", d.triangulation.min_tri_angle_deg},
              {"high_residual_sigma", d.high_residual_sigma},
              {"association_max_depth_m", d.association.max_depth_m}};
}

Json RunTriangulateStage(const StageContext& c) {
  TriangulateOptions o;
  o.session_dir = c.session_dir;
  o.output_dir = c.output_dir;
  o.seed = c.seed;
  o.num_threads = c.num_threads;
  o.show_progress = false;
  o.sigma_px_auto = c.options.at("sigma_px").is_string();
  if (!o.sigma_px_auto) o.sigma_px = Opt<double>(c.options, "sigma_px");
  o.occluded_sigma_scale = Opt<double>(c.options, "occluded_sigma_scale");
  o.fuse_depth = Opt<bool>(c.options, "fuse_depth");
  o.depth_fusion.leaf_outline_rays = Opt<int>(c.options, "leaf_outline_rays");
  const auto loss = RobustLossFromName(Opt<std::string>(c.options, "loss"));
  if (!loss) throw UsageError("options.triangulate.loss: unknown loss");
  o.bundle_adjustment.loss = *loss;
  o.bundle_adjustment.loss_scale = Opt<double>(c.options, "loss_scale");
  o.bundle_adjustment.refine_poses = Opt<bool>(c.options, "refine_poses");
  o.triangulation.create_max_angle_error_deg = Opt<double>(c.options, "create_max_angle_error_deg");
  o.triangulation.complete_max_reproj_error_px = Opt<double>(c.options, "complete_max_reproj_error_px");
  o.triangulation.min_tri_angle_deg = Opt<double>(c.options, "min_tri_angle_deg");
  o.high_residual_sigma = Opt<double>(c.options, "high_residual_sigma");
  o.association.max_depth_m = Opt<double>(c.options, "association_max_depth_m");
  fs::create_directories(c.output_dir);
  const TriangulateSummary s = RunTriangulate(o);
  return Json{{"views", s.num_views},
              {"tracks", s.num_tracks},
              {"triangulated", s.num_triangulated},
              {"rejected_tracks", s.num_rejected_tracks},
              {"bunches", s.num_bunches},
              {"leaves", s.num_leaves},
              {"rejected_objects", s.num_rejected_objects}};
}

// null in the options: the stage's own default (std::nullopt).
std::optional<double> OptionalNumber(const Json& options, const char* key) {
  if (options.at(key).is_null()) return std::nullopt;
  return options.at(key).get<double>();
}

// ---- belief ----

Json BeliefDefaults() {
  const BeliefOptions d;
  return Json{{"samples", d.num_samples},
              {"target", "auto"},
              {"target_radius_m", nullptr},
              {"inflate_cov", d.inflate_cov},
              {"candidate_sigma", d.candidate_sigma},
              {"partial_leaves", d.partial_leaves},
              {"occluder_model", OccluderModelName(d.occluder_model)},
              {"occluder_fallback", d.occluder_fallback},
              {"v_min", d.visible_fraction_min},
              {"closest_reach_m", d.closest_reach_m},
              {"leaf_clearance_m", d.leaf_clearance_m},
              {"keep_samples", d.keep_samples}};
}

Json RunBeliefStage(const StageContext& c) {
  BeliefOptions o;
  o.session_dir = c.session_dir;
  o.recon_dir = c.input_dirs.at("triangulate");
  o.output_dir = c.output_dir;
  o.seed = c.seed;
  o.num_threads = c.num_threads;
  o.show_progress = false;
  o.num_samples = Opt<int>(c.options, "samples");
  const std::string target = Opt<std::string>(c.options, "target");
  if (target != "auto") {
    o.target = BeliefTargetFromName(target);
    if (!o.target) throw UsageError("options.belief.target: unknown target '" + target + "'");
  }
  o.target_radius_m = OptionalNumber(c.options, "target_radius_m");
  o.inflate_cov = Opt<double>(c.options, "inflate_cov");
  o.candidate_sigma = Opt<double>(c.options, "candidate_sigma");
  o.keep_samples = Opt<bool>(c.options, "keep_samples");
  o.partial_leaves = Opt<bool>(c.options, "partial_leaves");
  const std::string model = Opt<std::string>(c.options, "occluder_model");
  const auto occluder = OccluderModelFromName(model);
  if (!occluder) {
    throw UsageError("options.belief.occluder_model: must be depth_outline, lobed_polygon or disk, not '" + model + "'");
  }
  o.occluder_model = *occluder;
  o.occluder_fallback = Opt<bool>(c.options, "occluder_fallback");
  o.visible_fraction_min = Opt<double>(c.options, "v_min");
  o.closest_reach_m = Opt<double>(c.options, "closest_reach_m");
  o.leaf_clearance_m = Opt<double>(c.options, "leaf_clearance_m");
  const BeliefSummary s = RunBelief(o);
  return Json{{"entries", s.num_entries},
              {"views", s.num_views},
              {"bunches", s.num_bunches},
              {"leaf_evaluations", s.num_leaf_evaluations},
              {"samples_evaluated", s.num_samples_evaluated},
              {"plus", s.plus},
              {"minus", s.minus},
              {"zero", s.zero},
              {"target", s.target}};
}

// ---- label ----

Json LabelDefaults() {
  const LabelOptions d;
  return Json{{"band_eps", d.band_eps}, {"inflate_cov", d.inflate_cov}};
}

Json RunLabelStage(const StageContext& c) {
  LabelOptions o;
  o.session_dir = c.session_dir;
  o.belief_dir = c.input_dirs.at("belief");
  o.recon_dir = c.input_dirs.at("triangulate");
  o.output_dir = c.output_dir;
  o.num_threads = c.num_threads;
  o.show_progress = false;
  o.band_eps = Opt<double>(c.options, "band_eps");
  o.inflate_cov = Opt<double>(c.options, "inflate_cov");
  const LabelSummary s = RunLabel(o);
  return Json{{"labels", s.num_labels}, {"helps", s.helps},     {"hurts", s.hurts},
              {"ambiguous", s.ambiguous}, {"in_band", s.in_band}};
}

// ---- sample ----

Json SampleDefaults() {
  const SamplePlanOptions d;
  return Json{{"strategy", SampleStrategyName(d.strategy)},
              {"band_fraction", d.band_fraction},
              {"band_eps", nullptr},
              {"budget", d.budget},
              {"min_distance_m", nullptr},
              {"max_distance_m", nullptr}};
}

Json RunSampleStage(const StageContext& c) {
  SamplePlanOptions o;
  o.labels_dir = c.input_dirs.at("label");
  o.output_file = c.output_dir / "plan.json";
  o.overwrite = true;
  o.seed = c.seed;
  const std::string strategy = Opt<std::string>(c.options, "strategy");
  const auto parsed = SampleStrategyFromName(strategy);
  if (!parsed) throw UsageError("options.sample.strategy: unknown strategy '" + strategy + "'");
  o.strategy = *parsed;
  o.band_fraction = Opt<double>(c.options, "band_fraction");
  o.band_eps = OptionalNumber(c.options, "band_eps");
  o.budget = Opt<int>(c.options, "budget");
  o.min_distance_m = OptionalNumber(c.options, "min_distance_m");
  o.max_distance_m = OptionalNumber(c.options, "max_distance_m");
  fs::create_directories(c.output_dir);
  const SamplePlanSummary s = RunSamplePlan(o);
  return Json{{"labels", s.num_labels},
              {"bunches", s.num_bunches},
              {"band_bunches", s.num_band_bunches},
              {"samples", s.num_samples},
              {"drawn_from_band", s.num_drawn_from_band},
              {"in_band", s.num_in_band}};
}

std::vector<StageDefinition> MakeSessionStages() {
  std::vector<StageDefinition> stages;
  stages.push_back({"triangulate", {"session"}, TriangulateDefaults(), 3, RunTriangulateStage});
  stages.push_back({"belief", {"session", "triangulate"}, BeliefDefaults(), 2, RunBeliefStage});
  stages.push_back({"label", {"session", "triangulate", "belief"}, LabelDefaults(), 2, RunLabelStage});
  stages.push_back({"sample", {"label"}, SampleDefaults(), 1, RunSampleStage});
  return stages;
}

}  // namespace

const std::vector<StageDefinition>& SessionStages() {
  static const std::vector<StageDefinition> stages = MakeSessionStages();
  return stages;
}

const StageDefinition* FindSessionStage(const std::string& name) {
  for (const StageDefinition& s : SessionStages()) {
    if (s.name == name) return &s;
  }
  return nullptr;
}

}  // namespace seereach

namespace seereach {

bool AuditStageAvailable() { return true; }

Json AuditDefaultOptions() {
  const AuditOptions d;
  return Json{{"calibration_bins", d.num_calibration_bins},
              {"ranked", d.num_ranked},
              {"max_drilldown_bunches", d.max_drilldown_bunches},
              {"crop_size_px", d.crop_size_px}};
}

Json BuildDataset(const DatasetContext& c) {
  fs::create_directories(c.output_dir);
  std::string jsonl;
  std::string csv;
  std::string csv_header;
  bool any_labels = false;
  int num_labels = 0;
  int num_plans = 0;
  Json sessions = Json::array();
  for (const DatasetSession& s : c.sessions) {
    Json entry{{"name", s.name}};
    if (s.stage_dirs.count("label")) {
      any_labels = true;
      const fs::path dir = s.stage_dirs.at("label");
      std::string lines = ReadFileBytes(dir / "labels.jsonl");
      if (!lines.empty() && lines.back() != '\n') lines.push_back('\n');
      const int n = static_cast<int>(std::count(lines.begin(), lines.end(), '\n'));
      jsonl += lines;
      num_labels += n;
      entry["labels"] = n;
      const std::string table = ReadFileBytes(dir / "labels.csv");
      const size_t eol = table.find('\n');
      const std::string header = table.substr(0, eol == std::string::npos ? table.size() : eol + 1);
      if (csv_header.empty()) {
        csv_header = header;
        csv += header;
      } else if (header != csv_header) {
        throw InputError(Issue{(dir / "labels.csv").string(), "session " + s.name, "",
                               "labels.csv columns differ from the other sessions'"});
      }
      if (eol != std::string::npos) csv += table.substr(eol + 1);
    }
    if (s.stage_dirs.count("sample")) {
      const std::string plan = "plans/" + s.name + ".json";
      AtomicWriteFile(c.output_dir / plan, ReadFileBytes(s.stage_dirs.at("sample") / "plan.json"));
      entry["plan"] = plan;
      ++num_plans;
    }
    sessions.push_back(std::move(entry));
  }
  if (any_labels) {
    AtomicWriteFile(c.output_dir / "labels.jsonl", jsonl);
    AtomicWriteFile(c.output_dir / "labels.csv", csv);
  }
  int audited = 0;
  if (!c.audit_options.is_null()) {
    AuditOptions o;
    for (const DatasetSession& s : c.sessions) {
      if (!s.stage_dirs.count("label")) continue;
      AuditInput input;
      input.session_dir = s.session_dir;
      input.labels_dir = s.stage_dirs.at("label");
      if (s.stage_dirs.count("triangulate")) input.recon_dir = s.stage_dirs.at("triangulate");
      if (s.stage_dirs.count("belief")) input.belief_dir = s.stage_dirs.at("belief");
      o.inputs.push_back(std::move(input));
    }
    o.output_dir = c.output_dir / "audit";
    o.overwrite = true;
    o.num_calibration_bins = c.audit_options.at("calibration_bins").get<int>();
    o.num_ranked = c.audit_options.at("ranked").get<int>();
    o.max_drilldown_bunches = c.audit_options.at("max_drilldown_bunches").get<int>();
    o.crop_size_px = c.audit_options.at("crop_size_px").get<int>();
    if (!o.inputs.empty()) {
      RunAudit(o);
      audited = static_cast<int>(o.inputs.size());
    }
  }
  const Json counts{{"sessions", c.sessions.size()},
                    {"rejected", c.rejected.size()},
                    {"labels", num_labels},
                    {"plans", num_plans},
                    {"audited_sessions", audited}};
  WriteJsonFile(c.output_dir / "dataset.json", Json{{"format", "seereach.dataset"},
                                                     {"format_version", 1},
                                                     {"sessions", sessions},
                                                     {"rejected", c.rejected},
                                                     {"counts", counts}});
  return counts;
}

}  // namespace seereach
