#include "core/session.h"

#include <cmath>
#include <numbers>
#include <set>

#include "core/atomic_file.h"
#include "core/pose_json.h"
#include "core/quaternion.h"

namespace fs = std::filesystem;

namespace seereach {

std::string CameraModelName(CameraModelType type) {
  switch (type) {
    case CameraModelType::kPinhole: return "PINHOLE";
    case CameraModelType::kOpenCV: return "OPENCV";
    case CameraModelType::kOpenCVFisheye: return "OPENCV_FISHEYE";
    case CameraModelType::kFov: return "FOV";
  }
  return "UNKNOWN";
}

std::optional<CameraModelType> CameraModelFromName(const std::string& name) {
  for (CameraModelType type :
       {CameraModelType::kPinhole, CameraModelType::kOpenCV, CameraModelType::kOpenCVFisheye, CameraModelType::kFov}) {
    if (name == CameraModelName(type)) return type;
  }
  return std::nullopt;
}

std::vector<std::string> DistortionCoefficientNames(CameraModelType type) {
  switch (type) {
    case CameraModelType::kPinhole: return {};
    case CameraModelType::kOpenCV: return {"k1", "k2", "p1", "p2", "k3"};
    case CameraModelType::kOpenCVFisheye: return {"k1", "k2", "k3", "k4"};
    case CameraModelType::kFov: return {"omega"};
  }
  return {};
}

Pose Pose::Inverse() const {
  Pose out;
  out.rotation = rotation.conjugate();
  out.translation = -(out.rotation * translation);
  return out;
}

Pose Pose::operator*(const Pose& other) const {
  Pose out;
  out.rotation = rotation * other.rotation;
  out.translation = rotation * other.translation + translation;
  return out;
}

const char* ObjectCategoryName(ObjectCategory category) {
  return category == ObjectCategory::kBunch ? "bunch" : "leaf";
}

std::optional<ObjectCategory> ObjectCategoryFromName(std::string_view name) {
  for (ObjectCategory c : kObjectCategories) {
    if (name == ObjectCategoryName(c)) return c;
  }
  return std::nullopt;
}

void to_json(Json& j, ObjectCategory category) { j = ObjectCategoryName(category); }

void from_json(const Json& j, ObjectCategory& category) {
  const std::optional<ObjectCategory> c = j.is_string() ? ObjectCategoryFromName(j.get<std::string>()) : std::nullopt;
  if (!c) throw InputError(Issue{"", "", "", "category " + j.dump() + " is neither \"bunch\" nor \"leaf\""});
  category = *c;
}

const std::vector<std::string>& KeypointNames(ObjectCategory category) {
  return category == ObjectCategory::kBunch ? BunchKeypointNames() : LeafKeypointNames();
}

const std::vector<std::string>& BunchKeypointNames() {
  static const std::vector<std::string> kNames = {"cut_point",  "peduncle_top", "centre",   "rim_top",
                                                  "rim_bottom", "rim_left",     "rim_right"};
  return kNames;
}

const std::vector<std::string>& LeafKeypointNames() {
  static const std::vector<std::string> kNames = {"centre", "tip", "base", "left", "right"};
  return kNames;
}

const KeypointCategory* Annotations::FindCategory(int64_t id) const {
  for (const auto& c : categories)
    if (c.id == id) return &c;
  return nullptr;
}

const KeypointCategory* Annotations::FindCategory(const std::string& name) const {
  for (const auto& c : categories)
    if (c.name == name) return &c;
  return nullptr;
}

const Camera* Session::FindCamera(int64_t id) const {
  for (const auto& c : cameras)
    if (c.id == id) return &c;
  return nullptr;
}

const View* Session::FindView(int64_t id) const {
  for (const auto& v : views)
    if (v.id == id) return &v;
  return nullptr;
}

const View* Session::FindViewByImage(const std::string& image) const {
  for (const auto& v : views)
    if (v.image == image) return &v;
  return nullptr;
}

// ---------------------------------------------------------------- to JSON

namespace {

Json CovarianceToJson(const Matrix6d& cov) {
  // Diagonal covariances are written as sigmas: shorter and what robots report.
  const Matrix6d off = cov - Matrix6d(cov.diagonal().asDiagonal());
  if (off.cwiseAbs().maxCoeff() == 0.0) {
    Json rot = Json::array(), trans = Json::array();
    for (int i = 0; i < 3; ++i) rot.push_back(std::sqrt(cov(i, i)));
    for (int i = 3; i < 6; ++i) trans.push_back(std::sqrt(cov(i, i)));
    return Json{{"sigma_rotation_rad", rot}, {"sigma_translation_m", trans}};
  }
  Json m = Json::array();
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) m.push_back(cov(r, c));
  return Json{{"matrix_6x6", m}};
}

}  // namespace

Json SessionToJson(const Session& s) {
  Json j;
  j["format"] = "seereach.session";
  j["format_version"] = kSessionFormatVersion;
  j["session_id"] = s.session_id;
  j["instruction"] = s.instruction;
  j["provenance"] = s.provenance;
  if (s.annotations) j["annotations"] = kAnnotationsFileName;
  if (s.ground_truth) j["ground_truth"] = *s.ground_truth;
  Json cams = Json::array();
  for (const Camera& c : s.cameras) {
    Json cj{{"id", c.id},       {"model", CameraModelName(c.model)},
            {"width", c.width}, {"height", c.height},
            {"fx", c.fx},       {"fy", c.fy},
            {"cx", c.cx},       {"cy", c.cy}};
    const std::vector<std::string> names = DistortionCoefficientNames(c.model);
    if (!names.empty()) {
      Json d = Json::object();
      for (size_t k = 0; k < names.size(); ++k) d[names[k]] = c.distortion[k];
      cj["distortion"] = d;
    }
    cams.push_back(cj);
  }
  j["cameras"] = cams;
  Json views = Json::array();
  for (const View& v : s.views) {
    Json vj{{"id", v.id},
            {"image", v.image},
            {"camera_id", v.camera_id},
            {"world_from_cam", PoseToJson(v.world_from_cam)},
            {"timestamp_s", v.timestamp_s}};
    if (v.depth) vj["depth"] = *v.depth;
    if (v.instance_mask) vj["instance_mask"] = *v.instance_mask;
    if (v.pose_covariance) vj["pose_covariance"] = CovarianceToJson(*v.pose_covariance);
    if (v.robot_state) vj["robot_state"] = *v.robot_state;
    views.push_back(vj);
  }
  j["views"] = views;
  return j;
}

Json AnnotationsToJson(const Annotations& a, const Session& s) {
  Json images = Json::array();
  for (const View& v : s.views) {
    const Camera* cam = s.FindCamera(v.camera_id);
    Json im{{"id", v.id}, {"file_name", v.image}};
    if (cam) {
      im["width"] = cam->width;
      im["height"] = cam->height;
    }
    images.push_back(im);
  }
  Json cats = Json::array();
  for (const auto& c : a.categories) {
    cats.push_back(Json{{"id", c.id}, {"name", c.name}, {"keypoints", c.keypoint_names}, {"skeleton", Json::array()}});
  }
  Json anns = Json::array();
  for (const auto& an : a.annotations) {
    Json kps = Json::array();
    int labelled = 0;
    for (const Keypoint& k : an.keypoints) {
      kps.push_back(k.x);
      kps.push_back(k.y);
      kps.push_back(k.visibility);
      if (k.visibility > 0) ++labelled;
    }
    Json aj{{"id", an.id},      {"image_id", an.view_id},    {"category_id", an.category_id},
            {"keypoints", kps}, {"num_keypoints", labelled}, {"iscrowd", 0}};
    if (an.instance_id) aj["instance_id"] = *an.instance_id;
    if (an.bbox) aj["bbox"] = {(*an.bbox)[0], (*an.bbox)[1], (*an.bbox)[2], (*an.bbox)[3]};
    if (an.score) aj["score"] = *an.score;
    anns.push_back(aj);
  }
  return Json{{"images", images}, {"categories", cats}, {"annotations", anns}};
}

// -------------------------------------------------------------- from JSON

Eigen::Quaterniond UnitQuaternionFromWxyz(double w, double x, double y, double z) {
  Eigen::Quaterniond q(w, x, y, z);
  if (!(std::abs(q.squaredNorm() - 1.0) <= 1e-15)) q.normalize();
  return q;
}

namespace {

// PoseFromJson, with the session's contract on the quaternion: unit within
// kQuaternionRejectTolerance, else an issue (and the pose as stored).
Pose CheckedPoseFromJson(const Json& j, const std::string& file, const std::string& item, const std::string& pointer,
                         std::vector<Issue>* issues) {
  const Json& q = j.at("rotation_wxyz");
  const Eigen::Quaterniond quat(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>());
  const double norm = quat.norm();
  if (std::isfinite(norm) && std::abs(norm - 1.0) <= kQuaternionRejectTolerance) return PoseFromJson(j);
  issues->push_back(Issue{file, item, pointer + "/rotation_wxyz",
                          "quaternion is not unit (norm " + std::to_string(norm) + ", tolerance 1e-3)"});
  const Json& t = j.at("translation_m");
  Pose pose;
  pose.rotation = quat;
  pose.translation = Eigen::Vector3d(t[0].get<double>(), t[1].get<double>(), t[2].get<double>());
  return pose;
}

Matrix6d CovarianceFromJson(const Json& j) {
  Matrix6d cov = Matrix6d::Zero();
  if (j.contains("matrix_6x6")) {
    const Json& m = j.at("matrix_6x6");
    for (int r = 0; r < 6; ++r)
      for (int c = 0; c < 6; ++c) cov(r, c) = m[r * 6 + c].get<double>();
  } else {
    for (int i = 0; i < 3; ++i) {
      const double sr = j.at("sigma_rotation_rad")[i].get<double>();
      const double st = j.at("sigma_translation_m")[i].get<double>();
      cov(i, i) = sr * sr;
      cov(i + 3, i + 3) = st * st;
    }
  }
  return cov;
}

}  // namespace

Session ParseSessionJson(const Json& j, const std::string& file, std::vector<Issue>* issues_out) {
  std::vector<Issue>& issues = *issues_out;
  Session s;
  s.session_id = j.at("session_id").get<std::string>();
  s.instruction = j.value("instruction", std::string());
  if (j.contains("provenance")) s.provenance = j.at("provenance");
  if (j.contains("ground_truth")) s.ground_truth = j.at("ground_truth").get<std::string>();
  std::set<int64_t> camera_ids;
  for (size_t i = 0; i < j.at("cameras").size(); ++i) {
    const Json& cj = j["cameras"][i];
    const std::string pointer = "/cameras/" + std::to_string(i);
    Camera c;
    c.id = cj.at("id").get<int64_t>();
    const std::string item = "camera " + std::to_string(c.id);
    c.model = *CameraModelFromName(cj.at("model").get<std::string>());
    c.width = cj.at("width").get<int>();
    c.height = cj.at("height").get<int>();
    c.fx = cj.at("fx").get<double>();
    c.fy = cj.at("fy").get<double>();
    c.cx = cj.at("cx").get<double>();
    c.cy = cj.at("cy").get<double>();
    if (cj.contains("distortion")) {
      const std::vector<std::string> names = DistortionCoefficientNames(c.model);
      for (size_t k = 0; k < names.size(); ++k) c.distortion[k] = cj["distortion"].at(names[k]).get<double>();
    }
    if (c.model == CameraModelType::kFov && !(c.distortion[0] > 0.0 && c.distortion[0] < std::numbers::pi)) {
      issues.push_back(Issue{file, item, pointer + "/distortion/omega",
                             "FOV omega " + std::to_string(c.distortion[0]) + " rad is outside (0, pi)"});
    }
    if (!camera_ids.insert(c.id).second) {
      issues.push_back(Issue{file, item, pointer + "/id", "duplicate camera id"});
    }
    s.cameras.push_back(c);
  }
  std::set<int64_t> view_ids;
  std::set<std::string> images;
  for (size_t i = 0; i < j.at("views").size(); ++i) {
    const Json& vj = j["views"][i];
    const std::string pointer = "/views/" + std::to_string(i);
    View v;
    v.id = vj.at("id").get<int64_t>();
    const std::string item = "view " + std::to_string(v.id);
    v.image = vj.at("image").get<std::string>();
    if (vj.contains("depth")) v.depth = vj["depth"].get<std::string>();
    if (vj.contains("instance_mask")) v.instance_mask = vj["instance_mask"].get<std::string>();
    v.camera_id = vj.at("camera_id").get<int64_t>();
    v.world_from_cam = CheckedPoseFromJson(vj.at("world_from_cam"), file, item, pointer + "/world_from_cam", &issues);
    if (vj.contains("pose_covariance")) v.pose_covariance = CovarianceFromJson(vj["pose_covariance"]);
    v.timestamp_s = vj.value("timestamp_s", 0.0);
    if (vj.contains("robot_state")) v.robot_state = vj["robot_state"];
    if (!view_ids.insert(v.id).second) {
      issues.push_back(Issue{file, item, pointer + "/id", "duplicate view id"});
    }
    if (!images.insert(v.image).second) {
      issues.push_back(Issue{file, item, pointer + "/image", "image " + v.image + " is used by another view"});
    }
    if (!camera_ids.count(v.camera_id)) {
      issues.push_back(Issue{file, item, pointer + "/camera_id", "unknown camera id " + std::to_string(v.camera_id)});
    }
    const fs::path rel(v.image);
    if (rel.is_absolute() || v.image.find("..") != std::string::npos) {
      issues.push_back(
          Issue{file, item, pointer + "/image", "image path must be relative to the session and stay inside it"});
    }
    for (const auto& [field, path] : {std::pair{"depth", v.depth}, std::pair{"instance_mask", v.instance_mask}}) {
      if (path && (fs::path(*path).is_absolute() || path->find("..") != std::string::npos)) {
        issues.push_back(Issue{file, item, pointer + "/" + field,
                               std::string(field) + " path must be relative to the session and stay inside it"});
      }
    }
    s.views.push_back(v);
  }
  return s;
}

Session SessionFromJson(const Json& j, const std::string& file) {
  std::vector<Issue> issues;
  Session s = ParseSessionJson(j, file, &issues);
  if (!issues.empty()) throw InputError(std::move(issues));
  return s;
}

Annotations ParseAnnotationsJson(const Json& j, const std::string& file, std::vector<Issue>* issues_out) {
  std::vector<Issue>& issues = *issues_out;
  Annotations a;
  std::set<int64_t> category_ids;
  for (size_t i = 0; i < j.at("categories").size(); ++i) {
    const Json& cj = j["categories"][i];
    KeypointCategory c;
    c.id = cj.at("id").get<int64_t>();
    c.name = cj.at("name").get<std::string>();
    c.keypoint_names = cj.at("keypoints").get<std::vector<std::string>>();
    if (!category_ids.insert(c.id).second) {
      issues.push_back(Issue{file, "category " + std::to_string(c.id), "/categories/" + std::to_string(i) + "/id",
                             "duplicate category id"});
    }
    a.categories.push_back(std::move(c));
  }
  std::set<int64_t> annotation_ids;
  for (size_t i = 0; i < j.at("annotations").size(); ++i) {
    const Json& aj = j["annotations"][i];
    const std::string pointer = "/annotations/" + std::to_string(i);
    KeypointAnnotation an;
    an.id = aj.at("id").get<int64_t>();
    const std::string item = "annotation " + std::to_string(an.id);
    an.view_id = aj.at("image_id").get<int64_t>();
    an.category_id = aj.at("category_id").get<int64_t>();
    if (!annotation_ids.insert(an.id).second) {
      issues.push_back(Issue{file, item, pointer + "/id", "duplicate annotation id"});
    }
    const Json& kps = aj.at("keypoints");
    const KeypointCategory* cat = a.FindCategory(an.category_id);
    if (!cat) {
      issues.push_back(
          Issue{file, item, pointer + "/category_id", "unknown category id " + std::to_string(an.category_id)});
    } else if (kps.size() != 3 * cat->keypoint_names.size()) {
      issues.push_back(Issue{file, item, pointer + "/keypoints",
                             "expected " + std::to_string(3 * cat->keypoint_names.size()) +
                                 " numbers (x, y, v per keypoint of category " + cat->name + "), found " +
                                 std::to_string(kps.size())});
    } else {
      for (size_t k = 0; k < kps.size(); k += 3) {
        Keypoint kp{kps[k].get<double>(), kps[k + 1].get<double>(), 0};
        const double v = kps[k + 2].get<double>();
        if (v != 0.0 && v != 1.0 && v != 2.0) {
          issues.push_back(
              Issue{file, item, pointer + "/keypoints/" + std::to_string(k + 2), "COCO visibility must be 0, 1 or 2"});
        }
        kp.visibility = static_cast<int>(v);
        an.keypoints.push_back(kp);
      }
    }
    if (aj.contains("instance_id")) {
      an.instance_id = aj["instance_id"].get<int64_t>();
    } else if (aj.contains("track_id")) {
      an.instance_id = aj["track_id"].get<int64_t>();
    } else if (aj.contains("attributes") && aj["attributes"].contains("track_id")) {
      const Json& t = aj["attributes"]["track_id"];
      if (t.is_number_integer()) {
        an.instance_id = t.get<int64_t>();
      } else {
        try {
          size_t used = 0;
          const std::string text = t.get<std::string>();
          an.instance_id = std::stoll(text, &used);
          if (used != text.size()) throw std::invalid_argument(text);
        } catch (const std::exception&) {
          issues.push_back(Issue{file, item, pointer + "/attributes/track_id", "track_id is not an integer"});
        }
      }
    }
    if (aj.contains("bbox")) {
      const Json& b = aj["bbox"];
      an.bbox = std::array<double, 4>{b[0].get<double>(), b[1].get<double>(), b[2].get<double>(), b[3].get<double>()};
    }
    if (aj.contains("score")) an.score = aj["score"].get<double>();
    a.annotations.push_back(std::move(an));
  }
  return a;
}

Annotations AnnotationsFromJson(const Json& j, const std::string& file) {
  std::vector<Issue> issues;
  Annotations a = ParseAnnotationsJson(j, file, &issues);
  if (!issues.empty()) throw InputError(std::move(issues));
  return a;
}

// ------------------------------------------------------------ load / save

namespace {

// Syntax, non-finite numbers, then schema: each stage's issues are reported
// before the next stage is attempted, since later stages assume earlier ones.
Json LoadAndCheckDocument(const fs::path& path, const std::string& schema) {
  const Json j = ReadJsonFile(path);
  std::vector<Issue> issues;
  for (const std::string& p : FindNonFiniteNumbers(j)) {
    issues.push_back(Issue{path.string(), "", p, "number is NaN or infinite"});
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  RequireJsonSchema(j, schema, path.string());
  return j;
}

}  // namespace

Session LoadSession(const fs::path& session_dir, const LoadOptions& options) {
  const fs::path session_file = session_dir / kSessionFileName;
  if (!fs::is_directory(session_dir)) {
    throw InputError(Issue{session_dir.string(), "", "", "session directory does not exist"});
  }
  if (!fs::exists(session_file)) {
    throw InputError(Issue{session_file.string(), "", "", "missing session.json"});
  }
  const Json j = LoadAndCheckDocument(session_file, "session.schema.json");
  Session s = SessionFromJson(j, session_file.string());
  s.root = session_dir;
  if (options.load_annotations) {
    const std::string rel = j.value("annotations", std::string());
    if (!rel.empty()) {
      const fs::path ann_file = session_dir / rel;
      if (!fs::exists(ann_file)) {
        throw InputError(Issue{session_file.string(), "", "/annotations",
                               "annotation file " + ann_file.string() + " does not exist"});
      }
      s.annotations = AnnotationsFromJson(LoadAndCheckDocument(ann_file, "annotations.schema.json"), ann_file.string());
    }
  }
  return s;
}

void SaveSession(const Session& session, const fs::path& session_dir) {
  if (session.annotations) {
    WriteJsonFile(session_dir / kAnnotationsFileName, AnnotationsToJson(*session.annotations, session));
  }
  WriteJsonFile(session_dir / kSessionFileName, SessionToJson(session));
}

}  // namespace seereach
