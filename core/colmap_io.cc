#include "core/colmap_io.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <map>
#include <numbers>
#include <set>
#include <stdexcept>
#include <string_view>
#include <tuple>

#include <sqlite3.h>

#include "core/atomic_file.h"
#include "core/error.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

// COLMAP stores ids as uint32.
constexpr int64_t kMaxColmapId = std::numeric_limits<uint32_t>::max();
// Its database: image ids below 2^31 - 1, pair id = id1 * (2^31 - 1) + id2.
constexpr int64_t kMaxColmapDatabaseImageId = 2147483647;

std::string FormatDouble(double value) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", value);
  return buf;
}

bool ParseDouble(std::string_view text, double* out) {
  const char* end = text.data() + text.size();
  const auto result = std::from_chars(text.data(), end, *out);
  return result.ec == std::errc() && result.ptr == end && std::isfinite(*out);
}

bool ParseInt(std::string_view text, int64_t* out) {
  const char* end = text.data() + text.size();
  const auto result = std::from_chars(text.data(), end, *out);
  return result.ec == std::errc() && result.ptr == end;
}

std::vector<std::string_view> SplitWhitespace(std::string_view line) {
  std::vector<std::string_view> tokens;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    const size_t start = i;
    while (i < line.size() && line[i] != ' ' && line[i] != '\t') ++i;
    if (i > start) tokens.push_back(line.substr(start, i - start));
  }
  return tokens;
}

// Lines without their terminator (and without a CR of CRLF files).
std::vector<std::string_view> SplitLines(std::string_view text) {
  std::vector<std::string_view> lines;
  size_t start = 0;
  while (start < text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(start, end - start);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    lines.push_back(line);
    start = end + 1;
  }
  return lines;
}

bool IsBlankOrComment(std::string_view line) {
  const size_t first = line.find_first_not_of(" \t");
  return first == std::string_view::npos || line[first] == '#';
}

std::string LineItem(int line) { return "line " + std::to_string(line); }

// Image names become paths inside the session; they must stay inside it.
bool IsSafeRelativePath(const std::string& name) {
  const fs::path p(name);
  if (p.is_absolute()) return false;
  for (const fs::path& part : p) if (part == "..") return false;
  return true;
}

bool HasSeparateFocals(const std::string& model) {
  return model == "PINHOLE" || model == "OPENCV" || model == "FULL_OPENCV" ||
         model == "OPENCV_FISHEYE" || model == "THIN_PRISM_FISHEYE";
}

}  // namespace

std::optional<int> ColmapModelNumParams(const std::string& model) {
  static const std::map<std::string, int> kNumParams = {
      {"SIMPLE_PINHOLE", 3}, {"PINHOLE", 4},        {"SIMPLE_RADIAL", 4},
      {"RADIAL", 5},         {"OPENCV", 8},         {"OPENCV_FISHEYE", 8},
      {"FULL_OPENCV", 12},   {"FOV", 5},            {"SIMPLE_RADIAL_FISHEYE", 4},
      {"RADIAL_FISHEYE", 5}, {"THIN_PRISM_FISHEYE", 12}};
  const auto it = kNumParams.find(model);
  if (it == kNumParams.end()) return std::nullopt;
  return it->second;
}

std::vector<ColmapCamera> ReadColmapCamerasText(const fs::path& path) {
  const std::string file = path.string();
  const std::string text = ReadFileBytes(path);
  const std::vector<std::string_view> lines = SplitLines(text);
  std::vector<ColmapCamera> cameras;
  std::vector<Issue> issues;
  for (size_t i = 0; i < lines.size(); ++i) {
    if (IsBlankOrComment(lines[i])) continue;
    const int line = static_cast<int>(i + 1);
    auto fail = [&](const std::string& message) {
      issues.push_back(Issue{file, LineItem(line), "", message});
    };
    const std::vector<std::string_view> tokens = SplitWhitespace(lines[i]);
    if (tokens.size() < 4) {
      fail("malformed camera line: expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[], found " +
           std::to_string(tokens.size()) + " fields");
      continue;
    }
    ColmapCamera cam;
    cam.line = line;
    cam.model = std::string(tokens[1]);
    int64_t width = 0, height = 0;
    if (!ParseInt(tokens[0], &cam.id) || cam.id < 0 || cam.id > kMaxColmapId) {
      fail("CAMERA_ID '" + std::string(tokens[0]) + "' is not an integer in [0, 2^32)");
      continue;
    }
    const std::string where = "camera " + std::to_string(cam.id) + ": ";
    if (!ParseInt(tokens[2], &width) || !ParseInt(tokens[3], &height) || width < 1 ||
        height < 1 || width > 65535 || height > 65535) {
      fail(where + "WIDTH and HEIGHT must be integers in [1, 65535], found '" +
           std::string(tokens[2]) + "' '" + std::string(tokens[3]) + "'");
      continue;
    }
    cam.width = static_cast<int>(width);
    cam.height = static_cast<int>(height);
    const std::optional<int> num_params = ColmapModelNumParams(cam.model);
    if (!num_params) {
      fail(where + "unknown camera model '" + cam.model +
           "' (seereach imports SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV, "
           "FULL_OPENCV)");
      continue;
    }
    const size_t found = tokens.size() - 4;
    if (found != static_cast<size_t>(*num_params)) {
      fail(where + "camera model " + cam.model + " takes " + std::to_string(*num_params) +
           " parameters, found " + std::to_string(found));
      continue;
    }
    bool ok = true;
    for (size_t k = 4; k < tokens.size() && ok; ++k) {
      double value = 0;
      if (!ParseDouble(tokens[k], &value)) {
        fail(where + "parameter " + std::to_string(k - 3) + " '" + std::string(tokens[k]) +
             "' is not a finite number");
        ok = false;
      }
      cam.params.push_back(value);
    }
    if (!ok) continue;
    const int num_focals = HasSeparateFocals(cam.model) ? 2 : 1;
    for (int k = 0; k < num_focals && ok; ++k) {
      if (!(cam.params[k] > 0)) {
        fail(where + "focal length must be positive, found " + FormatDouble(cam.params[k]));
        ok = false;
      }
    }
    if (ok) cameras.push_back(std::move(cam));
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  return cameras;
}

std::vector<ColmapImage> ReadColmapImagesText(const fs::path& path) {
  const std::string file = path.string();
  const std::string text = ReadFileBytes(path);
  const std::vector<std::string_view> lines = SplitLines(text);
  std::vector<ColmapImage> images;
  std::vector<Issue> issues;
  for (size_t i = 0; i < lines.size(); ++i) {
    if (IsBlankOrComment(lines[i])) continue;
    const int line = static_cast<int>(i + 1);
    auto fail = [&](int at, const std::string& message) {
      issues.push_back(Issue{file, LineItem(at), "", message});
    };
    // As in COLMAP, the line after an image line is always its POINTS2D
    // line (possibly empty), even when it looks like another image line.
    const size_t points_index = i + 1;
    const bool has_points_line = points_index < lines.size();
    i = points_index;

    const std::vector<std::string_view> tokens = SplitWhitespace(lines[line - 1]);
    if (tokens.size() != 10) {
      fail(line, "malformed image line: expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME "
                 "(10 fields), found " + std::to_string(tokens.size()) +
                 "; every image line is followed by a POINTS2D line, which may be empty");
      continue;
    }
    ColmapImage image;
    image.line = line;
    if (!ParseInt(tokens[0], &image.id) || image.id < 0 || image.id > kMaxColmapId) {
      fail(line, "IMAGE_ID '" + std::string(tokens[0]) + "' is not an integer in [0, 2^32)");
      continue;
    }
    const std::string where = "image " + std::to_string(image.id) + ": ";
    static const char* kNames[7] = {"QW", "QX", "QY", "QZ", "TX", "TY", "TZ"};
    double v[7];
    bool ok = true;
    for (int k = 0; k < 7 && ok; ++k) {
      if (!ParseDouble(tokens[1 + k], &v[k])) {
        fail(line, where + kNames[k] + " '" + std::string(tokens[1 + k]) +
                       "' is not a finite number");
        ok = false;
      }
    }
    if (!ok) continue;
    if (!ParseInt(tokens[8], &image.camera_id) || image.camera_id < 0 ||
        image.camera_id > kMaxColmapId) {
      fail(line, where + "CAMERA_ID '" + std::string(tokens[8]) +
                     "' is not an integer in [0, 2^32)");
      continue;
    }
    image.name = std::string(tokens[9]);
    if (!IsSafeRelativePath(image.name)) {
      fail(line, where + "NAME '" + image.name +
                     "' must be a relative path that stays inside the image directory");
      continue;
    }
    Eigen::Quaterniond q(v[0], v[1], v[2], v[3]);
    const double norm = q.norm();
    if (std::abs(norm - 1.0) > kQuaternionRejectTolerance) {
      fail(line, where + "quaternion QW QX QY QZ is not unit (norm " + FormatDouble(norm) +
                     ", tolerance 1e-3)");
      continue;
    }
    image.cam_from_world_rotation = q.normalized();
    image.cam_from_world_translation = Eigen::Vector3d(v[4], v[5], v[6]);

    if (has_points_line) {
      const int pline = line + 1;
      const std::vector<std::string_view> pts = SplitWhitespace(lines[points_index]);
      if (pts.size() % 3 != 0) {
        fail(pline, where + "malformed POINTS2D line: expected triples X Y POINT3D_ID, found " +
                        std::to_string(pts.size()) + " fields");
        continue;
      }
      for (size_t k = 0; k < pts.size() && ok; k += 3) {
        ColmapPoint2D p;
        if (!ParseDouble(pts[k], &p.xy.x()) || !ParseDouble(pts[k + 1], &p.xy.y()) ||
            !ParseInt(pts[k + 2], &p.point3d_id) || p.point3d_id < -1) {
          fail(pline, where + "POINTS2D entry " + std::to_string(k / 3) +
                          " is not X Y POINT3D_ID (two finite numbers and an integer >= -1)");
          ok = false;
        }
        image.points2d.push_back(p);
      }
      if (!ok) continue;
    }
    images.push_back(std::move(image));
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  return images;
}

ColmapModel ReadColmapTextModel(const fs::path& model_dir) {
  if (!fs::is_directory(model_dir)) {
    throw InputError(Issue{model_dir.string(), "", "", "COLMAP model directory does not exist"});
  }
  const fs::path cameras_path = model_dir / kColmapCamerasFile;
  const fs::path images_path = model_dir / kColmapImagesFile;
  for (const fs::path& p : {cameras_path, images_path}) {
    if (!fs::is_regular_file(p)) {
      throw InputError(Issue{p.string(), "", "",
                             "missing; seereach reads COLMAP text models (export a binary model "
                             "with 'colmap model_converter --output_type TXT')"});
    }
  }
  ColmapModel model;
  std::vector<Issue> issues;
  // Both files are parsed before either error is thrown, so one run reports all.
  try {
    model.cameras = ReadColmapCamerasText(cameras_path);
  } catch (const InputError& e) {
    issues.insert(issues.end(), e.issues().begin(), e.issues().end());
  }
  try {
    model.images = ReadColmapImagesText(images_path);
  } catch (const InputError& e) {
    issues.insert(issues.end(), e.issues().begin(), e.issues().end());
  }
  if (!issues.empty()) throw InputError(std::move(issues));

  const std::string cameras_file = cameras_path.string();
  const std::string images_file = images_path.string();
  std::map<int64_t, int> camera_lines;
  for (const ColmapCamera& cam : model.cameras) {
    const auto [it, inserted] = camera_lines.emplace(cam.id, cam.line);
    if (!inserted) {
      issues.push_back(Issue{cameras_file, LineItem(cam.line), "",
                             "camera " + std::to_string(cam.id) + ": duplicate CAMERA_ID (first at line " +
                                 std::to_string(it->second) + ")"});
    }
    try {
      CameraFromColmap(cam, cameras_file);
    } catch (const InputError& e) {
      issues.insert(issues.end(), e.issues().begin(), e.issues().end());
    }
  }
  std::map<int64_t, int> image_lines;
  std::map<std::string, int> name_lines;
  for (const ColmapImage& image : model.images) {
    const std::string where = "image " + std::to_string(image.id) + ": ";
    const auto [it, inserted] = image_lines.emplace(image.id, image.line);
    if (!inserted) {
      issues.push_back(Issue{images_file, LineItem(image.line), "",
                             where + "duplicate IMAGE_ID (first at line " +
                                 std::to_string(it->second) + ")"});
    }
    const auto [nit, name_inserted] = name_lines.emplace(image.name, image.line);
    if (!name_inserted) {
      issues.push_back(Issue{images_file, LineItem(image.line), "",
                             where + "NAME " + image.name + " is already used at line " +
                                 std::to_string(nit->second)});
    }
    if (!camera_lines.count(image.camera_id)) {
      issues.push_back(Issue{images_file, LineItem(image.line), "",
                             where + "CAMERA_ID " + std::to_string(image.camera_id) +
                                 " is not in " + cameras_file});
    }
  }
  if (model.cameras.empty()) {
    issues.push_back(Issue{cameras_file, "", "", "no cameras; a session needs at least one"});
  }
  if (model.images.empty()) {
    issues.push_back(Issue{images_file, "", "", "no images; a session needs at least one view"});
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  return model;
}

Camera CameraFromColmap(const ColmapCamera& colmap, const std::string& file) {
  const std::string item = colmap.line > 0 ? LineItem(colmap.line) : "camera " + std::to_string(colmap.id);
  const std::string where = "camera " + std::to_string(colmap.id) + ": ";
  auto fail = [&](const std::string& message) -> InputError {
    return InputError(Issue{file, item, "", where + message});
  };
  const std::optional<int> num_params = ColmapModelNumParams(colmap.model);
  if (!num_params) throw fail("unknown camera model '" + colmap.model + "'");
  if (colmap.params.size() != static_cast<size_t>(*num_params)) {
    throw fail("camera model " + colmap.model + " takes " + std::to_string(*num_params) +
               " parameters, found " + std::to_string(colmap.params.size()));
  }
  const std::vector<double>& p = colmap.params;
  Camera cam;
  cam.id = colmap.id;
  cam.width = colmap.width;
  cam.height = colmap.height;
  cam.distortion = {0, 0, 0, 0, 0};
  const std::string& m = colmap.model;
  if (m == "SIMPLE_PINHOLE" || m == "SIMPLE_RADIAL" || m == "RADIAL") {
    cam.fx = cam.fy = p[0];
    cam.cx = p[1];
    cam.cy = p[2];
    cam.model = m == "SIMPLE_PINHOLE" ? CameraModelType::kPinhole : CameraModelType::kOpenCV;
    if (m == "SIMPLE_RADIAL") cam.distortion[0] = p[3];
    if (m == "RADIAL") {
      cam.distortion[0] = p[3];
      cam.distortion[1] = p[4];
    }
  } else if (m == "PINHOLE" || m == "OPENCV" || m == "FULL_OPENCV") {
    cam.fx = p[0];
    cam.fy = p[1];
    cam.cx = p[2];
    cam.cy = p[3];
    cam.model = m == "PINHOLE" ? CameraModelType::kPinhole : CameraModelType::kOpenCV;
    if (m != "PINHOLE") cam.distortion = {p[4], p[5], p[6], p[7], 0.0};
    if (m == "FULL_OPENCV") {
      if (p[9] != 0.0 || p[10] != 0.0 || p[11] != 0.0) {
        throw fail("FULL_OPENCV with a rational denominator (k4, k5, k6 = " + FormatDouble(p[9]) +
                   ", " + FormatDouble(p[10]) + ", " + FormatDouble(p[11]) +
                   ") has no seereach equivalent; only k4 = k5 = k6 = 0 is supported");
      }
      cam.distortion[4] = p[8];
    }
  } else {
    throw fail("camera model " + m +
               " has no seereach equivalent (supported: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, "
               "RADIAL, OPENCV, FULL_OPENCV with k4 = k5 = k6 = 0)");
  }
  // COLMAP: centre of the top-left pixel at (0.5, 0.5); seereach: (0, 0).
  cam.cx -= 0.5;
  cam.cy -= 0.5;
  return cam;
}

ColmapCamera CameraToColmap(const Camera& camera) {
  ColmapCamera out;
  out.id = camera.id;
  out.width = camera.width;
  out.height = camera.height;
  const double cx = camera.cx + 0.5;
  const double cy = camera.cy + 0.5;
  const std::array<double, 5>& d = camera.distortion;
  if (camera.model == CameraModelType::kPinhole) {
    out.model = "PINHOLE";
    out.params = {camera.fx, camera.fy, cx, cy};
  } else if (d[4] == 0.0) {
    out.model = "OPENCV";
    out.params = {camera.fx, camera.fy, cx, cy, d[0], d[1], d[2], d[3]};
  } else {
    out.model = "FULL_OPENCV";
    out.params = {camera.fx, camera.fy, cx, cy, d[0], d[1], d[2], d[3], d[4], 0.0, 0.0, 0.0};
  }
  return out;
}

Pose WorldFromCamFromColmap(const ColmapImage& image) {
  Pose cam_from_world;
  cam_from_world.rotation = image.cam_from_world_rotation;
  cam_from_world.translation = image.cam_from_world_translation;
  return cam_from_world.Inverse();
}

std::string ColmapCamerasText(const Session& session) {
  std::string out =
      "# Camera list with one line of data per camera:\n"
      "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
      "# Number of cameras: " + std::to_string(session.cameras.size()) + "\n";
  for (const Camera& camera : session.cameras) {
    const ColmapCamera c = CameraToColmap(camera);
    out += std::to_string(c.id) + " " + c.model + " " + std::to_string(c.width) + " " +
           std::to_string(c.height);
    for (double p : c.params) out += " " + FormatDouble(p);
    out += "\n";
  }
  return out;
}

namespace {

// The labelled keypoints (COCO v > 0) each view exports, in the one order
// images.txt, the keypoint map and the database share: annotations in
// annotations.json order, each annotation's keypoints in its category's
// keypoint order.
struct ExportedKeypoint {
  const KeypointAnnotation* annotation = nullptr;
  const KeypointCategory* category = nullptr;  // null for an unknown category id
  size_t index = 0;                            // into annotation->keypoints
};

std::map<int64_t, std::vector<ExportedKeypoint>> ExportedKeypointsByView(const Session& session) {
  std::map<int64_t, std::vector<ExportedKeypoint>> by_view;
  if (!session.annotations) return by_view;
  for (const KeypointAnnotation& a : session.annotations->annotations) {
    const KeypointCategory* category = session.annotations->FindCategory(a.category_id);
    for (size_t k = 0; k < a.keypoints.size(); ++k) {
      if (a.keypoints[k].visibility == 0) continue;
      by_view[a.view_id].push_back(ExportedKeypoint{&a, category, k});
    }
  }
  return by_view;
}

std::string ColmapImageName(const View& view, const std::string& image_prefix) {
  return view.image.substr(image_prefix.size());
}

}  // namespace

std::string ColmapImagesText(const Session& session, const std::string& image_prefix,
                             bool with_points2d) {
  const std::string session_file = (session.root / kSessionFileName).string();
  const std::map<int64_t, std::vector<ExportedKeypoint>> by_view = ExportedKeypointsByView(session);
  std::string body;
  size_t num_points = 0;
  std::vector<Issue> issues;
  for (size_t i = 0; i < session.views.size(); ++i) {
    const View& view = session.views[i];
    const std::string name = ColmapImageName(view, image_prefix);
    if (name.find_first_of(" \t\r\n") != std::string::npos) {
      issues.push_back(Issue{session_file, "view " + std::to_string(view.id),
                             "/views/" + std::to_string(i) + "/image",
                             "COLMAP image names cannot contain whitespace"});
      continue;
    }
    const Pose cam_from_world = view.world_from_cam.Inverse();
    const Eigen::Quaterniond& q = cam_from_world.rotation;
    const Eigen::Vector3d& t = cam_from_world.translation;
    body += std::to_string(view.id);
    for (double v : {q.w(), q.x(), q.y(), q.z(), t.x(), t.y(), t.z()}) body += " " + FormatDouble(v);
    body += " " + std::to_string(view.camera_id) + " " + name + "\n";
    std::string points;
    const auto it = by_view.find(view.id);
    if (with_points2d && it != by_view.end()) {
      for (const ExportedKeypoint& e : it->second) {
        const Keypoint& k = e.annotation->keypoints[e.index];
        if (!points.empty()) points += " ";
        points += FormatDouble(k.x + 0.5) + " " + FormatDouble(k.y + 0.5) + " -1";
        ++num_points;
      }
    }
    body += points + "\n";
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  char mean[64];
  std::snprintf(mean, sizeof mean, "%.6g",
                session.views.empty() ? 0.0 : static_cast<double>(num_points) / session.views.size());
  const std::string points_note =
      with_points2d
          ? "# Written by seereach export colmap. Poses are cam_from_world. POINTS2D lists the\n"
            "# labelled keypoints (COCO v > 0) of the image: annotations in annotations.json\n"
            "# order, each annotation's keypoints in its category's keypoint order.\n"
          : "# Written by seereach export colmap --database. Poses are cam_from_world. POINTS2D\n"
            "# lines are empty: the keypoints are in database.db (see keypoint_map.json).\n";
  return "# Image list with two lines of data per image:\n"
         "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
         "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
         "# Number of images: " + std::to_string(session.views.size()) +
         ", mean observations per image: " + mean + "\n" + points_note + body;
}

std::string ColmapPoints3DText() {
  return "# 3D point list with one line of data per point:\n"
         "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
         "# Number of points: 0, mean track length: 0\n";
}

// ------------------------------------------------------------ keypoint map

const ColmapKeypointMapImage* ColmapKeypointMap::FindImage(int64_t image_id) const {
  for (const ColmapKeypointMapImage& image : images) {
    if (image.image_id == image_id) return &image;
  }
  return nullptr;
}

ColmapKeypointMap BuildColmapKeypointMap(const Session& session, const std::string& image_prefix) {
  const std::map<int64_t, std::vector<ExportedKeypoint>> by_view = ExportedKeypointsByView(session);
  ColmapKeypointMap map;
  map.session_id = session.session_id;
  for (const View& view : session.views) {
    ColmapKeypointMapImage image;
    image.image_id = view.id;
    image.name = ColmapImageName(view, image_prefix);
    const auto it = by_view.find(view.id);
    if (it != by_view.end()) {
      for (const ExportedKeypoint& e : it->second) {
        ColmapKeypointRef ref;
        ref.annotation_id = e.annotation->id;
        ref.category = e.category != nullptr ? e.category->name : "";
        ref.instance_id = e.annotation->instance_id;
        if (e.category != nullptr && e.index < e.category->keypoint_names.size()) {
          ref.keypoint = e.category->keypoint_names[e.index];
        }
        image.keypoints.push_back(std::move(ref));
      }
    }
    map.images.push_back(std::move(image));
  }
  return map;
}

// Each image lists its annotations in POINT2D_IDX order, with the names of
// the keypoints each contributes: entry i of the concatenated names is
// POINT2D_IDX i. This keeps the file small (one record per annotation, not
// per keypoint) and readable.
Json ColmapKeypointMapToJson(const ColmapKeypointMap& map) {
  Json images = Json::array();
  for (const ColmapKeypointMapImage& image : map.images) {
    Json annotations = Json::array();
    for (size_t i = 0; i < image.keypoints.size();) {
      const ColmapKeypointRef& first = image.keypoints[i];
      Json names = Json::array();
      size_t j = i;
      while (j < image.keypoints.size() && image.keypoints[j].annotation_id == first.annotation_id) {
        names.push_back(image.keypoints[j].keypoint);
        ++j;
      }
      annotations.push_back(Json{{"annotation_id", first.annotation_id},
                                 {"category", first.category},
                                 {"instance_id", first.instance_id ? Json(*first.instance_id) : Json()},
                                 {"keypoints", std::move(names)}});
      i = j;
    }
    images.push_back(Json{{"image_id", image.image_id},
                          {"name", image.name},
                          {"num_points2d", image.keypoints.size()},
                          {"annotations", std::move(annotations)}});
  }
  return Json{{"format", "seereach.colmap_keypoint_map"},
              {"format_version", 1},
              {"session_id", map.session_id},
              {"images", std::move(images)}};
}

ColmapKeypointMap ReadColmapKeypointMap(const fs::path& file) {
  const Json j = ReadJsonFile(file);
  RequireJsonSchema(j, "colmap_keypoint_map.schema.json", file.string());
  ColmapKeypointMap map;
  map.session_id = j["session_id"].get<std::string>();
  std::vector<Issue> issues;
  for (size_t i = 0; i < j["images"].size(); ++i) {
    const Json& ji = j["images"][i];
    ColmapKeypointMapImage image;
    image.image_id = ji["image_id"].get<int64_t>();
    image.name = ji["name"].get<std::string>();
    for (const Json& ja : ji["annotations"]) {
      ColmapKeypointRef ref;
      ref.annotation_id = ja["annotation_id"].get<int64_t>();
      ref.category = ja["category"].get<std::string>();
      if (!ja["instance_id"].is_null()) ref.instance_id = ja["instance_id"].get<int64_t>();
      for (const Json& name : ja["keypoints"]) {
        ref.keypoint = name.get<std::string>();
        image.keypoints.push_back(ref);
      }
    }
    const size_t declared = ji["num_points2d"].get<size_t>();
    if (declared != image.keypoints.size()) {
      issues.push_back(Issue{file.string(), "image " + std::to_string(image.image_id),
                             "/images/" + std::to_string(i) + "/num_points2d",
                             "num_points2d is " + std::to_string(declared) + " but the annotations list " +
                                 std::to_string(image.keypoints.size()) + " keypoints"});
    }
    if (map.FindImage(image.image_id) != nullptr) {
      issues.push_back(Issue{file.string(), "image " + std::to_string(image.image_id),
                             "/images/" + std::to_string(i) + "/image_id", "duplicate image_id"});
    }
    map.images.push_back(std::move(image));
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  return map;
}

// ------------------------------------------------------------ points3D

namespace {

std::vector<ColmapPoint3D> ReadColmapPoints3DTextFile(const fs::path& path) {
  const std::string file = path.string();
  const std::string text = ReadFileBytes(path);
  const std::vector<std::string_view> lines = SplitLines(text);
  std::vector<ColmapPoint3D> points;
  std::vector<Issue> issues;
  for (size_t i = 0; i < lines.size(); ++i) {
    if (IsBlankOrComment(lines[i])) continue;
    const int line = static_cast<int>(i + 1);
    const std::vector<std::string_view> tokens = SplitWhitespace(lines[i]);
    auto fail = [&](const std::string& message) { issues.push_back(Issue{file, LineItem(line), "", message}); };
    if (tokens.size() < 8 || (tokens.size() - 8) % 2 != 0) {
      fail("malformed point line: expected POINT3D_ID X Y Z R G B ERROR TRACK[] as (IMAGE_ID, POINT2D_IDX)");
      continue;
    }
    ColmapPoint3D p;
    p.line = line;
    double rgb[3];
    bool ok = ParseInt(tokens[0], &p.id) && p.id >= 0;
    for (int k = 0; k < 3 && ok; ++k) ok = ParseDouble(tokens[1 + k], &p.xyz[k]);
    for (int k = 0; k < 3 && ok; ++k) ok = ParseDouble(tokens[4 + k], &rgb[k]);
    ok = ok && ParseDouble(tokens[7], &p.error_px);
    for (size_t k = 8; k < tokens.size() && ok; k += 2) {
      int64_t image_id = 0, idx = 0;
      ok = ParseInt(tokens[k], &image_id) && ParseInt(tokens[k + 1], &idx) && image_id >= 0 &&
           image_id <= kMaxColmapId && idx >= 0 && idx <= std::numeric_limits<int>::max();
      p.track.emplace_back(image_id, static_cast<int>(idx));
    }
    if (!ok) {
      fail("point line holds a field that is not a finite number or a valid id/index");
      continue;
    }
    points.push_back(std::move(p));
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  return points;
}

// Binary layout (COLMAP's WritePoints3DBinary, little endian): uint64 count;
// per point uint64 id, 3 × double xyz, 3 × uint8 rgb, double error, uint64
// track length, then (uint32 image_id, uint32 point2D_idx) per element.
std::vector<ColmapPoint3D> ReadColmapPoints3DBinaryFile(const fs::path& path) {
  const std::string file = path.string();
  const std::string bytes = ReadFileBytes(path);
  size_t pos = 0;
  auto take = [&](auto* value) {
    if (pos + sizeof(*value) > bytes.size()) {
      throw InputError(Issue{file, "", "", "truncated at byte " + std::to_string(pos)});
    }
    std::memcpy(value, bytes.data() + pos, sizeof(*value));
    pos += sizeof(*value);
  };
  uint64_t count = 0;
  take(&count);
  // Each point needs at least 51 bytes; a larger count is a corrupt header.
  if (count > bytes.size() / 51) throw InputError(Issue{file, "", "", "point count exceeds the file size"});
  std::vector<ColmapPoint3D> points(count);
  for (ColmapPoint3D& p : points) {
    uint64_t id = 0, track_length = 0;
    uint8_t rgb[3];
    take(&id);
    for (int k = 0; k < 3; ++k) take(&p.xyz[k]);
    for (uint8_t& c : rgb) take(&c);
    take(&p.error_px);
    take(&track_length);
    if (track_length > (bytes.size() - pos) / 8) throw InputError(Issue{file, "", "", "track exceeds the file size"});
    p.id = static_cast<int64_t>(id);
    if (!p.xyz.allFinite() || !std::isfinite(p.error_px)) {
      throw InputError(Issue{file, "point " + std::to_string(id), "", "non-finite coordinates or error"});
    }
    for (uint64_t t = 0; t < track_length; ++t) {
      uint32_t image_id = 0, idx = 0;
      take(&image_id);
      take(&idx);
      p.track.emplace_back(image_id, static_cast<int>(idx));
    }
  }
  if (pos != bytes.size()) throw InputError(Issue{file, "", "", "trailing bytes after the last point"});
  return points;
}

}  // namespace

std::vector<ColmapPoint3D> ReadColmapPoints3D(const fs::path& model_dir) {
  const fs::path text = model_dir / kColmapPoints3DFile;
  const fs::path binary = model_dir / kColmapPoints3DBinaryFile;
  if (fs::is_regular_file(text)) return ReadColmapPoints3DTextFile(text);
  if (fs::is_regular_file(binary)) return ReadColmapPoints3DBinaryFile(binary);
  throw InputError(Issue{model_dir.string(), "", "", "holds neither points3D.txt nor points3D.bin"});
}

// ------------------------------------------------------------ database

int64_t ColmapPairId(int64_t image_id1, int64_t image_id2) {
  if (image_id1 > image_id2) std::swap(image_id1, image_id2);
  return image_id1 * kMaxColmapDatabaseImageId + image_id2;
}

namespace {

int ColmapModelCode(const std::string& model) {
  static const std::map<std::string, int> kCodes = {{"SIMPLE_PINHOLE", 0}, {"PINHOLE", 1}, {"SIMPLE_RADIAL", 2},
                                                    {"RADIAL", 3},         {"OPENCV", 4},  {"OPENCV_FISHEYE", 5},
                                                    {"FULL_OPENCV", 6}};
  return kCodes.at(model);
}

// Schema of COLMAP 3.8's Database::CreateTables, for the tables
// point_triangulator reads (descriptors is created empty so COLMAP's own
// tools accept the file).
constexpr const char* kColmapSchemaSql = R"sql(
CREATE TABLE cameras (camera_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, model INTEGER NOT NULL,
  width INTEGER NOT NULL, height INTEGER NOT NULL, params BLOB, prior_focal_length INTEGER NOT NULL);
CREATE TABLE images (image_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, name TEXT NOT NULL UNIQUE,
  camera_id INTEGER NOT NULL, prior_qw REAL, prior_qx REAL, prior_qy REAL, prior_qz REAL, prior_tx REAL,
  prior_ty REAL, prior_tz REAL, CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < 2147483647),
  FOREIGN KEY(camera_id) REFERENCES cameras(camera_id));
CREATE UNIQUE INDEX index_name ON images(name);
CREATE TABLE keypoints (image_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, cols INTEGER NOT NULL,
  data BLOB, FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE descriptors (image_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, cols INTEGER NOT NULL,
  data BLOB, FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE matches (pair_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, cols INTEGER NOT NULL,
  data BLOB);
CREATE TABLE two_view_geometries (pair_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL,
  cols INTEGER NOT NULL, data BLOB, config INTEGER NOT NULL, F BLOB, E BLOB, H BLOB, qvec BLOB, tvec BLOB);
)sql";

// A bunch's rim keypoints mark where its silhouette is in each view: a
// different 3D point in every view, so matching them across views would
// hand COLMAP false correspondences.
bool IsSilhouetteKeypoint(const std::string& category, const std::string& keypoint) {
  return category == "bunch" && keypoint.rfind("rim_", 0) == 0;
}

// COLMAP's TwoViewGeometry::CALIBRATED.
constexpr int kColmapCalibrated = 2;

// A prepared statement that finalises itself; every sqlite call is checked.
class SqliteDatabase {
 public:
  explicit SqliteDatabase(const fs::path& file) : file_(file.string()) {
    if (sqlite3_open_v2(file_.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr) != SQLITE_OK) {
      const std::string message = db_ != nullptr ? sqlite3_errmsg(db_) : "out of memory";
      sqlite3_close(db_);
      throw std::runtime_error("cannot create " + file_ + ": " + message);
    }
  }
  ~SqliteDatabase() { sqlite3_close(db_); }
  SqliteDatabase(const SqliteDatabase&) = delete;
  SqliteDatabase& operator=(const SqliteDatabase&) = delete;

  void Exec(const char* sql) {
    char* message = nullptr;
    if (sqlite3_exec(db_, sql, nullptr, nullptr, &message) != SQLITE_OK) {
      const std::string text = message != nullptr ? message : "unknown error";
      sqlite3_free(message);
      throw std::runtime_error("sqlite on " + file_ + ": " + text);
    }
  }
  sqlite3_stmt* Prepare(const char* sql) {
    sqlite3_stmt* stmt = nullptr;
    Check(sqlite3_prepare_v2(db_, sql, -1, &stmt, nullptr));
    return stmt;
  }
  void Check(int code) {
    if (code != SQLITE_OK && code != SQLITE_DONE && code != SQLITE_ROW) {
      throw std::runtime_error("sqlite on " + file_ + ": " + sqlite3_errmsg(db_));
    }
  }
  // Runs a statement whose parameters are bound, then resets it for reuse.
  void StepAndReset(sqlite3_stmt* stmt) {
    Check(sqlite3_step(stmt));
    Check(sqlite3_reset(stmt));
  }

 private:
  std::string file_;
  sqlite3* db_ = nullptr;
};

struct Statement {
  sqlite3_stmt* stmt = nullptr;
  ~Statement() { sqlite3_finalize(stmt); }
};

template <typename T>
void BindBlob(SqliteDatabase& db, sqlite3_stmt* stmt, int index, const std::vector<T>& values) {
  if (values.empty()) {
    db.Check(sqlite3_bind_null(stmt, index));
  } else {
    db.Check(sqlite3_bind_blob(stmt, index, values.data(), static_cast<int>(values.size() * sizeof(T)),
                               SQLITE_TRANSIENT));
  }
}

}  // namespace

ColmapDatabaseSummary WriteColmapDatabase(const Session& session, const ColmapKeypointMap& map,
                                          const fs::path& file) {
  if (fs::exists(file)) throw std::runtime_error(file.string() + " already exists");
  const std::string session_file = (session.root / kSessionFileName).string();
  std::vector<Issue> issues;
  for (size_t i = 0; i < session.views.size(); ++i) {
    if (session.views[i].id >= kMaxColmapDatabaseImageId) {
      issues.push_back(Issue{session_file, "view " + std::to_string(session.views[i].id),
                             "/views/" + std::to_string(i) + "/id",
                             "a COLMAP database holds image ids below 2^31 - 1"});
    }
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  if (map.images.size() != session.views.size()) {
    throw std::invalid_argument("WriteColmapDatabase: the keypoint map is not of this session");
  }
  const std::map<int64_t, std::vector<ExportedKeypoint>> by_view = ExportedKeypointsByView(session);

  ColmapDatabaseSummary summary;
  SqliteDatabase db(file);
  // The file lives in a staging directory until AtomicDirectory commits it,
  // so sqlite's own journal buys nothing; one transaction keeps it fast and
  // synchronous=FULL flushes it to disk at COMMIT, before the rename.
  db.Exec("PRAGMA journal_mode=OFF; PRAGMA synchronous=FULL;");
  db.Exec(kColmapSchemaSql);
  db.Exec("BEGIN TRANSACTION;");
  {
    Statement insert{db.Prepare(
        "INSERT INTO cameras(camera_id, model, width, height, params, prior_focal_length) "
        "VALUES(?, ?, ?, ?, ?, 1);")};
    for (const Camera& camera : session.cameras) {
      const ColmapCamera c = CameraToColmap(camera);
      db.Check(sqlite3_bind_int64(insert.stmt, 1, c.id));
      db.Check(sqlite3_bind_int(insert.stmt, 2, ColmapModelCode(c.model)));
      db.Check(sqlite3_bind_int(insert.stmt, 3, c.width));
      db.Check(sqlite3_bind_int(insert.stmt, 4, c.height));
      BindBlob(db, insert.stmt, 5, c.params);
      db.StepAndReset(insert.stmt);
      ++summary.num_cameras;
    }
  }
  // Keypoint rows per image and the keypoints of each identity, per image.
  using IdentityKey = std::tuple<std::string, int64_t, std::string>;
  std::map<IdentityKey, std::vector<std::pair<int64_t, uint32_t>>> identities;
  std::map<int64_t, Pose> cam_from_world;
  {
    Statement insert_image{db.Prepare(
        "INSERT INTO images(image_id, name, camera_id, prior_qw, prior_qx, prior_qy, prior_qz, prior_tx, "
        "prior_ty, prior_tz) VALUES(?, ?, ?, ?, ?, ?, ?, ?, ?, ?);")};
    Statement insert_keypoints{db.Prepare("INSERT INTO keypoints(image_id, rows, cols, data) VALUES(?, ?, 2, ?);")};
    for (size_t i = 0; i < session.views.size(); ++i) {
      const View& view = session.views[i];
      const ColmapKeypointMapImage& image = map.images[i];
      if (image.image_id != view.id) {
        throw std::invalid_argument("WriteColmapDatabase: the keypoint map is not of this session");
      }
      const Pose pose = view.world_from_cam.Inverse();
      cam_from_world[view.id] = pose;
      db.Check(sqlite3_bind_int64(insert_image.stmt, 1, view.id));
      db.Check(sqlite3_bind_text(insert_image.stmt, 2, image.name.c_str(), -1, SQLITE_TRANSIENT));
      db.Check(sqlite3_bind_int64(insert_image.stmt, 3, view.camera_id));
      const double prior[7] = {pose.rotation.w(),    pose.rotation.x(),    pose.rotation.y(), pose.rotation.z(),
                               pose.translation.x(), pose.translation.y(), pose.translation.z()};
      for (int k = 0; k < 7; ++k) db.Check(sqlite3_bind_double(insert_image.stmt, 4 + k, prior[k]));
      db.StepAndReset(insert_image.stmt);

      std::vector<float> xy;
      const auto it = by_view.find(view.id);
      const size_t n = it == by_view.end() ? 0 : it->second.size();
      if (n != image.keypoints.size()) {
        throw std::invalid_argument("WriteColmapDatabase: the keypoint map is not of this session");
      }
      std::set<IdentityKey> seen;
      for (size_t k = 0; k < n; ++k) {
        const Keypoint& kp = it->second[k].annotation->keypoints[it->second[k].index];
        // COLMAP's pixel convention, as in images.txt.
        xy.push_back(static_cast<float>(kp.x + 0.5));
        xy.push_back(static_cast<float>(kp.y + 0.5));
        const ColmapKeypointRef& ref = image.keypoints[k];
        if (!ref.instance_id || ref.keypoint.empty() || IsSilhouetteKeypoint(ref.category, ref.keypoint)) continue;
        IdentityKey key{ref.category, *ref.instance_id, ref.keypoint};
        // A view that annotates one instance twice matches only its first copy.
        if (!seen.insert(key).second) continue;
        identities[key].emplace_back(view.id, static_cast<uint32_t>(k));
      }
      db.Check(sqlite3_bind_int64(insert_keypoints.stmt, 1, view.id));
      db.Check(sqlite3_bind_int64(insert_keypoints.stmt, 2, static_cast<int64_t>(n)));
      BindBlob(db, insert_keypoints.stmt, 3, xy);
      db.StepAndReset(insert_keypoints.stmt);
      ++summary.num_images;
      summary.num_keypoints += static_cast<int>(n);
    }
  }
  // pair id -> (idx in the smaller image id, idx in the larger).
  std::map<int64_t, std::vector<uint32_t>> pairs;
  for (const auto& [key, observations] : identities) {
    for (size_t a = 0; a < observations.size(); ++a) {
      for (size_t b = a + 1; b < observations.size(); ++b) {
        auto first = observations[a], second = observations[b];
        if (first.first > second.first) std::swap(first, second);
        std::vector<uint32_t>& m = pairs[ColmapPairId(first.first, second.first)];
        m.push_back(first.second);
        m.push_back(second.second);
      }
    }
  }
  {
    Statement insert_matches{db.Prepare("INSERT INTO matches(pair_id, rows, cols, data) VALUES(?, ?, 2, ?);")};
    Statement insert_geometry{db.Prepare(
        "INSERT INTO two_view_geometries(pair_id, rows, cols, data, config, F, E, H, qvec, tvec) "
        "VALUES(?, ?, 2, ?, ?, NULL, ?, NULL, ?, ?);")};
    for (const auto& [pair_id, matches] : pairs) {
      const int64_t rows = static_cast<int64_t>(matches.size() / 2);
      db.Check(sqlite3_bind_int64(insert_matches.stmt, 1, pair_id));
      db.Check(sqlite3_bind_int64(insert_matches.stmt, 2, rows));
      BindBlob(db, insert_matches.stmt, 3, matches);
      db.StepAndReset(insert_matches.stmt);

      const Pose& cam1 = cam_from_world.at(pair_id / kMaxColmapDatabaseImageId);
      const Pose& cam2 = cam_from_world.at(pair_id % kMaxColmapDatabaseImageId);
      // cam2_from_cam1 = cam2_from_world * world_from_cam1.
      const Eigen::Quaterniond q = (cam2.rotation * cam1.rotation.conjugate()).normalized();
      const Eigen::Vector3d t = cam2.translation - q * cam1.translation;
      Eigen::Matrix3d t_cross;
      t_cross << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
      const Eigen::Matrix3d essential = t_cross * q.toRotationMatrix();
      // Column-major, as COLMAP writes its Eigen::Matrix3d blobs.
      const std::vector<double> e(essential.data(), essential.data() + 9);
      const std::vector<double> qvec = {q.w(), q.x(), q.y(), q.z()};
      const std::vector<double> tvec = {t.x(), t.y(), t.z()};
      db.Check(sqlite3_bind_int64(insert_geometry.stmt, 1, pair_id));
      db.Check(sqlite3_bind_int64(insert_geometry.stmt, 2, rows));
      BindBlob(db, insert_geometry.stmt, 3, matches);
      db.Check(sqlite3_bind_int(insert_geometry.stmt, 4, kColmapCalibrated));
      BindBlob(db, insert_geometry.stmt, 5, e);
      BindBlob(db, insert_geometry.stmt, 6, qvec);
      BindBlob(db, insert_geometry.stmt, 7, tvec);
      db.StepAndReset(insert_geometry.stmt);
      ++summary.num_image_pairs;
      summary.num_matches += rows;
    }
  }
  db.Exec("COMMIT;");
  return summary;
}

// ------------------------------------------------------------------ import

bool ColmapImportOptions::IsValid(std::string* error) const {
  if (model_dir.empty()) *error = "--model is required";
  else if (images_dir.empty()) *error = "--images is required";
  else if (output_dir.empty()) *error = "--out is required";
  else if (pose_sigma_rotation_deg.has_value() != pose_sigma_translation_mm.has_value()) {
    *error = "give both --pose-sigma-rot-deg and --pose-sigma-trans-mm, or neither";
  } else if (pose_sigma_rotation_deg &&
             !(std::isfinite(*pose_sigma_rotation_deg) && *pose_sigma_rotation_deg >= 0 &&
               std::isfinite(*pose_sigma_translation_mm) && *pose_sigma_translation_mm >= 0)) {
    *error = "pose sigmas must be finite and non-negative";
  } else {
    return true;
  }
  return false;
}

std::string ColmapImportSummary::ToString() const {
  std::string models;
  for (const std::string& m : source_models) models += (models.empty() ? "" : ", ") + m;
  return "imported " + std::to_string(num_views) + " views, " + std::to_string(num_cameras) +
         " cameras (" + models + "); images: " + std::to_string(num_hard_linked) +
         " hard-linked, " + std::to_string(num_copied) + " copied";
}

ColmapImportSummary ImportColmapModel(const ColmapImportOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("import colmap: " + error);
  if (!options.overwrite && fs::exists(options.output_dir)) {
    throw UsageError("output " + options.output_dir.string() +
                     " already exists; choose another path or pass --overwrite");
  }
  const ColmapModel model = ReadColmapTextModel(options.model_dir);
  const std::string images_file = (options.model_dir / kColmapImagesFile).string();
  const std::string cameras_file = (options.model_dir / kColmapCamerasFile).string();
  if (!fs::is_directory(options.images_dir)) {
    throw InputError(Issue{options.images_dir.string(), "", "", "image directory does not exist"});
  }
  std::vector<Issue> issues;
  for (const ColmapImage& image : model.images) {
    const fs::path src = options.images_dir / image.name;
    if (!fs::is_regular_file(src)) {
      issues.push_back(Issue{images_file, LineItem(image.line), "",
                             "image " + std::to_string(image.id) + ": " + image.name +
                                 " is missing from " + options.images_dir.string()});
    }
  }
  if (!issues.empty()) throw InputError(std::move(issues));

  Session session;
  session.session_id = options.session_id;
  if (session.session_id.empty()) {
    fs::path out = options.output_dir;
    if (out.filename().empty()) out = out.parent_path();
    session.session_id = out.filename().string();
  }
  if (session.session_id.empty() || session.session_id == "." || session.session_id == "..") {
    session.session_id = "colmap";
  }
  session.provenance = Json{{"source", "colmap"},
                            {"tool", "seereach import colmap"},
                            {"tool_version", SEEREACH_VERSION},
                            {"model", fs::absolute(options.model_dir).lexically_normal().string()},
                            {"images", fs::absolute(options.images_dir).lexically_normal().string()}};
  ColmapImportSummary summary;
  for (const ColmapCamera& c : model.cameras) {
    session.cameras.push_back(CameraFromColmap(c, cameras_file));
    summary.source_models.push_back(c.model);
  }
  std::optional<Matrix6d> covariance;
  if (options.pose_sigma_rotation_deg) {
    const double sr = *options.pose_sigma_rotation_deg * std::numbers::pi / 180.0;
    const double st = *options.pose_sigma_translation_mm / 1000.0;
    Matrix6d cov = Matrix6d::Zero();
    cov.diagonal() << sr * sr, sr * sr, sr * sr, st * st, st * st, st * st;
    covariance = cov;
  }
  for (const ColmapImage& image : model.images) {
    View view;
    view.id = image.id;
    view.camera_id = image.camera_id;
    view.image = (fs::path("images") / image.name).generic_string();
    view.world_from_cam = WorldFromCamFromColmap(image);
    view.pose_covariance = covariance;
    session.views.push_back(std::move(view));
  }

  AtomicDirectory dir(options.output_dir, options.overwrite);
  for (const ColmapImage& image : model.images) {
    // Link the file itself, not a symlink that may be relative to elsewhere.
    const fs::path src = fs::canonical(options.images_dir / image.name);
    const fs::path dst = dir.staging() / "images" / image.name;
    fs::create_directories(dst.parent_path());
    std::error_code ec;
    fs::create_hard_link(src, dst, ec);
    if (!ec) {
      ++summary.num_hard_linked;
      continue;
    }
    fs::copy_file(src, dst, ec);
    if (ec) {
      throw std::runtime_error("cannot copy " + src.string() + " to " + dst.string() + ": " +
                               ec.message());
    }
    ++summary.num_copied;
  }
  SaveSession(session, dir.staging());
  dir.Commit();
  summary.num_cameras = static_cast<int>(session.cameras.size());
  summary.num_views = static_cast<int>(session.views.size());
  return summary;
}

// ------------------------------------------------------------------ export

bool ColmapExportOptions::IsValid(std::string* error) const {
  if (session_dir.empty()) *error = "the session directory is required";
  else if (output_dir.empty()) *error = "--out is required";
  else return true;
  return false;
}

std::string ColmapExportSummary::ToString() const {
  return "exported " + std::to_string(num_images) + " images, " + std::to_string(num_cameras) +
         " cameras, " + std::to_string(num_points2d) +
         " 2D keypoints; image names are relative to " +
         (image_root.empty() ? std::string("the session directory")
                             : "SESSION/" + image_root) +
         (database ? "; database: " + std::to_string(database->num_keypoints) + " keypoints, " +
                         std::to_string(database->num_image_pairs) + " image pairs, " +
                         std::to_string(database->num_matches) + " matches"
                   : std::string());
}

ColmapExportSummary ExportColmapModel(const ColmapExportOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("export colmap: " + error);
  if (!options.overwrite && fs::exists(options.output_dir)) {
    throw UsageError("output " + options.output_dir.string() +
                     " already exists; choose another path or pass --overwrite");
  }
  const Session session = LoadSession(options.session_dir);
  const std::string session_file = (options.session_dir / kSessionFileName).string();
  std::vector<Issue> issues;
  for (size_t i = 0; i < session.cameras.size(); ++i) {
    if (session.cameras[i].id > kMaxColmapId) {
      issues.push_back(Issue{session_file, "camera " + std::to_string(session.cameras[i].id),
                             "/cameras/" + std::to_string(i) + "/id",
                             "COLMAP camera ids must be below 2^32"});
    }
  }
  for (size_t i = 0; i < session.views.size(); ++i) {
    if (session.views[i].id > kMaxColmapId) {
      issues.push_back(Issue{session_file, "view " + std::to_string(session.views[i].id),
                             "/views/" + std::to_string(i) + "/id",
                             "COLMAP image ids must be below 2^32"});
    }
  }
  if (!issues.empty()) throw InputError(std::move(issues));

  ColmapExportSummary summary;
  bool all_under_images = true;
  for (const View& v : session.views) all_under_images &= v.image.rfind("images/", 0) == 0;
  const std::string prefix = all_under_images ? "images/" : "";
  summary.image_root = all_under_images ? "images" : "";
  const std::string images_text = ColmapImagesText(session, prefix, !options.write_database);

  AtomicDirectory dir(options.output_dir, options.overwrite);
  const fs::path model_dir = options.write_database ? dir.staging() / kColmapSparseDir : dir.staging();
  fs::create_directories(model_dir);
  AtomicWriteFile(model_dir / kColmapCamerasFile, ColmapCamerasText(session));
  AtomicWriteFile(model_dir / kColmapImagesFile, images_text);
  AtomicWriteFile(model_dir / kColmapPoints3DFile, ColmapPoints3DText());
  if (options.write_database) {
    const ColmapKeypointMap map = BuildColmapKeypointMap(session, prefix);
    summary.database = WriteColmapDatabase(session, map, dir.staging() / kColmapDatabaseFile);
    WriteJsonFile(dir.staging() / kColmapKeypointMapFile, ColmapKeypointMapToJson(map));
  }
  dir.Commit();

  summary.num_cameras = static_cast<int>(session.cameras.size());
  summary.num_images = static_cast<int>(session.views.size());
  if (session.annotations) {
    for (const KeypointAnnotation& a : session.annotations->annotations) {
      if (!session.FindView(a.view_id)) continue;
      for (const Keypoint& k : a.keypoints) summary.num_points2d += k.visibility > 0;
    }
  }
  return summary;
}

}  // namespace seereach
