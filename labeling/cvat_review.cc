#include "labeling/cvat_review.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <set>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/json.h"
#include "core/session.h"
#include "io/coco_io.h"
#include "labeling/audit.h"
#include "labeling/soft_label.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

std::string XmlEscape(const std::string& s) {
  std::string out;
  for (const char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string Number(double v) {
  char buf[40];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  return buf;
}

}  // namespace

bool CvatReviewExportOptions::IsValid(std::string* error) const {
  if (session_dir.empty()) *error = "the session directory is required";
  else if (labels_dir.empty()) *error = "--labels is required";
  else if (audit.empty()) *error = "--audit is required";
  else if (output_dir.empty()) *error = "--out is required";
  else if (top < 1) *error = "--top must be at least 1";
  else return true;
  return false;
}

std::string CvatReviewExportSummary::ToText() const {
  return std::to_string(num_labels) + " of the " + std::to_string(num_ranked_in_audit) +
         " ranked labels of the session, " + std::to_string(num_views) + " views, " + std::to_string(num_annotations) +
         " annotations as a CVAT for images 1.1 task";
}

std::string CvatMergeSummary::ToText() const {
  return std::to_string(num_views) + " views reviewed: " + std::to_string(num_annotations_removed) +
         " annotations replaced by " + std::to_string(num_annotations_imported) + "; other views unchanged";
}

std::string CvatReviewXml(const Session& session, const std::vector<int64_t>& views, const std::string& task_name) {
  const Annotations& ann = *session.annotations;
  std::string x =
      "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<annotations>\n  <version>1.1</version>\n  <meta>\n"
      "    <task>\n      <name>" +
      XmlEscape(task_name) + "</name>\n      <size>" + std::to_string(views.size()) +
      "</size>\n      <mode>annotation</mode>\n      <labels>\n";
  for (const KeypointCategory& c : ann.categories) {
    x += "        <label>\n          <name>" + XmlEscape(c.name) +
         "</name>\n          <type>skeleton</type>\n          <attributes>\n            <attribute>\n"
         "              <name>track_id</name>\n              <mutable>False</mutable>\n"
         "              <input_type>number</input_type>\n              <default_value>0</default_value>\n"
         "              <values>0\n1000000000\n1</values>\n            </attribute>\n          </attributes>\n"
         "        </label>\n";
    for (const std::string& k : c.keypoint_names) {
      x += "        <label>\n          <name>" + XmlEscape(k) +
           "</name>\n          <type>points</type>\n          <parent>" + XmlEscape(c.name) +
           "</parent>\n        </label>\n";
    }
  }
  x += "      </labels>\n    </task>\n  </meta>\n";
  for (size_t i = 0; i < views.size(); ++i) {
    const View& v = *session.FindView(views[i]);
    const Camera& cam = *session.FindCamera(v.camera_id);
    x += "  <image id=\"" + std::to_string(i) + "\" name=\"" + XmlEscape(v.image) + "\" width=\"" +
         std::to_string(cam.width) + "\" height=\"" + std::to_string(cam.height) + "\">\n";
    for (const KeypointAnnotation& a : ann.annotations) {
      if (a.view_id != v.id) continue;
      const KeypointCategory& c = *ann.FindCategory(a.category_id);
      x += "    <skeleton label=\"" + XmlEscape(c.name) + "\" source=\"manual\" z_order=\"0\">\n";
      for (size_t k = 0; k < c.keypoint_names.size() && k < a.keypoints.size(); ++k) {
        const Keypoint& p = a.keypoints[k];
        // CVAT's image spans [0, W]: the centre of the top-left pixel is (0.5, 0.5).
        x += "      <points label=\"" + XmlEscape(c.keypoint_names[k]) + "\" source=\"manual\" outside=\"" +
             (p.visibility == 0 ? "1" : "0") + "\" occluded=\"" + (p.visibility == 1 ? "1" : "0") + "\" points=\"" +
             Number(p.x + 0.5) + "," + Number(p.y + 0.5) + "\" z_order=\"0\">\n      </points>\n";
      }
      if (a.instance_id) x += "      <attribute name=\"track_id\">" + std::to_string(*a.instance_id) + "</attribute>\n";
      x += "    </skeleton>\n";
    }
    x += "  </image>\n";
  }
  x += "</annotations>\n";
  return x;
}

CvatReviewExportSummary ExportCvatReview(const CvatReviewExportOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("export cvat: " + error);
  if (!options.overwrite && fs::exists(options.output_dir)) {
    throw UsageError("output " + options.output_dir.string() +
                     " already exists; choose another path or pass --overwrite");
  }
  const Session session = LoadSession(options.session_dir);
  const std::string session_file = (options.session_dir / kSessionFileName).string();
  if (!session.annotations) {
    throw InputError(Issue{session_file, "", "/annotations",
                           "the session has no annotations: there is nothing for annotators to correct"});
  }
  const fs::path audit_file = fs::is_directory(options.audit) ? options.audit / kAuditFileName : options.audit;
  const Json audit = ReadJsonFile(audit_file);
  RequireJsonSchema(audit, "audit.schema.json", audit_file.string());
  const std::vector<SoftLabel> labels = ReadLabels(options.labels_dir);
  std::map<std::pair<int64_t, int64_t>, const SoftLabel*> label_of;
  for (const SoftLabel& l : labels) {
    if (l.session_id == session.session_id) label_of[{l.view_id, l.bunch_instance_id}] = &l;
  }
  const std::string labels_file = (options.labels_dir / kLabelsFileName).string();

  CvatReviewExportSummary summary;
  std::vector<Issue> issues;
  std::vector<int64_t> views;
  Json entries = Json::array();
  const Json& ranked = audit["most_likely_wrong"];
  for (size_t i = 0; i < ranked.size(); ++i) {
    const Json& r = ranked[i];
    if (r["session_id"].get<std::string>() != session.session_id) continue;
    ++summary.num_ranked_in_audit;
    if (summary.num_labels >= options.top) continue;
    const int64_t view_id = r["view_id"].get<int64_t>();
    const int64_t bunch = r["bunch_instance_id"].get<int64_t>();
    const std::string pointer = "/most_likely_wrong/" + std::to_string(i);
    const auto it = label_of.find({view_id, bunch});
    if (it == label_of.end()) {
      issues.push_back(Issue{audit_file.string(), "view " + std::to_string(view_id) + " bunch " + std::to_string(bunch),
                             pointer, "no such label in " + labels_file + ": the audit was made from other labels"});
      continue;
    }
    if (HardLabelName(it->second->hard_label) != r["hard_label"].get<std::string>()) {
      issues.push_back(Issue{audit_file.string(), "view " + std::to_string(view_id) + " bunch " + std::to_string(bunch),
                             pointer + "/hard_label",
                             r["hard_label"].get<std::string>() + " but " + labels_file + " says " +
                                 HardLabelName(it->second->hard_label) + ": the audit was made from other labels"});
      continue;
    }
    if (session.FindView(view_id) == nullptr) {
      issues.push_back(Issue{audit_file.string(), "view " + std::to_string(view_id), pointer + "/view_id",
                             "not a view of session " + session.session_id});
      continue;
    }
    ++summary.num_labels;
    if (std::find(views.begin(), views.end(), view_id) == views.end()) views.push_back(view_id);
    entries.push_back(Json{{"rank", r["rank"]},
                           {"view_id", view_id},
                           {"image", session.FindView(view_id)->image},
                           {"bunch_instance_id", bunch},
                           {"hard_label", r["hard_label"]},
                           {"u", r["u"]},
                           {"label_quality", r["label_quality"]}});
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  if (summary.num_labels == 0) {
    throw InputError(
        Issue{audit_file.string(), "", "/most_likely_wrong", "ranks no label of session " + session.session_id});
  }
  if (summary.num_labels < options.top) {
    summary.warnings.push_back("the audit ranks " + std::to_string(summary.num_ranked_in_audit) +
                               " labels of this session, fewer than --top " + std::to_string(options.top) +
                               " (seereach audit --ranked N ranks more)");
  }
  for (const KeypointAnnotation& a : session.annotations->annotations) {
    summary.num_annotations += std::count(views.begin(), views.end(), a.view_id) > 0;
  }
  summary.num_views = static_cast<int>(views.size());
  for (int64_t id : views) {
    if (!fs::is_regular_file(session.root / session.FindView(id)->image)) {
      issues.push_back(Issue{session_file, "view " + std::to_string(id), "",
                             "image " + session.FindView(id)->image + " is missing"});
    }
  }
  if (!issues.empty()) throw InputError(std::move(issues));

  const Json manifest{{"format", "seereach.cvat_review"}, {"format_version", 1},
                      {"session_id", session.session_id}, {"annotations_file", kCvatReviewXmlFile},
                      {"pixel_origin", "corner"},         {"labels", entries}};
  RequireJsonSchema(manifest, "cvat_review.schema.json", kCvatReviewManifestFile);
  AtomicDirectory dir(options.output_dir, options.overwrite);
  for (int64_t id : views) {
    const std::string& image = session.FindView(id)->image;
    AtomicWriteFile(dir.staging() / image, ReadFileBytes(session.root / image));
  }
  AtomicWriteFile(dir.staging() / kCvatReviewXmlFile,
                  CvatReviewXml(session, views, "seereach review: " + session.session_id));
  WriteJsonFile(dir.staging() / kCvatReviewManifestFile, manifest);
  dir.Commit();
  return summary;
}

CvatMergeSummary MergeCvatAnnotations(const CvatImportOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("import cvat: " + error);
  if (options.coco.skip_unmatched) throw UsageError("import cvat: --merge and --skip-unmatched cannot be combined");
  const std::string file = options.coco.annotations_file.string();
  const CvatConversion conv = ConvertCvatXml(options.coco.annotations_file, options.frame_name_format);
  RequireJsonSchema(conv.coco, "annotations.schema.json", file);
  Session session = LoadSession(options.coco.session_dir);
  Annotations imported;
  try {
    imported = ConvertCocoAnnotations(conv.coco, file, session, options.coco, nullptr);
  } catch (const InputError& e) {
    // Locate the COCO document's pointers as XML lines, as import cvat does.
    std::vector<Issue> issues = e.issues();
    for (Issue& issue : issues) {
      for (const auto& [prefix, lines] : {std::pair{std::string("/images/"), &conv.image_lines},
                                          std::pair{std::string("/annotations/"), &conv.annotation_lines},
                                          std::pair{std::string("/categories/"), &conv.category_lines}}) {
        if (issue.field.rfind(prefix, 0) != 0) continue;
        const size_t index = std::strtoul(issue.field.c_str() + prefix.size(), nullptr, 10);
        if (index >= lines->size()) continue;
        issue.item = "line " + std::to_string((*lines)[index]);
        issue.field.clear();
        break;
      }
    }
    throw InputError(std::move(issues));
  }
  // The views the XML covers: those of its annotations, and every <image>
  // named by a view's image path (one without skeletons clears its view).
  std::set<int64_t> covered;
  for (const KeypointAnnotation& a : imported.annotations) covered.insert(a.view_id);
  std::vector<Issue> issues;
  const Json& images = conv.coco["images"];
  for (size_t i = 0; i < images.size(); ++i) {
    const std::string name = images[i]["file_name"].get<std::string>();
    const View* v = session.FindViewByImage(name);
    if (v != nullptr) {
      covered.insert(v->id);
      continue;
    }
    const int64_t coco_id = images[i]["id"].get<int64_t>();
    const bool has_annotations = std::any_of(conv.coco["annotations"].begin(), conv.coco["annotations"].end(),
                                             [&](const Json& a) { return a["image_id"].get<int64_t>() == coco_id; });
    if (!has_annotations) {
      issues.push_back(Issue{file, "line " + std::to_string(conv.image_lines[i]), "",
                             "image '" + name + "' has no skeletons and is not a view's image path of session " +
                                 session.session_id + ": the merge cannot tell which view it clears"});
    }
  }
  if (!issues.empty()) throw InputError(std::move(issues));

  Annotations merged = session.annotations.value_or(Annotations{});
  if (merged.categories.empty()) merged.categories = imported.categories;
  std::map<int64_t, int64_t> category_id;  // imported id -> merged id, by name
  for (const KeypointCategory& c : imported.categories) {
    const KeypointCategory* m = merged.FindCategory(c.name);
    if (m == nullptr) {
      KeypointCategory added = c;
      added.id = 0;
      for (const KeypointCategory& e : merged.categories) added.id = std::max(added.id, e.id + 1);
      merged.categories.push_back(added);
      m = &merged.categories.back();
    }
    category_id[c.id] = m->id;
  }
  CvatMergeSummary summary;
  summary.num_views = static_cast<int>(covered.size());
  int64_t next_id = 1;
  for (const KeypointAnnotation& a : merged.annotations) next_id = std::max(next_id, a.id + 1);
  const auto before = merged.annotations.size();
  std::erase_if(merged.annotations, [&](const KeypointAnnotation& a) { return covered.count(a.view_id) > 0; });
  summary.num_annotations_removed = static_cast<int>(before - merged.annotations.size());
  for (KeypointAnnotation a : imported.annotations) {
    a.id = next_id++;
    a.category_id = category_id.at(a.category_id);
    merged.annotations.push_back(std::move(a));
    ++summary.num_annotations_imported;
  }
  // Keep the file in view order, each view's annotations in their order.
  std::map<int64_t, size_t> view_position;
  for (size_t i = 0; i < session.views.size(); ++i) view_position[session.views[i].id] = i;
  std::stable_sort(merged.annotations.begin(), merged.annotations.end(),
                   [&](const KeypointAnnotation& a, const KeypointAnnotation& b) {
                     return view_position.at(a.view_id) < view_position.at(b.view_id);
                   });
  session.annotations = std::move(merged);
  SaveSession(session, options.coco.session_dir);
  return summary;
}

}  // namespace seereach
