#include "io/label_studio_io.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <map>

#include "core/error.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

struct Region {
  const Json* json = nullptr;
  std::string pointer;
};

std::string FirstLabel(const Json& value, const char* key) {
  if (!value.contains(key) || !value[key].is_array() || value[key].empty() || !value[key][0].is_string()) return "";
  return value[key][0].get<std::string>();
}

bool FiniteNumber(const Json& j, const char* key) {
  return j.contains(key) && j[key].is_number() && std::isfinite(j[key].get<double>());
}

// The region fields read as strings, when present and of another type.
const char* NonStringField(const Json& region) {
  for (const char* key : {"id", "type", "parentID"}) {
    if (region.contains(key) && !region[key].is_string()) return key;
  }
  return nullptr;
}

}  // namespace

LabelStudioConversion ConvertLabelStudioJson(const Json& tasks, const std::string& file) {
  std::vector<Issue> issues;
  if (!tasks.is_array()) {
    throw InputError(Issue{
        file, "", "",
        "a Label Studio JSON export is an array of tasks; this file holds a JSON " + std::string(tasks.type_name()) +
            (tasks.is_object() && tasks.contains("images") ? " with \"images\": a COCO file (use import coco)" : "")});
  }
  // Categories (rectangle labels) and their keypoint names, in order of appearance.
  std::vector<std::string> category_names;
  std::map<std::string, std::vector<std::string>> keypoint_names;
  struct Task {
    std::string pointer, image;
    std::vector<Region> rectangles, keypoints;
  };
  std::vector<Task> parsed;
  for (size_t t = 0; t < tasks.size(); ++t) {
    const Json& task = tasks[t];
    Task out;
    out.pointer = "/" + std::to_string(t);
    if (!task.is_object() || !task.contains("data") || !task["data"].is_object()) {
      issues.push_back(Issue{file, "task " + std::to_string(t), out.pointer + "/data", "a task needs a data object"});
      continue;
    }
    const Json& data = task["data"];
    if (data.contains("image") && data["image"].is_string()) {
      out.image = data["image"].get<std::string>();
    } else {
      for (auto it = data.begin(); it != data.end() && out.image.empty(); ++it) {
        if (it.value().is_string()) out.image = it.value().get<std::string>();
      }
    }
    if (out.image.empty()) {
      issues.push_back(Issue{file, "task " + std::to_string(t), out.pointer + "/data", "no image in the task's data"});
      continue;
    }
    // The last annotation that was not cancelled.
    const Json* annotation = nullptr;
    std::string annotation_pointer;
    if (task.contains("annotations") && task["annotations"].is_array()) {
      for (size_t a = 0; a < task["annotations"].size(); ++a) {
        const Json& an = task["annotations"][a];
        if (!an.is_object()) continue;
        if (an.contains("was_cancelled") && !an["was_cancelled"].is_boolean()) {
          issues.push_back(Issue{
              file, "task " + std::to_string(t), out.pointer + "/annotations/" + std::to_string(a) + "/was_cancelled",
              std::string("was_cancelled must be true or false, not a ") + an["was_cancelled"].type_name()});
          continue;
        }
        if (an.value("was_cancelled", false)) continue;
        annotation = &an;
        annotation_pointer = out.pointer + "/annotations/" + std::to_string(a);
      }
    }
    if (annotation != nullptr && annotation->contains("result") && (*annotation)["result"].is_array()) {
      const Json& result = (*annotation)["result"];
      for (size_t r = 0; r < result.size(); ++r) {
        const Json& region = result[r];
        const std::string pointer = annotation_pointer + "/result/" + std::to_string(r);
        if (!region.is_object() || !region.contains("value") || !region["value"].is_object()) continue;
        if (const char* key = NonStringField(region)) {
          issues.push_back(Issue{file, "task " + std::to_string(t), pointer + "/" + key,
                                 std::string(key) + " must be a string, not a " + region[key].type_name()});
          continue;
        }
        const std::string type = region.value("type", "");
        if (type == "rectanglelabels") out.rectangles.push_back(Region{&region, pointer});
        else if (type == "keypointlabels") out.keypoints.push_back(Region{&region, pointer});
      }
    }
    parsed.push_back(std::move(out));
  }
  // Region id -> category of each rectangle, and the keypoint names per category.
  for (const Task& task : parsed) {
    std::map<std::string, std::string> category_of;
    for (const Region& r : task.rectangles) {
      const std::string label = FirstLabel((*r.json)["value"], "rectanglelabels");
      if (label.empty()) continue;
      if (std::find(category_names.begin(), category_names.end(), label) == category_names.end()) {
        category_names.push_back(label);
      }
      category_of[r.json->value("id", "")] = label;
    }
    for (const Region& k : task.keypoints) {
      const auto it = category_of.find(k.json->value("parentID", ""));
      const std::string name = FirstLabel((*k.json)["value"], "keypointlabels");
      if (it == category_of.end() || name.empty()) continue;
      std::vector<std::string>& names = keypoint_names[it->second];
      if (std::find(names.begin(), names.end(), name) == names.end()) names.push_back(name);
    }
  }
  LabelStudioConversion out;
  out.coco = Json{{"images", Json::array()}, {"annotations", Json::array()}, {"categories", Json::array()}};
  std::map<std::string, int64_t> category_id;
  for (const std::string& name : category_names) {
    const int64_t id = static_cast<int64_t>(category_id.size()) + 1;
    category_id[name] = id;
    out.coco["categories"].push_back(Json{{"id", id}, {"name", name}, {"keypoints", keypoint_names[name]}});
  }
  for (const Task& task : parsed) {
    const int64_t image_id = static_cast<int64_t>(out.coco["images"].size()) + 1;
    Json image{{"id", image_id}, {"file_name", task.image}};
    std::map<std::string, Json> instance_keypoints;  // rectangle id -> x y v array
    std::map<std::string, const Region*> rectangle_of;
    for (const Region& r : task.rectangles) {
      const std::string label = FirstLabel((*r.json)["value"], "rectanglelabels");
      if (label.empty()) continue;
      const std::string id = r.json->value("id", "");
      rectangle_of[id] = &r;
      instance_keypoints[id] = Json(std::vector<double>(3 * keypoint_names[label].size(), 0.0));
      if (FiniteNumber(*r.json, "original_width") && FiniteNumber(*r.json, "original_height")) {
        image["width"] = static_cast<int>((*r.json)["original_width"].get<double>());
        image["height"] = static_cast<int>((*r.json)["original_height"].get<double>());
      }
    }
    for (const Region& k : task.keypoints) {
      const Json& v = (*k.json)["value"];
      const std::string parent = k.json->value("parentID", "");
      const auto rect = rectangle_of.find(parent);
      if (rect == rectangle_of.end()) {
        issues.push_back(Issue{file, "region " + k.json->value("id", ""), k.pointer + "/parentID",
                               parent.empty()
                                   ? "keypoint without a parent region: draw each instance's keypoints "
                                     "inside (as children of) a rectangle labelled with its category"
                                   : "keypoint parent '" + parent + "' is not a labelled rectangle of this task"});
        continue;
      }
      if (!FiniteNumber(v, "x") || !FiniteNumber(v, "y") || !FiniteNumber(*k.json, "original_width") ||
          !FiniteNumber(*k.json, "original_height")) {
        issues.push_back(Issue{file, "region " + k.json->value("id", ""), k.pointer,
                               "keypoint needs finite value.x, value.y (percent) and original_width, original_height"});
        continue;
      }
      const std::string label = FirstLabel((*rect->second->json)["value"], "rectanglelabels");
      const std::vector<std::string>& names = keypoint_names[label];
      const size_t index =
          static_cast<size_t>(std::find(names.begin(), names.end(), FirstLabel(v, "keypointlabels")) - names.begin());
      if (index >= names.size()) continue;  // unlabelled keypoint region
      Json& kps = instance_keypoints[parent];
      // Percent of the image; the COCO path then applies the pixel origin.
      kps[3 * index] = v["x"].get<double>() / 100.0 * (*k.json)["original_width"].get<double>();
      kps[3 * index + 1] = v["y"].get<double>() / 100.0 * (*k.json)["original_height"].get<double>();
      kps[3 * index + 2] = 2;
    }
    out.coco["images"].push_back(std::move(image));
    out.image_pointers.push_back(task.pointer + "/data");
    for (const Region& r : task.rectangles) {
      const std::string label = FirstLabel((*r.json)["value"], "rectanglelabels");
      if (label.empty()) continue;
      const std::string id = r.json->value("id", "");
      Json a{{"id", static_cast<int64_t>(out.coco["annotations"].size()) + 1},
             {"image_id", image_id},
             {"category_id", category_id.at(label)},
             {"keypoints", instance_keypoints[id]}};
      // Identity from the region's text, when it holds an integer.
      if (r.json->contains("meta") && (*r.json)["meta"].contains("text") && (*r.json)["meta"]["text"].is_array() &&
          !(*r.json)["meta"]["text"].empty() && (*r.json)["meta"]["text"][0].is_string()) {
        a["attributes"] = Json{{"track_id", (*r.json)["meta"]["text"][0].get<std::string>()}};
      }
      out.coco["annotations"].push_back(std::move(a));
      out.annotation_pointers.push_back(r.pointer);
    }
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  return out;
}

CocoImportSummary ImportLabelStudioAnnotations(const CocoImportOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("import label-studio: " + error);
  const std::string file = options.annotations_file.string();
  const Json tasks = ReadJsonFile(options.annotations_file);
  const LabelStudioConversion conv = ConvertLabelStudioJson(tasks, file);
  auto locate = [&](Issue* issue) {
    // Categories are rectangle labels, named in the message.
    if (issue->field.rfind("/categories/", 0) == 0) {
      issue->field.clear();
      return;
    }
    for (const auto& [prefix, pointers] : std::vector<std::pair<std::string, const std::vector<std::string>*>>{
             {"/images/", &conv.image_pointers}, {"/annotations/", &conv.annotation_pointers}}) {
      if (issue->field.rfind(prefix, 0) != 0) continue;
      size_t i = prefix.size(), n = 0;
      bool digits = false;
      while (i < issue->field.size() && std::isdigit(static_cast<unsigned char>(issue->field[i]))) {
        n = n * 10 + static_cast<size_t>(issue->field[i++] - '0');
        digits = true;
      }
      if (!digits || n >= pointers->size()) continue;
      // The COCO ids were made up here; the pointer into the export is real.
      issue->field = (*pointers)[n];
      return;
    }
  };
  return ImportCocoDocument(conv.coco, file, options, locate);
}

}  // namespace seereach
