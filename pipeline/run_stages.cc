#include "pipeline/run_stages.h"

#include <algorithm>
#include <fstream>
#include <optional>
#include <sstream>

#include "core/atomic_file.h"
#include "core/error.h"
#include "pipeline/stage_options.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

// ---- triangulate ----

Json RunTriangulateStage(const StageContext& c) {
  TriangulateOptions o;
  TriangulateOptionTable().Apply(c.options, &o);
  o.session_dir = c.session_dir;
  o.output_dir = c.output_dir;
  o.seed = c.seed;
  o.num_threads = c.num_threads;
  o.show_progress = false;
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

// ---- belief ----

Json RunBeliefStage(const StageContext& c) {
  BeliefOptions o;
  BeliefOptionTable().Apply(c.options, &o);
  o.session_dir = c.session_dir;
  o.recon_dir = c.input_dirs.at("triangulate");
  o.output_dir = c.output_dir;
  o.seed = c.seed;
  o.num_threads = c.num_threads;
  o.show_progress = false;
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

Json RunLabelStage(const StageContext& c) {
  LabelOptions o;
  LabelOptionTable().Apply(c.options, &o);
  o.session_dir = c.session_dir;
  o.belief_dir = c.input_dirs.at("belief");
  o.recon_dir = c.input_dirs.at("triangulate");
  o.output_dir = c.output_dir;
  o.num_threads = c.num_threads;
  o.show_progress = false;
  const LabelSummary s = RunLabel(o);
  return Json{{"labels", s.num_labels},
              {"helps", s.helps},
              {"hurts", s.hurts},
              {"ambiguous", s.ambiguous},
              {"in_band", s.in_band}};
}

// ---- sample ----

Json RunSampleStage(const StageContext& c) {
  SamplePlanOptions o;
  SampleOptionTable().Apply(c.options, &o);
  o.labels_dir = c.input_dirs.at("label");
  o.output_file = c.output_dir / "plan.json";
  o.overwrite = true;
  o.seed = c.seed;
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
  stages.push_back({"triangulate", {"session"}, TriangulateOptionTable().Values(), 3, RunTriangulateStage});
  stages.push_back({"belief", {"session", "triangulate"}, BeliefOptionTable().Values(), 2, RunBeliefStage});
  stages.push_back({"label", {"session", "triangulate", "belief"}, LabelOptionTable().Values(), 2, RunLabelStage});
  stages.push_back({"sample", {"label"}, SampleOptionTable().Values(), 1, RunSampleStage});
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

Json AuditDefaultOptions() { return AuditOptionTable().Values(); }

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
    AuditOptionTable().Apply(c.audit_options, &o);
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
