#include "io/colmap_io.h"

#include <algorithm>
#include <bit>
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
#include "core/image_io.h"
#include "core/keypoints.h"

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

// For messages: six significant digits.
std::string ShortDouble(double value) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.6g", value);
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
  for (const fs::path& part : p)
    if (part == "..") return false;
  return true;
}

// Focal lengths at the front of the parameters: 0 for EQUIRECTANGULAR, 1 for
// the single-focal models, else fx and fy.
int ColmapNumFocals(const std::string& model) {
  if (model == "EQUIRECTANGULAR") return 0;
  static const std::set<std::string> kSingle = {"SIMPLE_PINHOLE",        "SIMPLE_RADIAL",  "RADIAL",
                                                "SIMPLE_RADIAL_FISHEYE", "RADIAL_FISHEYE", "SIMPLE_DIVISION",
                                                "SIMPLE_FISHEYE"};
  return kSingle.count(model) ? 1 : 2;
}

// The checks of a camera's values that the text and binary readers share;
// each problem is one message (without the "camera N: " prefix).
std::vector<std::string> CheckColmapCameraValues(const ColmapCamera& cam, int64_t width, int64_t height) {
  std::vector<std::string> problems;
  if (width < 1 || height < 1 || width > 65535 || height > 65535) {
    problems.push_back("WIDTH and HEIGHT must be integers in [1, 65535], found " + std::to_string(width) + " " +
                       std::to_string(height));
  }
  for (size_t k = 0; k < cam.params.size(); ++k) {
    if (!std::isfinite(cam.params[k])) {
      problems.push_back("parameter " + std::to_string(k + 1) + " is not a finite number");
      return problems;
    }
  }
  const int num_focals = ColmapNumFocals(cam.model);
  for (int k = 0; k < num_focals && k < static_cast<int>(cam.params.size()); ++k) {
    if (!(cam.params[k] > 0)) {
      problems.push_back("focal length must be positive, found " + FormatDouble(cam.params[k]));
      break;
    }
  }
  return problems;
}

std::string KnownModelNames() {
  std::string names;
  for (const ColmapCameraModelInfo& m : kColmapCameraModels) names += (names.empty() ? "" : ", ") + std::string(m.name);
  return names;
}

constexpr std::string_view kUtf8Bom = "\xEF\xBB\xBF";

// The bytes of a text model file. A UTF-8 byte order mark (which COLMAP
// neither writes nor reads, and which editors do not show) is reported and
// skipped, so the rest of the file is still checked.
std::string ReadColmapTextFile(const fs::path& path, std::vector<Issue>* issues) {
  std::string text = ReadFileBytes(path);
  if (std::string_view(text).substr(0, kUtf8Bom.size()) == kUtf8Bom) {
    issues->push_back(Issue{path.string(), LineItem(1), "",
                            "the file starts with a UTF-8 byte order mark (BOM, bytes EF BB BF, invisible in "
                            "most editors), which COLMAP neither writes nor reads; save the file as UTF-8 "
                            "without BOM"});
    text.erase(0, kUtf8Bom.size());
  }
  return text;
}

// An image line: IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID with a unit
// quaternion, then a NAME that is not a number. Used to recognise an image
// line where a POINTS2D line should be (2D points practically never form a
// unit quaternion followed by a non-number).
bool LooksLikeImageLine(const std::vector<std::string_view>& tokens) {
  if (tokens.size() < 10) return false;
  int64_t id = 0;
  double v[7];
  if (!ParseInt(tokens[0], &id) || !ParseInt(tokens[8], &id) || ParseDouble(tokens[9], &v[0])) return false;
  for (int k = 0; k < 7; ++k) {
    if (!ParseDouble(tokens[1 + k], &v[k])) return false;
  }
  return std::abs(std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + v[3] * v[3]) - 1.0) <= kQuaternionRejectTolerance;
}

}  // namespace

std::string ColmapCamera::Item() const {
  if (line > 0) return LineItem(line);
  if (!record.empty()) return record;
  return "camera " + std::to_string(id);
}

std::string ColmapImage::Item() const {
  if (line > 0) return LineItem(line);
  if (!record.empty()) return record;
  return "image " + std::to_string(id);
}

std::optional<int> ColmapModelNumParams(const std::string& model) {
  for (const ColmapCameraModelInfo& m : kColmapCameraModels) {
    if (model == m.name) return m.num_params;
  }
  return std::nullopt;
}

std::vector<ColmapCamera> ReadColmapCamerasText(const fs::path& path) {
  const std::string file = path.string();
  std::vector<Issue> issues;
  const std::string text = ReadColmapTextFile(path, &issues);
  const std::vector<std::string_view> lines = SplitLines(text);
  std::vector<ColmapCamera> cameras;
  for (size_t i = 0; i < lines.size(); ++i) {
    if (IsBlankOrComment(lines[i])) continue;
    const int line = static_cast<int>(i + 1);
    auto fail = [&](const std::string& message) { issues.push_back(Issue{file, LineItem(line), "", message}); };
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
    if (!ParseInt(tokens[2], &width) || !ParseInt(tokens[3], &height)) {
      fail(where + "WIDTH and HEIGHT must be integers in [1, 65535], found '" + std::string(tokens[2]) + "' '" +
           std::string(tokens[3]) + "'");
      continue;
    }
    const std::optional<int> num_params = ColmapModelNumParams(cam.model);
    if (!num_params) {
      fail(where + "unknown camera model '" + cam.model + "' (COLMAP defines " + KnownModelNames() + ")");
      continue;
    }
    const size_t found = tokens.size() - 4;
    if (found != static_cast<size_t>(*num_params)) {
      fail(where + "camera model " + cam.model + " takes " + std::to_string(*num_params) + " parameters, found " +
           std::to_string(found));
      continue;
    }
    bool ok = true;
    for (size_t k = 4; k < tokens.size() && ok; ++k) {
      double value = 0;
      if (!ParseDouble(tokens[k], &value)) {
        fail(where + "parameter " + std::to_string(k - 3) + " '" + std::string(tokens[k]) + "' is not a finite number");
        ok = false;
      }
      cam.params.push_back(value);
    }
    if (!ok) continue;
    const std::vector<std::string> problems = CheckColmapCameraValues(cam, width, height);
    for (const std::string& problem : problems) fail(where + problem);
    ok = problems.empty();
    cam.width = static_cast<int>(width);
    cam.height = static_cast<int>(height);
    if (ok) cameras.push_back(std::move(cam));
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  return cameras;
}

std::vector<ColmapImage> ReadColmapImagesText(const fs::path& path) {
  const std::string file = path.string();
  std::vector<Issue> issues;
  const std::string text = ReadColmapTextFile(path, &issues);
  const std::vector<std::string_view> lines = SplitLines(text);
  std::vector<ColmapImage> images;
  for (size_t i = 0; i < lines.size(); ++i) {
    if (IsBlankOrComment(lines[i])) continue;
    const int line = static_cast<int>(i + 1);
    auto fail = [&](int at, const std::string& message) { issues.push_back(Issue{file, LineItem(at), "", message}); };
    // As in COLMAP, the line after an image line is always its POINTS2D
    // line (possibly empty). Only when that line is itself an image line is
    // the POINTS2D line taken as missing (and the next image read from it).
    const size_t points_index = i + 1;
    const bool has_points_line = points_index < lines.size();
    const std::vector<std::string_view> next_tokens =
        has_points_line ? SplitWhitespace(lines[points_index]) : std::vector<std::string_view>();
    const bool points_line_missing = !has_points_line || LooksLikeImageLine(next_tokens);
    if (!points_line_missing) i = points_index;

    const std::vector<std::string_view> tokens = SplitWhitespace(lines[line - 1]);
    if (tokens.size() > 10 && LooksLikeImageLine(tokens)) {
      // NAME runs to the end of the line: a name with spaces.
      const std::string_view text_line = lines[line - 1];
      std::string name(text_line.substr(static_cast<size_t>(tokens[9].data() - text_line.data())));
      name.erase(name.find_last_not_of(" \t") + 1);
      fail(line, "image " + std::string(tokens[0]) + ": NAME '" + name +
                     "' contains a space; COLMAP text models cannot hold names with spaces (fields are "
                     "separated by spaces, so this line has " +
                     std::to_string(tokens.size()) +
                     " fields instead of 10); rename the image, or import the binary model (images.bin), "
                     "which can hold such names");
      continue;
    }
    if (tokens.size() != 10) {
      fail(line,
           "malformed image line: expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME "
           "(10 fields), found " +
               std::to_string(tokens.size()) + "; every image line is followed by a POINTS2D line, which may be empty");
      continue;
    }
    ColmapImage image;
    image.line = line;
    if (!ParseInt(tokens[0], &image.id) || image.id < 0 || image.id > kMaxColmapId) {
      fail(line, "IMAGE_ID '" + std::string(tokens[0]) + "' is not an integer in [0, 2^32)");
      continue;
    }
    const std::string where = "image " + std::to_string(image.id) + ": ";
    if (points_line_missing) {
      if (has_points_line) {
        fail(line, where + "the POINTS2D line is missing: line " + std::to_string(line + 1) +
                       ", right after this image line, is the image line of image " + std::string(next_tokens[0]) +
                       ". Every image line is followed by its POINTS2D line, empty when the image has no "
                       "2D points; a tool or editor that drops empty lines writes such files");
      } else {
        fail(line, where +
                       "the file ends after this image line, without its POINTS2D line. Every image "
                       "line is followed by one (empty when the image has no 2D points), so the file may be "
                       "truncated; if it is complete, end it with an empty line");
      }
      continue;
    }
    static const char* kNames[7] = {"QW", "QX", "QY", "QZ", "TX", "TY", "TZ"};
    double v[7];
    bool ok = true;
    for (int k = 0; k < 7 && ok; ++k) {
      if (!ParseDouble(tokens[1 + k], &v[k])) {
        fail(line, where + kNames[k] + " '" + std::string(tokens[1 + k]) + "' is not a finite number");
        ok = false;
      }
    }
    if (!ok) continue;
    if (!ParseInt(tokens[8], &image.camera_id) || image.camera_id < 0 || image.camera_id > kMaxColmapId) {
      fail(line, where + "CAMERA_ID '" + std::string(tokens[8]) + "' is not an integer in [0, 2^32)");
      continue;
    }
    image.name = std::string(tokens[9]);
    if (!IsSafeRelativePath(image.name)) {
      fail(line, where + "NAME '" + image.name + "' must be a relative path that stays inside the image directory");
      continue;
    }
    Eigen::Quaterniond q(v[0], v[1], v[2], v[3]);
    const double norm = q.norm();
    if (std::abs(norm - 1.0) > kQuaternionRejectTolerance) {
      fail(line, where + "quaternion QW QX QY QZ is not unit (norm " + ShortDouble(norm) + ", tolerance 1e-3)");
      continue;
    }
    image.cam_from_world_rotation = q.normalized();
    image.cam_from_world_translation = Eigen::Vector3d(v[4], v[5], v[6]);

    const int pline = line + 1;
    const std::vector<std::string_view>& pts = next_tokens;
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
    images.push_back(std::move(image));
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  return images;
}

namespace {

// The checks across cameras and images that text and binary models share:
// unique ids and names, images of known cameras, cameras seereach can use.
void CheckColmapModelAcrossFiles(const ColmapModel& model, const std::string& cameras_file,
                                 const std::string& images_file, std::vector<Issue>* issues) {
  std::map<int64_t, std::string> camera_items;
  for (const ColmapCamera& cam : model.cameras) {
    const auto [it, inserted] = camera_items.emplace(cam.id, cam.Item());
    if (!inserted) {
      issues->push_back(
          Issue{cameras_file, cam.Item(), "",
                "camera " + std::to_string(cam.id) + ": duplicate CAMERA_ID (first at " + it->second + ")"});
    }
    try {
      CameraFromColmap(cam, cameras_file);
    } catch (const InputError& e) {
      issues->insert(issues->end(), e.issues().begin(), e.issues().end());
    }
  }
  std::map<int64_t, std::string> image_items;
  std::map<std::string, std::string> name_items;
  for (const ColmapImage& image : model.images) {
    const std::string where = "image " + std::to_string(image.id) + ": ";
    const auto [it, inserted] = image_items.emplace(image.id, image.Item());
    if (!inserted) {
      issues->push_back(
          Issue{images_file, image.Item(), "", where + "duplicate IMAGE_ID (first at " + it->second + ")"});
    }
    const auto [nit, name_inserted] = name_items.emplace(image.name, image.Item());
    if (!name_inserted) {
      issues->push_back(
          Issue{images_file, image.Item(), "", where + "NAME " + image.name + " is already used at " + nit->second});
    }
    if (!camera_items.count(image.camera_id)) {
      issues->push_back(Issue{images_file, image.Item(), "",
                              where + "CAMERA_ID " + std::to_string(image.camera_id) + " is not in " + cameras_file});
    }
  }
  if (model.cameras.empty()) {
    issues->push_back(Issue{cameras_file, "", "", "no cameras; a session needs at least one"});
  }
  if (model.images.empty()) {
    issues->push_back(Issue{images_file, "", "", "no images; a session needs at least one view"});
  }
}

void AppendIssues(const InputError& e, std::vector<Issue>* issues) {
  issues->insert(issues->end(), e.issues().begin(), e.issues().end());
}

}  // namespace

ColmapModel ReadColmapTextModel(const fs::path& model_dir) {
  if (!fs::is_directory(model_dir)) {
    throw InputError(Issue{model_dir.string(), "", "", "COLMAP model directory does not exist"});
  }
  const fs::path cameras_path = model_dir / kColmapCamerasFile;
  const fs::path images_path = model_dir / kColmapImagesFile;
  for (const fs::path& p : {cameras_path, images_path}) {
    if (!fs::is_regular_file(p)) {
      throw InputError(Issue{p.string(), "", "",
                             "missing; a COLMAP model directory holds cameras.txt and images.txt (text "
                             "model) or cameras.bin and images.bin (binary model)"});
    }
  }
  ColmapModel model;
  std::vector<Issue> issues;
  // Both files are parsed before either error is thrown, so one run reports all.
  try {
    model.cameras = ReadColmapCamerasText(cameras_path);
  } catch (const InputError& e) {
    AppendIssues(e, &issues);
  }
  try {
    model.images = ReadColmapImagesText(images_path);
  } catch (const InputError& e) {
    AppendIssues(e, &issues);
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  CheckColmapModelAcrossFiles(model, cameras_path.string(), images_path.string(), &issues);
  if (!issues.empty()) throw InputError(std::move(issues));
  return model;
}

// ------------------------------------------------------------ binary models

namespace {

static_assert(std::endian::native == std::endian::little,
              "COLMAP binary models are little endian; reading them assumes a little-endian host");

// Sequential reads from the bytes of one binary file. Running out of bytes
// throws InputError naming the file, the record being read and the offset:
// after that nothing in the file can be framed.
class BinaryCursor {
 public:
  BinaryCursor(std::string file, std::string bytes) : file_(std::move(file)), bytes_(std::move(bytes)) {}

  size_t pos() const { return pos_; }
  size_t remaining() const { return bytes_.size() - pos_; }
  const std::string& file() const { return file_; }

  template <typename T>
  T Read(const std::string& item, const char* what) {
    if (remaining() < sizeof(T)) {
      throw InputError(Issue{file_, item, "",
                             std::string("truncated: ") + what + " at byte " + std::to_string(pos_) + " needs " +
                                 std::to_string(sizeof(T)) + " bytes, the file has " + std::to_string(remaining()) +
                                 " left"});
    }
    T value;
    std::memcpy(&value, bytes_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return value;
  }

  double ReadDouble(const std::string& item, const char* what) { return Read<double>(item, what); }

  // A NUL-terminated string.
  std::string ReadCString(const std::string& item, const char* what) {
    const size_t end = bytes_.find('\0', pos_);
    if (end == std::string::npos) {
      throw InputError(Issue{file_, item, "",
                             std::string("truncated: ") + what + " starting at byte " + std::to_string(pos_) +
                                 " has no terminating NUL byte before the end of the file"});
    }
    std::string out = bytes_.substr(pos_, end - pos_);
    pos_ = end + 1;
    return out;
  }

  // A record count, checked against the bytes left (each record needs at
  // least min_record_bytes), so a corrupt count cannot exhaust memory.
  uint64_t ReadCount(const std::string& item, const char* what, size_t min_record_bytes) {
    const size_t at = pos_;
    const uint64_t count = Read<uint64_t>(item, what);
    if (count > remaining() / min_record_bytes) {
      throw InputError(Issue{file_, item, "",
                             std::string(what) + " at byte " + std::to_string(at) + " is " + std::to_string(count) +
                                 ", but the " + std::to_string(remaining()) + " bytes left hold at most " +
                                 std::to_string(remaining() / min_record_bytes) +
                                 "; the file is corrupt or not a COLMAP binary model file"});
    }
    return count;
  }

  // After the last record: leftover bytes mean the file is not what its
  // header says.
  void ExpectEnd(std::vector<Issue>* issues) const {
    if (remaining() != 0) {
      issues->push_back(Issue{file_, "", "",
                              std::to_string(remaining()) + " bytes after the last record (byte " +
                                  std::to_string(pos_) +
                                  " on); the file is corrupt or not this kind of COLMAP "
                                  "binary model file"});
    }
  }

 private:
  std::string file_;
  std::string bytes_;
  size_t pos_ = 0;
};

std::string RecordItem(uint64_t index, size_t byte) {
  return "record " + std::to_string(index + 1) + " at byte " + std::to_string(byte);
}

// qw qx qy qz tx ty tz, as every COLMAP binary file stores a rigid transform;
// nullopt with a message when not finite or the quaternion is not unit.
std::optional<Pose> ReadBinaryPose(BinaryCursor& in, const std::string& item, const char* what, std::string* problem) {
  double v[7];
  for (double& x : v) x = in.ReadDouble(item, what);
  for (int k = 0; k < 7; ++k) {
    if (!std::isfinite(v[k])) {
      static const char* kNames[7] = {"QW", "QX", "QY", "QZ", "TX", "TY", "TZ"};
      *problem = std::string(what) + ": " + kNames[k] + " is not a finite number";
      return std::nullopt;
    }
  }
  const Eigen::Quaterniond q(v[0], v[1], v[2], v[3]);
  if (std::abs(q.norm() - 1.0) > kQuaternionRejectTolerance) {
    *problem =
        std::string(what) + ": quaternion QW QX QY QZ is not unit (norm " + ShortDouble(q.norm()) + ", tolerance 1e-3)";
    return std::nullopt;
  }
  Pose pose;
  pose.rotation = q.normalized();
  pose.translation = Eigen::Vector3d(v[4], v[5], v[6]);
  return pose;
}

// COLMAP's point3D_t: uint64 with the maximum meaning "no 3D point".
constexpr uint64_t kColmapInvalidPoint3DId = std::numeric_limits<uint64_t>::max();

// Thrown after recording a problem that leaves the rest of a binary file
// unframeable.
struct StopParsing {};

// COLMAP's SensorType.
constexpr int kColmapSensorCamera = 0;
constexpr int kColmapSensorImu = 1;

}  // namespace

// cameras.bin: uint64 count; per camera uint32 camera_id, int32 model_id,
// uint64 width, uint64 height, then the model's parameters as doubles.
std::vector<ColmapCamera> ReadColmapCamerasBinary(const fs::path& path) {
  BinaryCursor in(path.string(), ReadFileBytes(path));
  std::vector<ColmapCamera> cameras;
  std::vector<Issue> issues;
  try {
    const uint64_t count = in.ReadCount("", "camera count", 24);
    for (uint64_t i = 0; i < count; ++i) {
      ColmapCamera cam;
      cam.record = RecordItem(i, in.pos());
      cam.id = in.Read<uint32_t>(cam.record, "CAMERA_ID");
      const int32_t model_id = in.Read<int32_t>(cam.record, "model id");
      const std::string where = "camera " + std::to_string(cam.id) + ": ";
      constexpr int kNumModels = static_cast<int>(std::size(kColmapCameraModels));
      if (model_id < 0 || model_id >= kNumModels) {
        // The parameter count is unknown, so nothing after this can be read.
        issues.push_back(Issue{
            in.file(), cam.record, "",
            where + "model id " + std::to_string(model_id) + " is not a COLMAP camera model (COLMAP defines ids 0 to " +
                std::to_string(kNumModels - 1) + ": " + KnownModelNames() + "); the rest of the file cannot be read"});
        throw StopParsing{};
      }
      cam.model = kColmapCameraModels[model_id].name;
      const uint64_t width = in.Read<uint64_t>(cam.record, "WIDTH");
      const uint64_t height = in.Read<uint64_t>(cam.record, "HEIGHT");
      for (int k = 0; k < kColmapCameraModels[model_id].num_params; ++k) {
        cam.params.push_back(in.ReadDouble(cam.record, "camera parameter"));
      }
      constexpr uint64_t kMaxInt64 = std::numeric_limits<int64_t>::max();
      const int64_t w = static_cast<int64_t>(std::min(width, kMaxInt64));
      const int64_t h = static_cast<int64_t>(std::min(height, kMaxInt64));
      const std::vector<std::string> problems = CheckColmapCameraValues(cam, w, h);
      for (const std::string& problem : problems) issues.push_back(Issue{in.file(), cam.record, "", where + problem});
      cam.width = static_cast<int>(std::min<int64_t>(w, 65535));
      cam.height = static_cast<int>(std::min<int64_t>(h, 65535));
      if (problems.empty()) cameras.push_back(std::move(cam));
    }
    in.ExpectEnd(&issues);
  } catch (const InputError& e) {
    AppendIssues(e, &issues);
  } catch (const StopParsing&) {
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  return cameras;
}

// images.bin: uint64 count; per image uint32 image_id, cam_from_world as
// qw qx qy qz tx ty tz (doubles), uint32 camera_id, the NUL-terminated name,
// uint64 number of 2D points, then per point double x, double y, uint64
// point3D_id (2^64 - 1: none).
std::vector<ColmapImage> ReadColmapImagesBinary(const fs::path& path) {
  BinaryCursor in(path.string(), ReadFileBytes(path));
  std::vector<ColmapImage> images;
  std::vector<Issue> issues;
  try {
    const uint64_t count = in.ReadCount("", "image count", 4 + 56 + 4 + 1 + 8);
    for (uint64_t i = 0; i < count; ++i) {
      ColmapImage image;
      image.record = RecordItem(i, in.pos());
      image.id = in.Read<uint32_t>(image.record, "IMAGE_ID");
      const std::string where = "image " + std::to_string(image.id) + ": ";
      std::vector<std::string> problems;
      std::string pose_problem;
      const std::optional<Pose> pose = ReadBinaryPose(in, image.record, "cam_from_world", &pose_problem);
      if (!pose) problems.push_back(pose_problem);
      image.camera_id = in.Read<uint32_t>(image.record, "CAMERA_ID");
      image.name = in.ReadCString(image.record, "NAME");
      if (image.name.empty()) {
        problems.push_back("NAME is empty");
      } else if (!IsSafeRelativePath(image.name)) {
        problems.push_back("NAME '" + image.name + "' must be a relative path that stays inside the image directory");
      }
      const uint64_t num_points = in.ReadCount(image.record, "number of 2D points", 24);
      image.points2d.resize(num_points);
      bool points_ok = true;
      for (uint64_t k = 0; k < num_points; ++k) {
        ColmapPoint2D& p = image.points2d[k];
        p.xy.x() = in.ReadDouble(image.record, "2D point");
        p.xy.y() = in.ReadDouble(image.record, "2D point");
        const uint64_t id = in.Read<uint64_t>(image.record, "POINT3D_ID");
        p.point3d_id = id == kColmapInvalidPoint3DId ? -1 : static_cast<int64_t>(id);
        if (points_ok && (!p.xy.allFinite() || (id != kColmapInvalidPoint3DId && p.point3d_id < 0))) {
          problems.push_back("2D point " + std::to_string(k) +
                             " is not X Y POINT3D_ID (two finite numbers and a 63-bit id or 2^64 - 1)");
          points_ok = false;
        }
      }
      for (const std::string& problem : problems) issues.push_back(Issue{in.file(), image.record, "", where + problem});
      if (!problems.empty()) continue;
      image.cam_from_world_rotation = pose->rotation;
      image.cam_from_world_translation = pose->translation;
      images.push_back(std::move(image));
    }
    in.ExpectEnd(&issues);
  } catch (const InputError& e) {
    AppendIssues(e, &issues);
  } catch (const StopParsing&) {
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  return images;
}

// rigs.bin (COLMAP 3.12): uint64 count; per rig uint32 rig_id, uint32
// number of sensors; when there is one, the reference sensor as int32 type,
// uint32 id; then per other sensor int32 type, uint32 id, uint8 has_pose
// and, when 1, sensor_from_rig as qw qx qy qz tx ty tz.
std::vector<ColmapRig> ReadColmapRigsBinary(const fs::path& path) {
  BinaryCursor in(path.string(), ReadFileBytes(path));
  std::vector<ColmapRig> rigs;
  std::vector<Issue> issues;
  try {
    const uint64_t count = in.ReadCount("", "rig count", 8);
    for (uint64_t i = 0; i < count; ++i) {
      ColmapRig rig;
      rig.record = RecordItem(i, in.pos());
      rig.id = in.Read<uint32_t>(rig.record, "rig_id");
      const std::string where = "rig " + std::to_string(rig.id) + ": ";
      const uint32_t num_sensors = in.Read<uint32_t>(rig.record, "number of sensors");
      if (num_sensors > in.remaining() / 8) {
        issues.push_back(Issue{in.file(), rig.record, "",
                               where + "number of sensors " + std::to_string(num_sensors) +
                                   " exceeds the rest of the file; the file is corrupt"});
        throw StopParsing{};
      }
      std::vector<std::string> problems;
      for (uint32_t k = 0; k < num_sensors; ++k) {
        ColmapRigSensor sensor;
        sensor.type = in.Read<int32_t>(rig.record, "sensor type");
        sensor.id = in.Read<uint32_t>(rig.record, "sensor id");
        if (k > 0 && in.Read<uint8_t>(rig.record, "has_pose") != 0) {
          std::string problem;
          const std::optional<Pose> pose = ReadBinaryPose(in, rig.record, "sensor_from_rig", &problem);
          if (!pose) problems.push_back("sensor " + std::to_string(sensor.id) + ": " + problem);
          sensor.sensor_from_rig = pose;
        }
        if (sensor.type != kColmapSensorCamera && sensor.type != kColmapSensorImu) {
          problems.push_back("sensor " + std::to_string(sensor.id) + " has type " + std::to_string(sensor.type) +
                             ", which COLMAP does not define (0 camera, 1 IMU)");
        }
        rig.sensors.push_back(sensor);
      }
      for (const std::string& problem : problems) issues.push_back(Issue{in.file(), rig.record, "", where + problem});
      if (problems.empty()) rigs.push_back(std::move(rig));
    }
    in.ExpectEnd(&issues);
  } catch (const InputError& e) {
    AppendIssues(e, &issues);
  } catch (const StopParsing&) {
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  return rigs;
}

// frames.bin (COLMAP 3.12): uint64 count; per frame uint32 frame_id,
// uint32 rig_id, rig_from_world as qw qx qy qz tx ty tz, uint32 number of
// data ids, then per data id int32 sensor type, uint32 sensor id, uint64
// data id (the image id for cameras).
std::vector<ColmapFrame> ReadColmapFramesBinary(const fs::path& path) {
  BinaryCursor in(path.string(), ReadFileBytes(path));
  std::vector<ColmapFrame> frames;
  std::vector<Issue> issues;
  try {
    const uint64_t count = in.ReadCount("", "frame count", 4 + 4 + 56 + 4);
    for (uint64_t i = 0; i < count; ++i) {
      ColmapFrame frame;
      frame.record = RecordItem(i, in.pos());
      frame.id = in.Read<uint32_t>(frame.record, "frame_id");
      frame.rig_id = in.Read<uint32_t>(frame.record, "rig_id");
      const std::string where = "frame " + std::to_string(frame.id) + ": ";
      std::string problem;
      const std::optional<Pose> pose = ReadBinaryPose(in, frame.record, "rig_from_world", &problem);
      const uint32_t num_data = in.Read<uint32_t>(frame.record, "number of data ids");
      if (num_data > in.remaining() / 16) {
        issues.push_back(Issue{in.file(), frame.record, "",
                               where + "number of data ids " + std::to_string(num_data) +
                                   " exceeds the rest of the file; the file is corrupt"});
        throw StopParsing{};
      }
      for (uint32_t k = 0; k < num_data; ++k) {
        ColmapFrameData data;
        data.sensor_type = in.Read<int32_t>(frame.record, "sensor type");
        data.sensor_id = in.Read<uint32_t>(frame.record, "sensor id");
        const uint64_t id = in.Read<uint64_t>(frame.record, "data id");
        if (id > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
          if (problem.empty()) problem = "data id " + std::to_string(id) + " does not fit 63 bits";
        }
        data.data_id = static_cast<int64_t>(id);
        frame.data.push_back(data);
      }
      if (!problem.empty()) {
        issues.push_back(Issue{in.file(), frame.record, "", where + problem});
        continue;
      }
      frame.rig_from_world = *pose;
      frames.push_back(std::move(frame));
    }
    in.ExpectEnd(&issues);
  } catch (const InputError& e) {
    AppendIssues(e, &issues);
  } catch (const StopParsing&) {
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  return frames;
}

namespace {

// With rigs and frames, images.bin's pose of each image is derived from its
// frame: cam_from_world = sensor_from_rig * rig_from_world. The two must
// agree (to rounding), or the files are from different reconstructions.
void CheckColmapRigsAndFrames(const ColmapModel& model, const std::string& images_file, const std::string& rigs_file,
                              const std::string& frames_file, std::vector<Issue>* issues) {
  std::map<int64_t, const ColmapRig*> rigs;
  for (const ColmapRig& rig : model.rigs) {
    if (!rigs.emplace(rig.id, &rig).second) {
      issues->push_back(Issue{rigs_file, rig.record, "", "rig " + std::to_string(rig.id) + ": duplicate rig_id"});
    }
  }
  std::map<int64_t, const ColmapFrame*> frame_of_image;
  std::set<int64_t> frame_ids;
  for (const ColmapFrame& frame : model.frames) {
    const std::string where = "frame " + std::to_string(frame.id) + ": ";
    if (!frame_ids.insert(frame.id).second) {
      issues->push_back(Issue{frames_file, frame.record, "", where + "duplicate frame_id"});
    }
    if (!rigs.count(frame.rig_id)) {
      issues->push_back(Issue{frames_file, frame.record, "",
                              where + "rig_id " + std::to_string(frame.rig_id) + " is not in " + rigs_file});
    }
    for (const ColmapFrameData& data : frame.data) {
      if (data.sensor_type != kColmapSensorCamera) continue;
      const auto [it, inserted] = frame_of_image.emplace(data.data_id, &frame);
      if (!inserted) {
        issues->push_back(Issue{
            frames_file, frame.record, "",
            where + "image " + std::to_string(data.data_id) + " is also in frame " + std::to_string(it->second->id)});
      }
    }
  }
  if (!issues->empty()) return;
  for (const ColmapImage& image : model.images) {
    const std::string where = "image " + std::to_string(image.id) + ": ";
    const auto it = frame_of_image.find(image.id);
    if (it == frame_of_image.end()) {
      issues->push_back(Issue{images_file, image.Item(), "", where + "is in no frame of " + frames_file});
      continue;
    }
    const ColmapFrame& frame = *it->second;
    const ColmapRig& rig = *rigs.at(frame.rig_id);
    int64_t frame_camera = -1;
    for (const ColmapFrameData& data : frame.data) {
      if (data.sensor_type == kColmapSensorCamera && data.data_id == image.id) frame_camera = data.sensor_id;
    }
    if (frame_camera != image.camera_id) {
      issues->push_back(Issue{images_file, image.Item(), "",
                              where + "CAMERA_ID " + std::to_string(image.camera_id) + " but frame " +
                                  std::to_string(frame.id) + " lists it under camera " + std::to_string(frame_camera)});
      continue;
    }
    const ColmapRigSensor* sensor = nullptr;
    for (const ColmapRigSensor& s : rig.sensors) {
      if (s.type == kColmapSensorCamera && s.id == image.camera_id) sensor = &s;
    }
    if (sensor == nullptr) {
      issues->push_back(Issue{images_file, image.Item(), "",
                              where + "camera " + std::to_string(image.camera_id) + " is not a sensor of rig " +
                                  std::to_string(rig.id) + " (frame " + std::to_string(frame.id) + ")"});
      continue;
    }
    const bool is_reference = sensor == &rig.sensors.front();
    // A rig sensor without a calibrated pose gives nothing to compare with.
    if (!is_reference && !sensor->sensor_from_rig) continue;
    const Pose sensor_from_rig = is_reference ? Pose() : *sensor->sensor_from_rig;
    const Pose expected = sensor_from_rig * frame.rig_from_world;
    Pose actual;
    actual.rotation = image.cam_from_world_rotation;
    actual.translation = image.cam_from_world_translation;
    const double angle = expected.rotation.angularDistance(actual.rotation);
    const double offset = (expected.translation - actual.translation).norm();
    if (angle > 1e-9 || offset > 1e-9 * (1.0 + expected.translation.norm())) {
      issues->push_back(Issue{images_file, image.Item(), "",
                              where + "its pose differs from frame " + std::to_string(frame.id) +
                                  "'s rig_from_world composed with camera " + std::to_string(image.camera_id) +
                                  "'s sensor_from_rig by " + ShortDouble(angle * 180.0 / std::numbers::pi) +
                                  " deg and " + ShortDouble(offset) +
                                  " (model units); images.bin and frames.bin are not of one reconstruction"});
    }
  }
}

}  // namespace

ColmapModel ReadColmapBinaryModel(const fs::path& model_dir) {
  if (!fs::is_directory(model_dir)) {
    throw InputError(Issue{model_dir.string(), "", "", "COLMAP model directory does not exist"});
  }
  const fs::path cameras_path = model_dir / kColmapCamerasBinaryFile;
  const fs::path images_path = model_dir / kColmapImagesBinaryFile;
  const fs::path rigs_path = model_dir / kColmapRigsBinaryFile;
  const fs::path frames_path = model_dir / kColmapFramesBinaryFile;
  for (const fs::path& p : {cameras_path, images_path}) {
    if (!fs::is_regular_file(p)) {
      throw InputError(Issue{p.string(), "", "", "missing; a COLMAP binary model holds cameras.bin and images.bin"});
    }
  }
  const bool has_rigs = fs::is_regular_file(rigs_path);
  const bool has_frames = fs::is_regular_file(frames_path);
  if (has_rigs != has_frames) {
    throw InputError(Issue{(has_rigs ? frames_path : rigs_path).string(), "", "",
                           std::string("missing, but ") + (has_rigs ? "rigs.bin" : "frames.bin") +
                               " is there; COLMAP 3.12 and later write both"});
  }
  ColmapModel model;
  model.binary = true;
  std::vector<Issue> issues;
  try {
    model.cameras = ReadColmapCamerasBinary(cameras_path);
  } catch (const InputError& e) {
    AppendIssues(e, &issues);
  }
  try {
    model.images = ReadColmapImagesBinary(images_path);
  } catch (const InputError& e) {
    AppendIssues(e, &issues);
  }
  if (has_rigs) {
    try {
      model.rigs = ReadColmapRigsBinary(rigs_path);
    } catch (const InputError& e) {
      AppendIssues(e, &issues);
    }
    try {
      model.frames = ReadColmapFramesBinary(frames_path);
    } catch (const InputError& e) {
      AppendIssues(e, &issues);
    }
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  // Binary files list records in whatever order COLMAP held them (3.8 writes
  // them from a hash map); the session gets them in id order.
  std::stable_sort(model.cameras.begin(), model.cameras.end(),
                   [](const ColmapCamera& a, const ColmapCamera& b) { return a.id < b.id; });
  std::stable_sort(model.images.begin(), model.images.end(),
                   [](const ColmapImage& a, const ColmapImage& b) { return a.id < b.id; });
  CheckColmapModelAcrossFiles(model, cameras_path.string(), images_path.string(), &issues);
  if (has_rigs && issues.empty()) {
    CheckColmapRigsAndFrames(model, images_path.string(), rigs_path.string(), frames_path.string(), &issues);
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  return model;
}

ColmapModel ReadColmapModel(const fs::path& model_dir) {
  if (!fs::is_directory(model_dir)) {
    throw InputError(Issue{model_dir.string(), "", "", "COLMAP model directory does not exist"});
  }
  if (fs::is_regular_file(model_dir / kColmapCamerasBinaryFile)) return ReadColmapBinaryModel(model_dir);
  if (fs::is_regular_file(model_dir / kColmapCamerasFile)) return ReadColmapTextModel(model_dir);
  throw InputError(Issue{model_dir.string(), "", "",
                         "holds neither cameras.bin (a COLMAP binary model) nor cameras.txt (a text model)"});
}

Camera CameraFromColmap(const ColmapCamera& colmap, const std::string& file) {
  const std::string item = colmap.Item();
  const std::string where = "camera " + std::to_string(colmap.id) + ": ";
  auto fail = [&](const std::string& message) -> InputError {
    return InputError(Issue{file, item, "", where + message});
  };
  const std::optional<int> num_params = ColmapModelNumParams(colmap.model);
  if (!num_params) throw fail("unknown camera model '" + colmap.model + "'");
  if (colmap.params.size() != static_cast<size_t>(*num_params)) {
    throw fail("camera model " + colmap.model + " takes " + std::to_string(*num_params) + " parameters, found " +
               std::to_string(colmap.params.size()));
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
        throw fail("FULL_OPENCV with a rational denominator (k4, k5, k6 = " + FormatDouble(p[9]) + ", " +
                   FormatDouble(p[10]) + ", " + FormatDouble(p[11]) +
                   ") has no seereach equivalent; only k4 = k5 = k6 = 0 is supported");
      }
      cam.distortion[4] = p[8];
    }
  } else if (m == "SIMPLE_RADIAL_FISHEYE" || m == "RADIAL_FISHEYE") {
    // theta_d = theta (1 + k1 theta^2 [+ k2 theta^4]): Kannala-Brandt with
    // the higher terms zero.
    cam.fx = cam.fy = p[0];
    cam.cx = p[1];
    cam.cy = p[2];
    cam.model = CameraModelType::kOpenCVFisheye;
    cam.distortion[0] = p[3];
    if (m == "RADIAL_FISHEYE") cam.distortion[1] = p[4];
  } else if (m == "OPENCV_FISHEYE" || m == "FOV") {
    cam.fx = p[0];
    cam.fy = p[1];
    cam.cx = p[2];
    cam.cy = p[3];
    if (m == "OPENCV_FISHEYE") {
      cam.model = CameraModelType::kOpenCVFisheye;
      cam.distortion = {p[4], p[5], p[6], p[7], 0.0};
    } else {
      if (!(p[4] > 0.0 && p[4] < std::numbers::pi)) {
        throw fail("FOV omega " + FormatDouble(p[4]) + " rad is outside (0, pi)");
      }
      cam.model = CameraModelType::kFov;
      cam.distortion[0] = p[4];
    }
  } else {
    throw fail("camera model " + m +
               " has no seereach equivalent (supported: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, "
               "RADIAL, OPENCV, FULL_OPENCV with k4 = k5 = k6 = 0, OPENCV_FISHEYE, SIMPLE_RADIAL_FISHEYE, "
               "RADIAL_FISHEYE, FOV)");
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
  } else if (camera.model == CameraModelType::kOpenCVFisheye) {
    out.model = "OPENCV_FISHEYE";
    out.params = {camera.fx, camera.fy, cx, cy, d[0], d[1], d[2], d[3]};
  } else if (camera.model == CameraModelType::kFov) {
    out.model = "FOV";
    out.params = {camera.fx, camera.fy, cx, cy, d[0]};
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
      "# Number of cameras: " +
      std::to_string(session.cameras.size()) + "\n";
  for (const Camera& camera : session.cameras) {
    const ColmapCamera c = CameraToColmap(camera);
    out += std::to_string(c.id) + " " + c.model + " " + std::to_string(c.width) + " " + std::to_string(c.height);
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

std::string ColmapImagesText(const Session& session, const std::string& image_prefix, bool with_points2d) {
  const std::string session_file = (session.root / kSessionFileName).string();
  const std::map<int64_t, std::vector<ExportedKeypoint>> by_view = ExportedKeypointsByView(session);
  std::string body;
  size_t num_points = 0;
  std::vector<Issue> issues;
  for (size_t i = 0; i < session.views.size(); ++i) {
    const View& view = session.views[i];
    const std::string name = ColmapImageName(view, image_prefix);
    if (name.find_first_of(" \t\r\n") != std::string::npos) {
      issues.push_back(Issue{session_file, "view " + std::to_string(view.id), "/views/" + std::to_string(i) + "/image",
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
      with_points2d ? "# Written by seereach export colmap. Poses are cam_from_world. POINTS2D lists the\n"
                      "# labelled keypoints (COCO v > 0) of the image: annotations in annotations.json\n"
                      "# order, each annotation's keypoints in its category's keypoint order.\n"
                    : "# Written by seereach export colmap --database. Poses are cam_from_world. POINTS2D\n"
                      "# lines are empty: the keypoints are in database.db (see keypoint_map.json).\n";
  return "# Image list with two lines of data per image:\n"
         "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
         "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
         "# Number of images: " +
         std::to_string(session.views.size()) + ", mean observations per image: " + mean + "\n" + points_note + body;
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
        if (e.category != nullptr) ref.category = e.category->object();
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
                                 {"category", first.category ? ObjectCategoryName(*first.category) : ""},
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
      // The schema admits "bunch", "leaf" and "" (an unknown category id).
      ref.category = ObjectCategoryFromName(ja["category"].get<std::string>());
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
                                                    {"FULL_OPENCV", 6},    {"FOV", 7}};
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
    db.Check(
        sqlite3_bind_blob(stmt, index, values.data(), static_cast<int>(values.size() * sizeof(T)), SQLITE_TRANSIENT));
  }
}

}  // namespace

ColmapDatabaseSummary WriteColmapDatabase(const Session& session, const ColmapKeypointMap& map, const fs::path& file) {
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
    Statement insert{
        db.Prepare("INSERT INTO cameras(camera_id, model, width, height, params, prior_focal_length) "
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
  using IdentityKey = std::tuple<ObjectCategory, int64_t, std::string>;
  std::map<IdentityKey, std::vector<std::pair<int64_t, uint32_t>>> identities;
  std::map<int64_t, Pose> cam_from_world;
  {
    Statement insert_image{
        db.Prepare("INSERT INTO images(image_id, name, camera_id, prior_qw, prior_qx, prior_qy, prior_qz, prior_tx, "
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
      const double prior[7] = {pose.rotation.w(),    pose.rotation.x(),    pose.rotation.y(),   pose.rotation.z(),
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
        if (!ref.category || !ref.instance_id || ref.keypoint.empty() || IsRimKeypoint(*ref.category, ref.keypoint)) {
          continue;
        }
        IdentityKey key{*ref.category, *ref.instance_id, ref.keypoint};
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
    Statement insert_geometry{
        db.Prepare("INSERT INTO two_view_geometries(pair_id, rows, cols, data, config, F, E, H, qvec, tvec) "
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

std::string ColmapImportSummary::ToText() const {
  // Models with counts, in order of first appearance: "SIMPLE_RADIAL x8".
  std::vector<std::pair<std::string, int>> counts;
  for (const std::string& m : source_models) {
    auto it = std::find_if(counts.begin(), counts.end(), [&](const auto& c) { return c.first == m; });
    if (it == counts.end()) counts.emplace_back(m, 1);
    else ++it->second;
  }
  std::string models;
  for (const auto& [name, n] : counts) models += (models.empty() ? "" : ", ") + name + " x" + std::to_string(n);
  return "imported " + std::to_string(num_views) + " views, " + std::to_string(num_cameras) + " cameras (" + models +
         ") from a " + (binary ? "binary" : "text") + " model" +
         (num_rigs > 0 ? " with " + std::to_string(num_rigs) + " rigs, " + std::to_string(num_frames) + " frames"
                       : std::string()) +
         "; images: " + std::to_string(num_hard_linked) + " hard-linked, " + std::to_string(num_copied) + " copied";
}

ColmapImportSummary ImportColmapModel(const ColmapImportOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("import colmap: " + error);
  if (!options.overwrite && fs::exists(options.output_dir)) {
    throw UsageError("output " + options.output_dir.string() +
                     " already exists; choose another path or pass --overwrite");
  }
  const ColmapModel model = ReadColmapModel(options.model_dir);
  const std::string images_file =
      (options.model_dir / (model.binary ? kColmapImagesBinaryFile : kColmapImagesFile)).string();
  const std::string cameras_file =
      (options.model_dir / (model.binary ? kColmapCamerasBinaryFile : kColmapCamerasFile)).string();
  if (!fs::is_directory(options.images_dir)) {
    throw InputError(Issue{options.images_dir.string(), "", "", "image directory does not exist"});
  }
  std::vector<Issue> issues;
  for (const ColmapImage& image : model.images) {
    const fs::path src = options.images_dir / image.name;
    if (!fs::is_regular_file(src)) {
      issues.push_back(Issue{
          images_file, image.Item(), "",
          "image " + std::to_string(image.id) + ": " + image.name + " is missing from " + options.images_dir.string()});
    }
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  // Each image must have its camera's size (the header is read, not the pixels).
  std::map<int64_t, const ColmapCamera*> camera_by_id;
  for (const ColmapCamera& c : model.cameras) camera_by_id[c.id] = &c;
  for (const ColmapImage& image : model.images) {
    const fs::path src = options.images_dir / image.name;
    const ColmapCamera& camera = *camera_by_id.at(image.camera_id);
    const std::optional<cv::Size> size = ReadImageSize(src);
    const std::string where = "image " + std::to_string(image.id) + ": ";
    if (!size) {
      issues.push_back(Issue{images_file, image.Item(), "", where + src.string() + " is not a readable image"});
    } else if (size->width != camera.width || size->height != camera.height) {
      issues.push_back(Issue{images_file, image.Item(), "",
                             where + src.string() + " is " + std::to_string(size->width) + "x" +
                                 std::to_string(size->height) + " but camera " + std::to_string(camera.id) + " (" +
                                 cameras_file + ", " + camera.Item() + ") is " + std::to_string(camera.width) + "x" +
                                 std::to_string(camera.height) +
                                 (size->width == camera.height && size->height == camera.width
                                      ? " (width and height swapped: a rotated image?)"
                                      : "")});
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
  summary.binary = model.binary;
  summary.num_rigs = static_cast<int>(model.rigs.size());
  summary.num_frames = static_cast<int>(model.frames.size());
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
      throw std::runtime_error("cannot copy " + src.string() + " to " + dst.string() + ": " + ec.message());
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

std::string ColmapExportSummary::ToText() const {
  return "exported " + std::to_string(num_images) + " images, " + std::to_string(num_cameras) + " cameras, " +
         std::to_string(num_points2d) + " 2D keypoints; image names are relative to " +
         (image_root.empty() ? std::string("the session directory") : "SESSION/" + image_root) +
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
                             "/cameras/" + std::to_string(i) + "/id", "COLMAP camera ids must be below 2^32"});
    }
  }
  for (size_t i = 0; i < session.views.size(); ++i) {
    if (session.views[i].id > kMaxColmapId) {
      issues.push_back(Issue{session_file, "view " + std::to_string(session.views[i].id),
                             "/views/" + std::to_string(i) + "/id", "COLMAP image ids must be below 2^32"});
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
