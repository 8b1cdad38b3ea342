#include "io/cvat_io.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <optional>
#include <set>

#include <libxml/parser.h>
#include <libxml/tree.h>

#include "core/atomic_file.h"
#include "core/error.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

std::string Name(const xmlNode* n) { return reinterpret_cast<const char*>(n->name); }

bool IsElement(const xmlNode* n, const char* name) {
  return n->type == XML_ELEMENT_NODE && (name == nullptr || Name(n) == name);
}

std::vector<xmlNode*> Children(xmlNode* n, const char* name = nullptr) {
  std::vector<xmlNode*> out;
  for (xmlNode* c = n->children; c != nullptr; c = c->next) {
    if (IsElement(c, name)) out.push_back(c);
  }
  return out;
}

xmlNode* Child(xmlNode* n, const char* name) {
  for (xmlNode* c = n->children; c != nullptr; c = c->next) {
    if (IsElement(c, name)) return c;
  }
  return nullptr;
}

std::optional<std::string> Attr(const xmlNode* n, const char* name) {
  xmlChar* v = xmlGetProp(n, reinterpret_cast<const xmlChar*>(name));
  if (v == nullptr) return std::nullopt;
  std::string s(reinterpret_cast<const char*>(v));
  xmlFree(v);
  return s;
}

std::string Text(const xmlNode* n) {
  if (n == nullptr) return "";
  xmlChar* v = xmlNodeGetContent(n);
  std::string s = v != nullptr ? reinterpret_cast<const char*>(v) : "";
  xmlFree(v);
  const size_t b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t\r\n") - b + 1);
}

int Line(const xmlNode* n) { return static_cast<int>(xmlGetLineNo(n)); }

std::string LineItem(const xmlNode* n) { return "line " + std::to_string(Line(n)); }

bool ParseNumber(const std::string& text, double* out) {
  const char* end = text.data() + text.size();
  const auto r = std::from_chars(text.data(), end, *out);
  return r.ec == std::errc() && r.ptr == end && std::isfinite(*out);
}

bool ParseInteger(const std::string& text, int64_t* out) {
  const char* end = text.data() + text.size();
  const auto r = std::from_chars(text.data(), end, *out);
  return r.ec == std::errc() && r.ptr == end;
}

// CVAT's booleans are "0"/"1" (and "true"/"false" in some versions).
bool Flag(const xmlNode* n, const char* name) {
  const std::optional<std::string> v = Attr(n, name);
  return v && (*v == "1" || *v == "true" || *v == "True");
}

struct SkeletonLabel {
  std::string name;
  int64_t category_id = 0;
  std::vector<std::string> keypoints;  // child point labels, in <meta> order
};

class Converter {
 public:
  Converter(std::string file, std::string frame_format)
      : file_(std::move(file)), frame_format_(std::move(frame_format)) {}

  CvatConversion Run(xmlNode* root) {
    if (!IsElement(root, "annotations")) {
      Fail(root, "the root element is <" + Name(root) + ">, not <annotations>: not a CVAT XML file");
      Throw();
    }
    const std::string version = Text(Child(root, "version"));
    if (version != "1.1") {
      Fail(root, "CVAT XML version '" + version + "'; seereach reads version 1.1 (CVAT for images / for video)");
      Throw();
    }
    ReadLabels(root);
    out_.coco = Json{{"images", Json::array()}, {"annotations", Json::array()}, {"categories", Json::array()}};
    std::vector<const SkeletonLabel*> by_id(skeletons_.size());
    for (const auto& [name, label] : skeletons_) by_id[label.category_id - 1] = &label;
    for (const SkeletonLabel* label : by_id) {
      out_.coco["categories"].push_back(
          Json{{"id", label->category_id}, {"name", label->name}, {"keypoints", label->keypoints}});
      out_.category_lines.push_back(label_lines_.at(label->name));
    }

    for (xmlNode* n : Children(root)) {
      if (IsElement(n, "image")) ReadImage(n);
      else if (IsElement(n, "track")) ReadTrack(n);
    }
    if (!issues_.empty()) Throw();
    return std::move(out_);
  }

 private:
  void Fail(const xmlNode* n, const std::string& message) {
    issues_.push_back(Issue{file_, n != nullptr ? LineItem(n) : "", "", message});
  }
  [[noreturn]] void Throw() { throw InputError(std::move(issues_)); }

  void ReadLabels(xmlNode* root) {
    xmlNode* meta = Child(root, "meta");
    if (meta == nullptr) {
      Fail(root, "no <meta> element: the labels (and so the skeletons' keypoint names) are missing");
      Throw();
    }
    struct LabelInfo {
      std::string name, type, parent;
      xmlNode* node;
    };
    std::vector<LabelInfo> labels;
    for (xmlNode* holder : Children(meta)) {  // <task>, <project> or <job>
      xmlNode* list = Child(holder, "labels");
      if (list == nullptr) continue;
      for (xmlNode* l : Children(list, "label")) {
        labels.push_back(LabelInfo{Text(Child(l, "name")), Text(Child(l, "type")), Text(Child(l, "parent")), l});
      }
    }
    for (const LabelInfo& l : labels) {
      if (l.type != "skeleton" || skeletons_.count(l.name)) continue;
      SkeletonLabel s;
      s.name = l.name;
      s.category_id = static_cast<int64_t>(skeletons_.size()) + 1;
      for (const LabelInfo& c : labels) {
        if (c.parent == l.name) s.keypoints.push_back(c.name);
      }
      if (s.keypoints.empty()) Fail(l.node, "skeleton label '" + l.name + "' has no point labels (<parent>)");
      label_lines_[l.name] = Line(l.node);
      skeletons_[l.name] = std::move(s);
    }
    if (skeletons_.empty()) {
      std::string names;
      for (const LabelInfo& l : labels) {
        if (!l.parent.empty()) continue;
        names += (names.empty() ? "" : ", ") + l.name + " (" + (l.type.empty() ? "any" : l.type) + ")";
      }
      Fail(meta,
           "no skeleton labels: seereach imports keypoint instances as CVAT skeletons (a skeleton label "
           "whose point labels are the keypoint names); this file's labels are " +
               (names.empty() ? std::string("none") : names));
      Throw();
    }
    if (!issues_.empty()) Throw();
  }

  // One keypoint of a skeleton: x y v from a <points> element.
  bool ReadPoint(const xmlNode* p, const SkeletonLabel& label, Json* keypoints) {
    const std::string name = Attr(p, "label").value_or("");
    const auto it = std::find(label.keypoints.begin(), label.keypoints.end(), name);
    if (it == label.keypoints.end()) {
      Fail(p, "point label '" + name + "' is not a point of skeleton '" + label.name + "'");
      return false;
    }
    const size_t k = static_cast<size_t>(it - label.keypoints.begin());
    if (Flag(p, "outside")) return true;  // not visible in this frame: v = 0
    const std::string xy = Attr(p, "points").value_or("");
    const size_t comma = xy.find(',');
    double x = 0, y = 0;
    if (comma == std::string::npos || !ParseNumber(xy.substr(0, comma), &x) || !ParseNumber(xy.substr(comma + 1), &y)) {
      Fail(p, "point '" + name + "': points=\"" + xy + "\" is not one x,y pair of finite numbers");
      return false;
    }
    (*keypoints)[3 * k] = x;
    (*keypoints)[3 * k + 1] = y;
    (*keypoints)[3 * k + 2] = Flag(p, "occluded") ? 1 : 2;
    return true;
  }

  const SkeletonLabel* SkeletonOf(const xmlNode* n) {
    const std::string label = Attr(n, "label").value_or("");
    const auto it = skeletons_.find(label);
    if (it == skeletons_.end()) {
      Fail(n, "skeleton label '" + label + "' is not a skeleton label of <meta>");
      return nullptr;
    }
    return &it->second;
  }

  int64_t AddImage(const std::string& file_name, const xmlNode* n, std::optional<int> width,
                   std::optional<int> height) {
    const int64_t id = static_cast<int64_t>(out_.coco["images"].size()) + 1;
    Json im{{"id", id}, {"file_name", file_name}};
    if (width) im["width"] = *width;
    if (height) im["height"] = *height;
    out_.coco["images"].push_back(std::move(im));
    out_.image_lines.push_back(Line(n));
    return id;
  }

  void AddAnnotation(int64_t image_id, const SkeletonLabel& label, Json keypoints, Json extra, const xmlNode* n) {
    Json a{{"id", static_cast<int64_t>(out_.coco["annotations"].size()) + 1},
           {"image_id", image_id},
           {"category_id", label.category_id},
           {"keypoints", std::move(keypoints)}};
    for (auto it = extra.begin(); it != extra.end(); ++it) a[it.key()] = it.value();
    out_.coco["annotations"].push_back(std::move(a));
    out_.annotation_lines.push_back(Line(n));
  }

  std::optional<int> IntAttr(const xmlNode* n, const char* name) {
    const std::optional<std::string> v = Attr(n, name);
    int64_t i = 0;
    if (!v) return std::nullopt;
    if (!ParseInteger(*v, &i) || i < 1 || i > 65535) {
      Fail(n, std::string(name) + "=\"" + *v + "\" is not an integer in [1, 65535]");
      return std::nullopt;
    }
    return static_cast<int>(i);
  }

  void ReadImage(xmlNode* image) {
    const std::optional<std::string> name = Attr(image, "name");
    if (!name || name->empty()) {
      Fail(image, "<image> without a name");
      return;
    }
    const int64_t image_id = AddImage(*name, image, IntAttr(image, "width"), IntAttr(image, "height"));
    for (xmlNode* shape : Children(image)) {
      if (IsElement(shape, "points")) {
        ++out_.num_skipped_points;
        continue;
      }
      if (!IsElement(shape, "skeleton")) {
        if (!IsElement(shape, "tag")) ++out_.num_skipped_shapes;
        continue;
      }
      const SkeletonLabel* label = SkeletonOf(shape);
      if (label == nullptr) continue;
      Json keypoints = Json(std::vector<double>(3 * label->keypoints.size(), 0.0));
      bool ok = true;
      for (xmlNode* p : Children(shape, "points")) ok &= ReadPoint(p, *label, &keypoints);
      if (!ok) continue;
      // Identity from an attribute annotators add (CVAT for images drops track ids).
      Json attributes = Json::object();
      for (xmlNode* a : Children(shape, "attribute")) {
        const std::string key = Attr(a, "name").value_or("");
        if (key == "track_id" || (key == "instance_id" && !attributes.contains("track_id"))) {
          attributes["track_id"] = Text(a);
        }
      }
      Json extra = Json::object();
      if (!attributes.empty()) extra["attributes"] = std::move(attributes);
      AddAnnotation(image_id, *label, std::move(keypoints), std::move(extra), shape);
    }
  }

  int64_t FrameImage(int64_t frame, const xmlNode* n) {
    if (const auto it = frame_images_.find(frame); it != frame_images_.end()) return it->second;
    char buf[512];
    std::snprintf(buf, sizeof buf, frame_format_.c_str(), static_cast<int>(frame));
    const int64_t id = AddImage(buf, n, std::nullopt, std::nullopt);
    frame_images_[frame] = id;
    return id;
  }

  void ReadTrack(xmlNode* track) {
    const std::string label_name = Attr(track, "label").value_or("");
    if (!skeletons_.count(label_name)) {
      for (xmlNode* shape : Children(track)) {
        if (IsElement(shape, "points")) ++out_.num_skipped_points;
        else ++out_.num_skipped_shapes;
      }
      return;
    }
    const SkeletonLabel& label = skeletons_.at(label_name);
    int64_t track_id = 0;
    if (!ParseInteger(Attr(track, "id").value_or(""), &track_id)) {
      Fail(track, "<track> id=\"" + Attr(track, "id").value_or("") + "\" is not an integer");
      return;
    }
    // frame -> <points> of each point track.
    std::vector<std::map<int64_t, xmlNode*>> point_tracks;
    for (xmlNode* sub : Children(track, "track")) {
      std::map<int64_t, xmlNode*> frames;
      for (xmlNode* p : Children(sub, "points")) {
        int64_t f = 0;
        if (!ParseInteger(Attr(p, "frame").value_or(""), &f)) {
          Fail(p, "frame=\"" + Attr(p, "frame").value_or("") + "\" is not an integer");
          continue;
        }
        // The point track's label names the keypoint; copy it onto the shape.
        xmlSetProp(p, reinterpret_cast<const xmlChar*>("label"),
                   reinterpret_cast<const xmlChar*>(Attr(sub, "label").value_or("").c_str()));
        frames[f] = p;
      }
      point_tracks.push_back(std::move(frames));
    }
    for (xmlNode* s : Children(track, "skeleton")) {
      int64_t frame = 0;
      if (!ParseInteger(Attr(s, "frame").value_or(""), &frame) || frame < 0) {
        Fail(s, "frame=\"" + Attr(s, "frame").value_or("") + "\" is not a frame number");
        continue;
      }
      if (Flag(s, "outside")) continue;  // the instance left the view
      Json keypoints = Json(std::vector<double>(3 * label.keypoints.size(), 0.0));
      bool ok = true;
      for (const auto& frames : point_tracks) {
        const auto it = frames.find(frame);
        if (it != frames.end()) ok &= ReadPoint(it->second, label, &keypoints);
      }
      if (!ok) continue;
      AddAnnotation(FrameImage(frame, s), label, std::move(keypoints), Json{{"track_id", track_id}}, s);
    }
  }

  std::string file_;
  std::string frame_format_;
  std::map<std::string, SkeletonLabel> skeletons_;
  std::map<std::string, int> label_lines_;
  std::map<int64_t, int64_t> frame_images_;
  CvatConversion out_;
  std::vector<Issue> issues_;
};

struct DocDeleter {
  void operator()(xmlDoc* d) const { xmlFreeDoc(d); }
};
struct ContextDeleter {
  void operator()(xmlParserCtxt* c) const { xmlFreeParserCtxt(c); }
};

// "/images/3/file_name" -> 3 when the pointer is under `prefix`.
std::optional<size_t> PointerIndex(const std::string& pointer, const std::string& prefix) {
  if (pointer.rfind(prefix, 0) != 0) return std::nullopt;
  size_t i = prefix.size(), n = 0;
  if (i >= pointer.size() || !std::isdigit(static_cast<unsigned char>(pointer[i]))) return std::nullopt;
  while (i < pointer.size() && std::isdigit(static_cast<unsigned char>(pointer[i]))) n = n * 10 + (pointer[i++] - '0');
  return n;
}

void ReplaceAll(std::string* s, const std::string& from, const std::string& to) {
  for (size_t p = s->find(from); p != std::string::npos; p = s->find(from, p + to.size()))
    s->replace(p, from.size(), to);
}

}  // namespace

bool CvatImportOptions::IsValid(std::string* error) const {
  if (!coco.IsValid(error)) return false;
  // Exactly one integer conversion, so a bad format cannot read past the frame number.
  int conversions = 0;
  for (size_t i = 0; i < frame_name_format.size(); ++i) {
    if (frame_name_format[i] != '%') continue;
    if (i + 1 < frame_name_format.size() && frame_name_format[i + 1] == '%') {
      ++i;
      continue;
    }
    size_t j = i + 1;
    while (j < frame_name_format.size() && (std::isdigit(static_cast<unsigned char>(frame_name_format[j])))) ++j;
    if (j >= frame_name_format.size() || frame_name_format[j] != 'd') {
      *error = "--frame-name-format must hold one %d (optionally %0Nd), e.g. frame_%06d.png";
      return false;
    }
    ++conversions;
    i = j;
  }
  if (conversions != 1) {
    *error = "--frame-name-format must hold exactly one %d, e.g. frame_%06d.png";
    return false;
  }
  return true;
}

CvatConversion ConvertCvatXml(const fs::path& path, const std::string& frame_name_format) {
  const std::string file = path.string();
  const std::string bytes = ReadFileBytes(path);
  std::unique_ptr<xmlParserCtxt, ContextDeleter> ctxt(xmlNewParserCtxt());
  if (!ctxt) throw std::runtime_error("libxml2: out of memory");
  // The first error is the one to report (later ones follow from it); the
  // handler also keeps libxml2 from printing to stderr.
  struct FirstError {
    std::string message;
    int line = 0;
  } first;
  xmlSetStructuredErrorFunc(&first, [](void* user, xmlErrorPtr e) {
    auto* f = static_cast<FirstError*>(user);
    if (e == nullptr || e->level < XML_ERR_ERROR || !f->message.empty()) return;
    f->message = e->message != nullptr ? e->message : "unknown error";
    f->line = e->line;
  });
  // No network, no external entities or DTDs (the defaults), big line numbers.
  std::unique_ptr<xmlDoc, DocDeleter> doc(xmlCtxtReadMemory(ctxt.get(), bytes.data(), static_cast<int>(bytes.size()),
                                                            file.c_str(), nullptr,
                                                            XML_PARSE_NONET | XML_PARSE_BIG_LINES));
  xmlSetStructuredErrorFunc(nullptr, nullptr);
  if (!doc || !first.message.empty()) {
    std::string message = first.message.empty() ? "unknown error" : first.message;
    while (!message.empty() && (message.back() == '\n' || message.back() == ' ')) message.pop_back();
    throw InputError(
        Issue{file, first.line > 0 ? "line " + std::to_string(first.line) : "", "", "not well-formed XML: " + message});
  }
  return Converter(file, frame_name_format).Run(xmlDocGetRootElement(doc.get()));
}

CocoImportSummary ImportCvatAnnotations(const CvatImportOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("import cvat: " + error);
  const std::string file = options.coco.annotations_file.string();
  const CvatConversion conv = ConvertCvatXml(options.coco.annotations_file, options.frame_name_format);
  auto locate = [&](Issue* issue) {
    const std::vector<std::pair<std::string, const std::vector<int>*>> tables = {
        {"/images/", &conv.image_lines},
        {"/annotations/", &conv.annotation_lines},
        {"/categories/", &conv.category_lines}};
    for (const auto& [prefix, lines] : tables) {
      const std::optional<size_t> index = PointerIndex(issue->field, prefix);
      if (!index || *index >= lines->size()) continue;
      // The COCO ids were made up here; the XML line is what the user can find.
      std::string message = issue->message;
      ReplaceAll(&message, "COCO image ", "image ");
      const std::string what = prefix == "/images/" ? "image" : prefix == "/annotations/" ? "skeleton" : "label";
      issue->message = what + " element: " + message;
      issue->item = "line " + std::to_string((*lines)[*index]);
      issue->field.clear();
      return;
    }
  };
  CocoImportSummary summary = ImportCocoDocument(conv.coco, file, options.coco, locate);
  if (conv.num_skipped_points > 0) {
    summary.warnings.push_back(file + ": " + std::to_string(conv.num_skipped_points) +
                               " <points> shapes outside skeletons were not imported (seereach imports keypoint "
                               "instances as CVAT skeletons)");
  }
  if (conv.num_skipped_shapes > 0) {
    summary.warnings.push_back(file + ": " + std::to_string(conv.num_skipped_shapes) +
                               " boxes, polygons, polylines and other non-keypoint shapes were skipped");
  }
  return summary;
}

}  // namespace seereach
