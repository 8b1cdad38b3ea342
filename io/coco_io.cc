#include "io/coco_io.h"

#include <algorithm>
#include <cctype>
#include <optional>
#include <set>
#include <tuple>

#include "core/error.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

constexpr int64_t kBunchCategoryId = 1;
constexpr int64_t kLeafCategoryId = 2;

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string Trim(const std::string& s) {
  const size_t b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  const size_t e = s.find_last_not_of(" \t");
  return s.substr(b, e - b + 1);
}

// Keypoint names as annotators type them: "Cut Point", "cut-point", "center".
std::string NormalizeKeypointName(const std::string& name) {
  std::string out = Lower(Trim(name));
  for (char& c : out)
    if (c == ' ' || c == '-') c = '_';
  if (out == "center") out = "centre";
  return out;
}

std::vector<std::string> PathParts(const std::string& path) {
  std::vector<std::string> parts;
  std::string current;
  for (char c : path) {
    if (c == '/' || c == '\\') {
      if (!current.empty() && current != ".") parts.push_back(current);
      current.clear();
    } else {
      current += c;
    }
  }
  if (!current.empty() && current != ".") parts.push_back(current);
  return parts;
}

size_t CommonSuffixLength(const std::vector<std::string>& a, const std::vector<std::string>& b) {
  size_t n = 0;
  while (n < a.size() && n < b.size() && a[a.size() - 1 - n] == b[b.size() - 1 - n]) ++n;
  return n;
}

// "5e4b0f5a-000001.png" -> "000001.png": the prefix Label Studio gives uploads.
std::optional<std::string> StripLabelStudioPrefix(const std::string& basename) {
  if (basename.size() <= 9 || basename[8] != '-') return std::nullopt;
  for (int i = 0; i < 8; ++i) {
    if (!std::isxdigit(static_cast<unsigned char>(basename[i]))) return std::nullopt;
  }
  return basename.substr(9);
}

struct ViewIndex {
  const Session* session;
  std::map<std::string, std::vector<size_t>> by_basename;
  std::vector<std::vector<std::string>> parts;

  explicit ViewIndex(const Session& s) : session(&s) {
    for (size_t i = 0; i < s.views.size(); ++i) {
      parts.push_back(PathParts(s.views[i].image));
      if (!parts.back().empty()) by_basename[parts.back().back()].push_back(i);
    }
  }

  // Views sharing the longest trailing path with `file_parts` (empty: none).
  std::vector<size_t> BestMatches(const std::vector<std::string>& file_parts) const {
    std::vector<size_t> best;
    if (file_parts.empty()) return best;
    const auto it = by_basename.find(file_parts.back());
    if (it == by_basename.end()) return best;
    size_t best_len = 0;
    for (size_t v : it->second) {
      const size_t len = CommonSuffixLength(file_parts, parts[v]);
      if (len > best_len) {
        best_len = len;
        best.clear();
      }
      if (len == best_len) best.push_back(v);
    }
    return best;
  }
};

struct CategoryPlan {
  std::string target;  // "bunch", "leaf" or "ignore"
  // For each output keypoint of the target category: index into this
  // category's keypoints, or -1 when the category lacks it.
  std::vector<int> source_index;
};

std::optional<int64_t> InstanceIdentity(const Json& aj, const std::string& file, const std::string& item,
                                        const std::string& pointer, std::vector<Issue>* issues) {
  if (aj.contains("instance_id")) return aj["instance_id"].get<int64_t>();
  if (aj.contains("track_id")) return aj["track_id"].get<int64_t>();
  if (!aj.contains("attributes") || !aj["attributes"].contains("track_id")) return std::nullopt;
  const Json& t = aj["attributes"]["track_id"];
  if (t.is_number_integer()) return t.get<int64_t>();
  const std::string text = t.get<std::string>();
  try {
    size_t used = 0;
    const int64_t id = std::stoll(text, &used);
    if (used == text.size()) return id;
  } catch (const std::exception&) {
  }
  issues->push_back(Issue{file, item, pointer + "/attributes/track_id", "track_id '" + text + "' is not an integer"});
  return std::nullopt;
}

}  // namespace

bool CocoImportOptions::IsValid(std::string* error) const {
  if (annotations_file.empty()) {
    *error = "--annotations is required";
    return false;
  }
  if (session_dir.empty()) {
    *error = "--session is required";
    return false;
  }
  for (const auto& [from, to] : category_map) {
    if (to != "bunch" && to != "leaf" && to != "ignore") {
      *error = "category map " + from + "=" + to + ": the target must be bunch, leaf or ignore";
      return false;
    }
  }
  return true;
}

std::string CocoImportSummary::ToText() const {
  std::string out =
      "imported " + std::to_string(num_annotations) + " annotations on " + std::to_string(num_images) + " images";
  for (const auto& [name, c] : categories) {
    out += "; " + name + ": " + std::to_string(c.annotations) + " annotations, " + std::to_string(c.instances) +
           " instances";
    if (c.without_identity) out += " (" + std::to_string(c.without_identity) + " without identity)";
  }
  if (num_ignored_annotations) {
    out += "; " + std::to_string(num_ignored_annotations) + " annotations of ignored categories";
  }
  if (!unmatched.empty()) {
    int dropped = 0;
    for (const CocoUnmatchedImage& u : unmatched) dropped += u.num_annotations;
    out += "; skipped " + std::to_string(unmatched.size()) + " images that match no view (" + std::to_string(dropped) +
           " annotations), listed in " + rejects_file.string();
  }
  return out;
}

Annotations ConvertCocoAnnotations(const Json& coco, const std::string& file, const Session& session,
                                   const CocoImportOptions& options, CocoImportSummary* summary_out) {
  CocoImportSummary summary;
  std::vector<Issue> issues;
  std::map<std::string, std::string> category_map;
  for (const auto& [from, to] : options.category_map) category_map[Lower(Trim(from))] = to;

  // ---- images -> views
  const ViewIndex index(session);
  std::map<int64_t, size_t> view_of_image;    // COCO image id -> view index
  std::map<size_t, int64_t> image_of_view;    // the reverse, to catch two images on one view
  std::map<int64_t, size_t> unmatched_index;  // COCO image id -> summary.unmatched index
  const Json& images = coco.at("images");
  for (size_t i = 0; i < images.size(); ++i) {
    const Json& im = images[i];
    const std::string pointer = "/images/" + std::to_string(i);
    const int64_t id = im.at("id").get<int64_t>();
    const std::string file_name = im.at("file_name").get<std::string>();
    const std::string item = "image " + std::to_string(id);
    if (view_of_image.count(id)) {
      issues.push_back(Issue{file, item, pointer + "/id", "duplicate image id"});
      continue;
    }
    std::vector<size_t> matches;
    if (const View* exact = session.FindViewByImage(file_name)) {
      matches.push_back(static_cast<size_t>(exact - session.views.data()));
    } else {
      std::vector<std::string> parts = PathParts(file_name);
      matches = index.BestMatches(parts);
      if (matches.empty() && !parts.empty()) {
        if (auto stripped = StripLabelStudioPrefix(parts.back())) {
          parts.back() = *stripped;
          matches = index.BestMatches(parts);
        }
      }
    }
    if (matches.empty()) {
      const std::string message = "COCO image " + std::to_string(id) + " (file_name " + file_name +
                                  ") matches no view of session " + session.session_id;
      if (options.skip_unmatched) {
        unmatched_index[id] = summary.unmatched.size();
        summary.unmatched.push_back(CocoUnmatchedImage{id, file_name, pointer, message, 0});
      } else {
        issues.push_back(Issue{file, item, pointer + "/file_name",
                               message + " (pass --skip-unmatched to import the other images and list "
                                         "these in a rejects file)"});
      }
      continue;
    }
    if (matches.size() > 1) {
      std::string names;
      for (size_t v : matches) names += (names.empty() ? "" : ", ") + session.views[v].image;
      issues.push_back(
          Issue{file, item, pointer + "/file_name",
                "COCO image " + std::to_string(id) + " (file_name " + file_name + ") matches several views: " + names});
      continue;
    }
    const size_t v = matches.front();
    const View& view = session.views[v];
    if (const auto [it, inserted] = image_of_view.emplace(v, id); !inserted) {
      issues.push_back(Issue{file, item, pointer + "/file_name",
                             "COCO image " + std::to_string(id) + " (file_name " + file_name + ") and COCO image " +
                                 std::to_string(it->second) + " both match view " + std::to_string(view.id) + " (" +
                                 view.image + ")"});
      continue;
    }
    const Camera* cam = session.FindCamera(view.camera_id);
    if (cam && ((im.contains("width") && im["width"].get<int>() != cam->width) ||
                (im.contains("height") && im["height"].get<int>() != cam->height))) {
      issues.push_back(Issue{file, item, pointer,
                             "COCO image " + std::to_string(id) + " (file_name " + file_name + ") is " +
                                 std::to_string(im.value("width", 0)) + "x" + std::to_string(im.value("height", 0)) +
                                 " but view " + std::to_string(view.id) + " (" + view.image + ") is " +
                                 std::to_string(cam->width) + "x" + std::to_string(cam->height)});
      continue;
    }
    view_of_image[id] = v;
  }

  // ---- categories
  Annotations out;
  KeypointCategory bunch{kBunchCategoryId, "bunch", BunchKeypointNames()};
  KeypointCategory leaf{kLeafCategoryId, "leaf", LeafKeypointNames()};
  const Json& categories = coco.at("categories");
  std::map<int64_t, CategoryPlan> plans;
  std::vector<std::pair<size_t, std::vector<std::string>>> normalized_names;
  for (size_t i = 0; i < categories.size(); ++i) {
    const Json& cj = categories[i];
    const std::string pointer = "/categories/" + std::to_string(i);
    const int64_t id = cj.at("id").get<int64_t>();
    const std::string name = cj.at("name").get<std::string>();
    const std::string item = "category " + std::to_string(id);
    if (plans.count(id)) {
      issues.push_back(Issue{file, item, pointer + "/id", "duplicate category id"});
      continue;
    }
    const std::string key = Lower(Trim(name));
    std::string target;
    if (const auto it = category_map.find(key); it != category_map.end()) target = it->second;
    else if (key == "bunch" || key == "leaf") target = key;
    if (target.empty()) {
      issues.push_back(Issue{file, item, pointer + "/name",
                             "unknown category '" + name +
                                 "': seereach takes bunch and leaf; map other names with "
                                 "--category-map '" +
                                 name + "=bunch|leaf|ignore'"});
      continue;
    }
    CategoryPlan plan;
    plan.target = target;
    if (target == "ignore") {
      plans[id] = plan;
      continue;
    }
    KeypointCategory& dest = target == "bunch" ? bunch : leaf;
    const std::vector<std::string>& required = target == "bunch" ? BunchKeypointNames() : LeafKeypointNames();
    std::vector<std::string> names;
    std::map<std::string, int> position;
    bool ok = true;
    const Json& kps = cj.at("keypoints");
    for (size_t k = 0; k < kps.size(); ++k) {
      names.push_back(NormalizeKeypointName(kps[k].get<std::string>()));
      if (!position.emplace(names.back(), static_cast<int>(k)).second) {
        issues.push_back(Issue{file, item, pointer + "/keypoints/" + std::to_string(k),
                               "keypoint name '" + kps[k].get<std::string>() + "' appears twice in category " + name});
        ok = false;
      }
    }
    if (!ok) continue;
    std::string missing;
    int found = 0;
    for (const std::string& r : required) {
      if (position.count(r)) ++found;
      else missing += (missing.empty() ? "" : ", ") + r;
    }
    if (found == 0) {
      std::string all;
      for (const std::string& r : required) all += (all.empty() ? "" : ", ") + r;
      issues.push_back(Issue{file, item, pointer + "/keypoints",
                             "category " + name + " has none of the seereach " + target + " keypoints (" + all + ")"});
      continue;
    }
    if (!missing.empty()) {
      summary.warnings.push_back(file + ": category " + name + " lacks " + target + " keypoints " + missing +
                                 "; they are imported as not labelled (v = 0)");
    }
    // Keypoints seereach does not define are kept, after the seereach ones.
    for (const std::string& n : names) {
      if (std::find(dest.keypoint_names.begin(), dest.keypoint_names.end(), n) == dest.keypoint_names.end()) {
        dest.keypoint_names.push_back(n);
      }
    }
    plans[id] = plan;
    normalized_names.emplace_back(i, std::move(names));
  }
  // Source indices are resolved once every category has added its extra names.
  for (auto& [i, names] : normalized_names) {
    CategoryPlan& plan = plans[categories[i].at("id").get<int64_t>()];
    const KeypointCategory& dest = plan.target == "bunch" ? bunch : leaf;
    for (const std::string& n : dest.keypoint_names) {
      const auto it = std::find(names.begin(), names.end(), n);
      plan.source_index.push_back(it == names.end() ? -1 : static_cast<int>(it - names.begin()));
    }
  }
  out.categories = {bunch, leaf};

  // ---- annotations
  const double shift = options.pixel_origin == PixelOrigin::kCorner ? 0.5 : 0.0;
  const Json& annotations = coco.at("annotations");
  std::set<int64_t> image_ids;
  for (const Json& im : images) image_ids.insert(im.at("id").get<int64_t>());
  std::map<int64_t, const Json*> category_json_by_id;
  for (const Json& c : categories) category_json_by_id.emplace(c.at("id").get<int64_t>(), &c);
  std::set<int64_t> annotation_ids;
  // (view id, category id, instance id) -> annotation id, to catch an instance seen twice.
  std::map<std::tuple<int64_t, int64_t, int64_t>, int64_t> seen;
  std::map<std::string, std::set<int64_t>> instances;
  for (size_t i = 0; i < annotations.size(); ++i) {
    const Json& aj = annotations[i];
    const std::string pointer = "/annotations/" + std::to_string(i);
    const int64_t id = aj.at("id").get<int64_t>();
    const std::string item = "annotation " + std::to_string(id);
    if (!annotation_ids.insert(id).second) {
      issues.push_back(Issue{file, item, pointer + "/id", "duplicate annotation id"});
      continue;
    }
    const int64_t image_id = aj.at("image_id").get<int64_t>();
    const int64_t category_id = aj.at("category_id").get<int64_t>();
    bool ok = true;
    if (!image_ids.count(image_id)) {
      issues.push_back(Issue{file, item, pointer + "/image_id", "unknown image id " + std::to_string(image_id)});
      ok = false;
    }
    const auto category_it = category_json_by_id.find(category_id);
    if (category_it == category_json_by_id.end()) {
      issues.push_back(
          Issue{file, item, pointer + "/category_id", "unknown category id " + std::to_string(category_id)});
      ok = false;
    }
    if (const auto skipped = unmatched_index.find(image_id); skipped != unmatched_index.end()) {
      ++summary.unmatched[skipped->second].num_annotations;
      continue;
    }
    // Images and categories with their own errors were reported above.
    const auto view_it = view_of_image.find(image_id);
    const auto plan_it = plans.find(category_id);
    if (!ok || view_it == view_of_image.end() || plan_it == plans.end()) continue;
    const CategoryPlan& plan = plan_it->second;
    if (plan.target == "ignore") {
      ++summary.num_ignored_annotations;
      continue;
    }
    const Json* category_json = category_it->second;
    const size_t declared = category_json->at("keypoints").size();
    const Json& kps = aj.at("keypoints");
    if (kps.size() != 3 * declared) {
      issues.push_back(Issue{file, item, pointer + "/keypoints",
                             "keypoint count mismatch: category " + category_json->at("name").get<std::string>() +
                                 " declares " + std::to_string(declared) + " keypoints, so " +
                                 std::to_string(3 * declared) + " numbers (x, y, v), found " +
                                 std::to_string(kps.size())});
      continue;
    }
    for (size_t k = 2; k < kps.size(); k += 3) {
      const double v = kps[k].get<double>();
      if (v != 0.0 && v != 1.0 && v != 2.0) {
        issues.push_back(
            Issue{file, item, pointer + "/keypoints/" + std::to_string(k), "COCO visibility must be 0, 1 or 2"});
        ok = false;
      }
    }
    if (!ok) continue;
    const View& view = session.views[view_it->second];
    KeypointAnnotation an;
    an.id = id;
    an.view_id = view.id;
    an.category_id = plan.target == "bunch" ? kBunchCategoryId : kLeafCategoryId;
    for (int src : plan.source_index) {
      Keypoint kp;
      if (src >= 0) kp.visibility = static_cast<int>(kps[3 * src + 2].get<double>());
      if (kp.visibility > 0) {
        kp.x = kps[3 * src].get<double>() - shift;
        kp.y = kps[3 * src + 1].get<double>() - shift;
      }
      an.keypoints.push_back(kp);
    }
    an.instance_id = InstanceIdentity(aj, file, item, pointer, &issues);
    if (an.instance_id) {
      const auto key = std::make_tuple(view.id, an.category_id, *an.instance_id);
      if (const auto [it, inserted] = seen.emplace(key, id); !inserted) {
        issues.push_back(Issue{file, item, pointer,
                               plan.target + " instance " + std::to_string(*an.instance_id) +
                                   " appears twice in view " + std::to_string(view.id) + " (annotations " +
                                   std::to_string(it->second) + " and " + std::to_string(id) + ")"});
        continue;
      }
      instances[plan.target].insert(*an.instance_id);
    }
    if (aj.contains("bbox")) {
      const Json& b = aj["bbox"];
      an.bbox = std::array<double, 4>{b[0].get<double>() - shift, b[1].get<double>() - shift, b[2].get<double>(),
                                      b[3].get<double>()};
    }
    if (aj.contains("score")) an.score = aj["score"].get<double>();
    CocoCategoryCounts& counts = summary.categories[plan.target];
    ++counts.annotations;
    if (!an.instance_id) ++counts.without_identity;
    out.annotations.push_back(std::move(an));
  }
  if (issues.empty() && !summary.unmatched.empty() && view_of_image.empty()) {
    issues.push_back(Issue{file, "", "/images",
                           "none of the " + std::to_string(images.size()) + " COCO images matches a view of session " +
                               session.session_id + "; is this the session the annotations are for?"});
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  for (const auto& [name, ids] : instances) summary.categories[name].instances = static_cast<int>(ids.size());
  summary.num_images = static_cast<int>(view_of_image.size());
  summary.num_annotations = static_cast<int>(out.annotations.size());
  if (summary_out) *summary_out = std::move(summary);
  return out;
}

CocoImportSummary ImportCocoAnnotations(const CocoImportOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("import coco: " + error);
  const std::string file = options.annotations_file.string();
  const Json coco = ReadJsonFile(options.annotations_file);
  std::vector<Issue> issues;
  for (const std::string& p : FindNonFiniteNumbers(coco)) {
    issues.push_back(Issue{file, "", p, "number is NaN or infinite"});
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  if (coco.is_array()) {
    // A COCO *results* file (what detectors and `mmpose`/`pycocotools`
    // evaluation write) is a bare array of annotations with scores.
    const bool results =
        !coco.empty() && coco[0].is_object() && coco[0].contains("image_id") && coco[0].contains("score");
    throw InputError(Issue{file, "", "",
                           std::string("the file is a JSON array") +
                               (results ? " of detections with scores, i.e. a COCO results file" : "") +
                               "; import coco reads a COCO keypoint dataset, one JSON object with \"images\", "
                               "\"annotations\" and \"categories\" (CVAT: export the task as COCO Keypoints "
                               "1.0)"});
  }
  RequireJsonSchema(coco, "annotations.schema.json", file);
  return ImportCocoDocument(coco, file, options, [](Issue*) {});
}

CocoImportSummary ImportCocoDocument(const Json& coco, const std::string& file, const CocoImportOptions& options,
                                     const std::function<void(Issue*)>& locate) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("import: " + error);
  LoadOptions load;
  load.load_annotations = false;  // replaced, so an old broken file must not block the import
  const Session session = LoadSession(options.session_dir, load);
  CocoImportSummary summary;
  Annotations annotations;
  try {
    annotations = ConvertCocoAnnotations(coco, file, session, options, &summary);
  } catch (const InputError& e) {
    std::vector<Issue> issues = e.issues();
    for (Issue& issue : issues) {
      if (issue.file == file) locate(&issue);
    }
    throw InputError(std::move(issues));
  }
  for (CocoUnmatchedImage& u : summary.unmatched) {
    Issue where{file, "", u.pointer, ""};
    locate(&where);
    u.pointer = where.field.empty() ? where.item : where.field;
  }

  // session.json is updated in place, not re-serialised from the model, so
  // every field (ground_truth, covariance form) stays as it was.
  const fs::path session_file = options.session_dir / kSessionFileName;
  Json session_json = ReadJsonFile(session_file);
  session_json["annotations"] = kAnnotationsFileName;
  if (!summary.unmatched.empty()) {
    summary.rejects_file =
        options.rejects_file.empty() ? options.session_dir / kImportRejectsFileName : options.rejects_file;
    Json rejected = Json::array();
    for (const CocoUnmatchedImage& u : summary.unmatched) {
      rejected.push_back(Json{{"image_id", u.image_id},
                              {"file_name", u.file_name},
                              {"pointer", u.pointer},
                              {"reason", "no_matching_view"},
                              {"message", u.message},
                              {"num_annotations", u.num_annotations}});
    }
    WriteJsonFile(summary.rejects_file, Json{{"format", "seereach.import_rejects"},
                                             {"format_version", 1},
                                             {"session_id", session.session_id},
                                             {"annotations_file", file},
                                             {"images", std::move(rejected)}});
  }
  // annotations.json first: until session.json names it, the old state holds.
  WriteJsonFile(options.session_dir / kAnnotationsFileName, AnnotationsToJson(annotations, session));
  WriteJsonFile(session_file, session_json);
  return summary;
}

}  // namespace seereach
