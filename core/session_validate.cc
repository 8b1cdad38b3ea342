#include "core/session_validate.h"

#include <cmath>
#include <map>
#include <optional>
#include <set>

#include <Eigen/Eigenvalues>
#include <opencv2/imgcodecs.hpp>

#include "core/json.h"
#include "core/parallel.h"
#include "core/progress.h"
#include "core/session.h"

namespace fs = std::filesystem;

namespace seereach {

bool ValidateOptions::IsValid(std::string* error) const {
  if (num_threads < 1) {
    *error = "num_threads must be at least 1";
    return false;
  }
  return true;
}

std::string ValidationReport::Summary() const {
  return std::string(valid() ? "valid" : "INVALID") + ": " + std::to_string(num_cameras) + " cameras, " +
         std::to_string(num_views) + " views, " + std::to_string(num_annotations) + " annotations; " +
         std::to_string(num_images_checked) + " images and " + std::to_string(num_depth_checked) +
         " depth maps decoded; " + std::to_string(errors.size()) + " errors, " + std::to_string(warnings.size()) +
         " warnings";
}

std::string CheckCovariance(const Eigen::MatrixXd& c) {
  if (!c.allFinite()) return "covariance has NaN or infinite entries";
  const double scale = std::max(c.cwiseAbs().maxCoeff(), 1e-300);
  if ((c - c.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale) return "covariance is not symmetric";
  const Eigen::MatrixXd sym = 0.5 * (c + c.transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(sym, Eigen::EigenvaluesOnly);
  const double min_eig = eig.eigenvalues().minCoeff();
  if (min_eig < -1e-12 * scale) {
    return "covariance is not positive semi-definite (smallest eigenvalue " + std::to_string(min_eig) + ")";
  }
  return "";
}

namespace {

struct ViewResult {
  std::vector<Issue> errors;
  bool image_checked = false;
  bool depth_checked = false;
};

// Decodes the view's files. Header-only checks would be faster but miss
// truncated files, which are the common corruption in the field.
ViewResult CheckViewFiles(const Session& session, const View& view, size_t index, const std::string& session_file) {
  ViewResult r;
  const std::string item = "view " + std::to_string(view.id);
  const std::string pointer = "/views/" + std::to_string(index);
  const Camera* camera = session.FindCamera(view.camera_id);
  const std::string size_text =
      camera ? std::to_string(camera->width) + "x" + std::to_string(camera->height) : std::string();

  // Reads one referenced file; nullopt (with an error) when missing or
  // undecodable. Paths leaving the session were reported by the parser and
  // are never opened.
  auto load = [&](const std::string& rel, const std::string& field, const char* what) -> std::optional<cv::Mat> {
    if (fs::path(rel).is_absolute() || rel.find("..") != std::string::npos) return std::nullopt;
    const fs::path path = session.root / rel;
    if (!fs::is_regular_file(path)) {
      r.errors.push_back(
          Issue{session_file, item, pointer + "/" + field, field + " file " + path.string() + " does not exist"});
      return std::nullopt;
    }
    cv::Mat m = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
    if (m.empty()) {
      r.errors.push_back(Issue{path.string(), item, pointer + "/" + field,
                               std::string(what) + " cannot be decoded (corrupt or not PNG/JPEG)"});
      return std::nullopt;
    }
    if (camera && (m.cols != camera->width || m.rows != camera->height)) {
      r.errors.push_back(Issue{path.string(), item, pointer + "/" + field,
                               std::string(what) + " is " + std::to_string(m.cols) + "x" + std::to_string(m.rows) +
                                   " but camera " + std::to_string(camera->id) + " is " + size_text});
    }
    return m;
  };
  auto require_16bit = [&](const cv::Mat& m, const std::string& rel, const std::string& field, const char* what) {
    if (m.type() == CV_16UC1) return;
    r.errors.push_back(Issue{(session.root / rel).string(), item, pointer + "/" + field,
                             std::string(what) + " must be a single-channel 16-bit PNG, found " +
                                 std::to_string(m.channels()) + " channel(s) of " + std::to_string(8 * m.elemSize1()) +
                                 "-bit data"});
  };

  if (load(view.image, "image", "image")) r.image_checked = true;
  if (view.depth) {
    if (auto depth = load(*view.depth, "depth", "depth map")) {
      r.depth_checked = true;
      require_16bit(*depth, *view.depth, "depth", "depth");
    }
  }
  if (view.instance_mask) {
    if (auto mask = load(*view.instance_mask, "instance_mask", "instance mask")) {
      require_16bit(*mask, *view.instance_mask, "instance_mask", "instance mask");
    }
  }
  return r;
}

void CheckPosesAndCameras(const Json& j, const Session& s, const std::string& file, ValidationReport* report) {
  for (size_t i = 0; i < s.cameras.size(); ++i) {
    const Camera& c = s.cameras[i];
    const std::string pointer = "/cameras/" + std::to_string(i);
    if (c.cx < 0 || c.cx > c.width || c.cy < 0 || c.cy > c.height) {
      report->warnings.push_back(
          Issue{file, "camera " + std::to_string(c.id), pointer + "/cx", "principal point lies outside the image"});
    }
  }
  for (size_t i = 0; i < s.views.size(); ++i) {
    const View& v = s.views[i];
    const std::string item = "view " + std::to_string(v.id);
    const std::string pointer = "/views/" + std::to_string(i);
    const Json& q = j["views"][i]["world_from_cam"]["rotation_wxyz"];
    const double norm = std::sqrt(q[0].get<double>() * q[0].get<double>() + q[1].get<double>() * q[1].get<double>() +
                                  q[2].get<double>() * q[2].get<double>() + q[3].get<double>() * q[3].get<double>());
    const double dev = std::abs(norm - 1.0);
    if (dev > kQuaternionNormTolerance && dev <= kQuaternionRejectTolerance) {
      report->warnings.push_back(
          Issue{file, item, pointer + "/world_from_cam/rotation_wxyz",
                "quaternion norm " + std::to_string(norm) + " is off by more than 1e-6; normalised"});
    }
    if (v.pose_covariance) {
      const std::string why = CheckCovariance(*v.pose_covariance);
      if (!why.empty()) {
        report->errors.push_back(Issue{file, item, pointer + "/pose_covariance", why});
      }
    }
  }
}

void CheckAnnotations(const Json& aj, const Annotations& a, const Session& s, const std::string& file,
                      ValidationReport* report) {
  // COCO images must be the session's views: same id, same file name.
  const Json& images = aj["images"];
  for (size_t i = 0; i < images.size(); ++i) {
    const int64_t id = images[i]["id"].get<int64_t>();
    const std::string name = images[i]["file_name"].get<std::string>();
    const std::string pointer = "/images/" + std::to_string(i);
    const View* v = s.FindView(id);
    if (!v) {
      report->errors.push_back(Issue{file, "image " + std::to_string(id), pointer + "/id",
                                     "COCO image id " + std::to_string(id) + " is not a view id"});
    } else if (v->image != name) {
      report->errors.push_back(
          Issue{file, "image " + std::to_string(id), pointer + "/file_name",
                "file_name " + name + " differs from view " + std::to_string(id) + "'s image " + v->image});
    }
  }
  for (const char* required : {"bunch", "leaf"}) {
    const KeypointCategory* cat = a.FindCategory(std::string(required));
    if (!cat) continue;
    const auto& names = std::string(required) == "bunch" ? BunchKeypointNames() : LeafKeypointNames();
    for (size_t k = 0; k < names.size(); ++k) {
      if (k >= cat->keypoint_names.size() || cat->keypoint_names[k] != names[k]) {
        size_t index = 0;
        for (size_t c = 0; c < a.categories.size(); ++c)
          if (&a.categories[c] == cat) index = c;
        report->errors.push_back(Issue{file, std::string("category ") + required,
                                       "/categories/" + std::to_string(index) + "/keypoints",
                                       "keypoint " + std::to_string(k) + " must be '" + names[k] + "'"});
        break;
      }
    }
  }
  for (const auto& c : a.categories) {
    if (c.name != "bunch" && c.name != "leaf") {
      report->warnings.push_back(Issue{file, "category " + std::to_string(c.id), "/categories",
                                       "category '" + c.name + "' is not used by seereach"});
    }
  }
  // (view, category, instance) must be unique: one physical instance is
  // detected at most once per view.
  std::map<std::tuple<int64_t, int64_t, int64_t>, int64_t> seen;
  for (size_t i = 0; i < a.annotations.size(); ++i) {
    const KeypointAnnotation& an = a.annotations[i];
    const std::string item = "annotation " + std::to_string(an.id);
    const std::string pointer = "/annotations/" + std::to_string(i);
    const View* v = s.FindView(an.view_id);
    if (!v) {
      report->errors.push_back(
          Issue{file, item, pointer + "/image_id", "image_id " + std::to_string(an.view_id) + " is not a view"});
      continue;
    }
    const Camera* cam = s.FindCamera(v->camera_id);
    for (size_t k = 0; cam && k < an.keypoints.size(); ++k) {
      const Keypoint& kp = an.keypoints[k];
      if (kp.visibility == 0) continue;
      if (!std::isfinite(kp.x) || !std::isfinite(kp.y) || kp.x < -0.5 || kp.y < -0.5 || kp.x >= cam->width - 0.5 ||
          kp.y >= cam->height - 0.5) {
        report->errors.push_back(Issue{file, item, pointer + "/keypoints/" + std::to_string(3 * k),
                                       "keypoint " + std::to_string(k) + " at (" + std::to_string(kp.x) + ", " +
                                           std::to_string(kp.y) + ") is outside the " + std::to_string(cam->width) +
                                           "x" + std::to_string(cam->height) + " image of view " +
                                           std::to_string(v->id)});
      }
    }
    if (an.instance_id) {
      auto [it, inserted] = seen.emplace(std::make_tuple(an.view_id, an.category_id, *an.instance_id), an.id);
      if (!inserted) {
        report->errors.push_back(Issue{file, item, pointer + "/instance_id",
                                       "instance " + std::to_string(*an.instance_id) + " appears twice in view " +
                                           std::to_string(an.view_id) + " (also annotation " +
                                           std::to_string(it->second) + ")"});
      }
    }
  }
}

// Reads and schema-checks a document; returns false (with issues) when
// later content checks cannot run on it.
bool LoadChecked(const fs::path& path, const std::string& schema, Json* out, std::vector<Issue>* errors) {
  try {
    *out = ReadJsonFile(path);
  } catch (const InputError& e) {
    errors->insert(errors->end(), e.issues().begin(), e.issues().end());
    return false;
  }
  bool ok = true;
  for (const std::string& p : FindNonFiniteNumbers(*out)) {
    errors->push_back(Issue{path.string(), "", p, "number is NaN or infinite"});
    ok = false;
  }
  std::vector<Issue> schema_issues = ValidateJsonSchema(*out, schema, path.string());
  if (!schema_issues.empty()) ok = false;
  errors->insert(errors->end(), schema_issues.begin(), schema_issues.end());
  return ok;
}

}  // namespace

ValidationReport ValidateSession(const fs::path& session_dir, const ValidateOptions& options) {
  ValidationReport report;
  std::string option_error;
  if (!options.IsValid(&option_error)) throw UsageError(option_error);
  const fs::path session_path = session_dir / kSessionFileName;
  const std::string session_file = session_path.string();
  if (!fs::is_directory(session_dir)) {
    report.errors.push_back(Issue{session_dir.string(), "", "", "session directory does not exist"});
    return report;
  }
  if (!fs::exists(session_path)) {
    report.errors.push_back(Issue{session_file, "", "", "missing session.json"});
    return report;
  }
  Json j;
  if (!LoadChecked(session_path, "session.schema.json", &j, &report.errors)) return report;

  Session s = ParseSessionJson(j, session_file, &report.errors);
  s.root = session_dir;
  report.num_cameras = static_cast<int>(s.cameras.size());
  report.num_views = static_cast<int>(s.views.size());
  CheckPosesAndCameras(j, s, session_file, &report);

  const std::string ann_rel = j.value("annotations", std::string());
  if (!ann_rel.empty()) {
    const fs::path ann_path = session_dir / ann_rel;
    Json aj;
    if (!fs::exists(ann_path)) {
      report.errors.push_back(
          Issue{session_file, "", "/annotations", "annotation file " + ann_path.string() + " does not exist"});
    } else if (LoadChecked(ann_path, "annotations.schema.json", &aj, &report.errors)) {
      Annotations a = ParseAnnotationsJson(aj, ann_path.string(), &report.errors);
      report.num_annotations = static_cast<int>(a.annotations.size());
      CheckAnnotations(aj, a, s, ann_path.string(), &report);
    }
  }
  const std::string gt_rel = j.value("ground_truth", std::string());
  if (!gt_rel.empty()) {
    const fs::path gt_path = session_dir / gt_rel;
    const auto names = EmbeddedSchemaNames();
    Json gj;
    if (!fs::exists(gt_path)) {
      report.errors.push_back(
          Issue{session_file, "", "/ground_truth", "ground truth file " + gt_path.string() + " does not exist"});
    } else if (std::find(names.begin(), names.end(), "ground_truth.schema.json") != names.end()) {
      LoadChecked(gt_path, "ground_truth.schema.json", &gj, &report.errors);
    }
  }

  if (options.check_files) {
    std::vector<ViewResult> results(s.views.size());
    Progress progress("validate: decoding views", s.views.size());
    ParallelFor(static_cast<int>(s.views.size()), options.num_threads, [&](int i) {
      results[i] = CheckViewFiles(s, s.views[i], i, session_file);
      if (options.show_progress) progress.Advance();
    });
    progress.Finish();
    for (ViewResult& r : results) {
      report.errors.insert(report.errors.end(), r.errors.begin(), r.errors.end());
      report.num_images_checked += r.image_checked;
      report.num_depth_checked += r.depth_checked;
    }
  }
  return report;
}

}  // namespace seereach
