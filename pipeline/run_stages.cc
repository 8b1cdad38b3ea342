#include "pipeline/run_stages.h"

#include <algorithm>
#include <fstream>
#include <sstream>

#include "core/atomic_file.h"
#include "core/error.h"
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
  return Json{{"sigma_px", d.sigma_px},
              {"occluded_sigma_scale", d.occluded_sigma_scale},
              {"fuse_depth", d.fuse_depth},
              {"loss", "huber"},
              {"loss_scale", d.bundle_adjustment.loss_scale},
              {"refine_poses", d.bundle_adjustment.refine_poses},
              {"create_max_angle_error_deg", d.triangulation.create_max_angle_error_deg},
              {"complete_max_reproj_error_px", d.triangulation.complete_max_reproj_error_px},
              {"min_tri_angle_deg", d.triangulation.min_tri_angle_deg},
              {"high_residual_sigma", d.high_residual_sigma}};
}

Json RunTriangulateStage(const StageContext& c) {
  TriangulateOptions o;
  o.session_dir = c.session_dir;
  o.output_dir = c.output_dir;
  o.seed = c.seed;
  o.num_threads = c.num_threads;
  o.show_progress = false;
  o.sigma_px = Opt<double>(c.options, "sigma_px");
  o.occluded_sigma_scale = Opt<double>(c.options, "occluded_sigma_scale");
  o.fuse_depth = Opt<bool>(c.options, "fuse_depth");
  const auto loss = RobustLossFromName(Opt<std::string>(c.options, "loss"));
  if (!loss) throw UsageError("options.triangulate.loss: unknown loss");
  o.bundle_adjustment.loss = *loss;
  o.bundle_adjustment.loss_scale = Opt<double>(c.options, "loss_scale");
  o.bundle_adjustment.refine_poses = Opt<bool>(c.options, "refine_poses");
  o.triangulation.create_max_angle_error_deg = Opt<double>(c.options, "create_max_angle_error_deg");
  o.triangulation.complete_max_reproj_error_px = Opt<double>(c.options, "complete_max_reproj_error_px");
  o.triangulation.min_tri_angle_deg = Opt<double>(c.options, "min_tri_angle_deg");
  o.high_residual_sigma = Opt<double>(c.options, "high_residual_sigma");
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

std::vector<StageDefinition> MakeSessionStages() {
  std::vector<StageDefinition> stages;
  stages.push_back({"triangulate", {"session"}, TriangulateDefaults(), 1, RunTriangulateStage});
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

bool AuditStageAvailable() { return false; }

Json AuditDefaultOptions() { return Json::object(); }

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
  const Json counts{{"sessions", c.sessions.size()},
                    {"rejected", c.rejected.size()},
                    {"labels", num_labels},
                    {"plans", num_plans}};
  WriteJsonFile(c.output_dir / "dataset.json", Json{{"format", "seereach.dataset"},
                                                     {"format_version", 1},
                                                     {"sessions", sessions},
                                                     {"rejected", c.rejected},
                                                     {"counts", counts}});
  return counts;
}

}  // namespace seereach
