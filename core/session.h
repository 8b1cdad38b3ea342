#pragma once
// The capture session: the real-data input of seereach, and what the
// simulator writes. Layout on disk (docs/session-format.md):
//
//   SESSION/session.json       cameras, views, instruction, provenance
//   SESSION/images/...         RGB images (PNG or JPEG)
//   SESSION/depth/...          16-bit PNG depth in millimetres (0 = no reading)
//   SESSION/annotations.json   COCO keypoints (optional)
//   SESSION/ground_truth.json  simulator only (optional)
//
// Poses are world_from_cam (maps camera coordinates to world coordinates);
// camera axes x right, y down, z forward. Pose covariance is 6x6 over
// (rotation, translation): rotation as a left perturbation in the world
// frame, R = Exp(dtheta) * R_mean (radians), translation additive in the
// world frame (metres) — i.e. the uncertainty of the camera's orientation
// and of its centre, both expressed in world coordinates.

#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/json.h"

namespace seereach {

inline constexpr const char* kSessionFileName = "session.json";
inline constexpr const char* kAnnotationsFileName = "annotations.json";
inline constexpr const char* kGroundTruthFileName = "ground_truth.json";
inline constexpr int kSessionFormatVersion = 1;

// COLMAP's names and parameter orders (docs/session-format.md).
enum class CameraModelType {
  kPinhole,        // fx, fy, cx, cy
  kOpenCV,         // + k1, k2, p1, p2, k3 (OpenCV radial-tangential)
  kOpenCVFisheye,  // + k1, k2, k3, k4 (Kannala-Brandt, OpenCV's cv::fisheye)
  kFov,            // + omega (Devernay-Faugeras field-of-view model, rad)
};
std::string CameraModelName(CameraModelType type);
std::optional<CameraModelType> CameraModelFromName(const std::string& name);
// Names of the model's distortion coefficients, in Camera::distortion order
// (empty for PINHOLE); the keys of the camera's "distortion" object.
std::vector<std::string> DistortionCoefficientNames(CameraModelType type);

struct Camera {
  int64_t id = 0;
  CameraModelType model = CameraModelType::kPinhole;
  int width = 0;
  int height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  // The model's coefficients first (DistortionCoefficientNames), the rest
  // zero: k1, k2, p1, p2, k3 for kOpenCV; k1, k2, k3, k4 for
  // kOpenCVFisheye; omega for kFov; all zero for kPinhole.
  std::array<double, 5> distortion{};
};

struct Pose {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d operator*(const Eigen::Vector3d& p) const { return rotation * p + translation; }
  Pose Inverse() const;
  Pose operator*(const Pose& other) const;
};

using Matrix6d = Eigen::Matrix<double, 6, 6>;

struct View {
  int64_t id = 0;
  std::string image;                 // relative to the session root
  std::optional<std::string> depth;  // relative to the session root
  // 16-bit PNG of instance ids (0 = none), matching annotation instance ids:
  // what a segmentation model or the simulator gives. Optional.
  std::optional<std::string> instance_mask;
  int64_t camera_id = 0;
  Pose world_from_cam;
  // Order (rx, ry, rz, tx, ty, tz); see the file comment. Absent means the
  // pose is taken as exact.
  std::optional<Matrix6d> pose_covariance;
  double timestamp_s = 0.0;
  // Robot proprioception at capture time, kept as written (schema'd).
  std::optional<Json> robot_state;
};

// COCO visibility: 0 not labelled, 1 labelled but not visible, 2 visible.
struct Keypoint {
  double x = 0, y = 0;
  int visibility = 0;
};

// The objects a session annotates. Files name them ("bunch", "leaf"); in
// memory they are this enum, and ObjectCategoryName is the one name table.
enum class ObjectCategory { kBunch, kLeaf };
inline constexpr ObjectCategory kObjectCategories[] = {ObjectCategory::kBunch, ObjectCategory::kLeaf};
const char* ObjectCategoryName(ObjectCategory category);
std::optional<ObjectCategory> ObjectCategoryFromName(std::string_view name);
// In JSON a category is its name (Json{{"category", c}} writes "bunch");
// reading another name throws InputError (the schemas admit only these).
void to_json(Json& j, ObjectCategory category);
void from_json(const Json& j, ObjectCategory& category);

struct KeypointCategory {
  int64_t id = 0;
  std::string name;  // "bunch" or "leaf" in a valid session
  std::vector<std::string> keypoint_names;

  // The object this category annotates; unset for a name that is neither.
  std::optional<ObjectCategory> object() const { return ObjectCategoryFromName(name); }
};

struct KeypointAnnotation {
  int64_t id = 0;
  int64_t view_id = 0;  // COCO image_id; in a session, image id == view id
  int64_t category_id = 0;
  std::vector<Keypoint> keypoints;
  // Identity of the physical instance across views, when known.
  std::optional<int64_t> instance_id;
  std::optional<std::array<double, 4>> bbox;  // x, y, width, height (COCO)
  std::optional<double> score;                // detector confidence, if any
};

struct Annotations {
  std::vector<KeypointCategory> categories;
  std::vector<KeypointAnnotation> annotations;

  const KeypointCategory* FindCategory(int64_t id) const;
  const KeypointCategory* FindCategory(const std::string& name) const;
};

// The keypoints every seereach annotation file declares (more are allowed
// after these). Order matters: it is the COCO keypoint order.
const std::vector<std::string>& BunchKeypointNames();
const std::vector<std::string>& LeafKeypointNames();
const std::vector<std::string>& KeypointNames(ObjectCategory category);

struct Session {
  std::filesystem::path root;  // directory that holds session.json
  std::string session_id;
  std::string instruction;
  Json provenance = Json::object();
  std::vector<Camera> cameras;
  std::vector<View> views;
  std::optional<Annotations> annotations;
  // Simulator ground truth file, relative to root (sim sessions only).
  std::optional<std::string> ground_truth;

  const Camera* FindCamera(int64_t id) const;
  const View* FindView(int64_t id) const;
  const View* FindViewByImage(const std::string& image) const;
};

// ---- JSON conversion (the on-disk format; schemas/session.schema.json) ----
Json SessionToJson(const Session& session);
Json AnnotationsToJson(const Annotations& annotations, const Session& session);

// Parses documents that already passed their schema. Throws InputError for
// content the schema cannot express; `file` is used in messages.
Session SessionFromJson(const Json& json, const std::string& file);
Annotations AnnotationsFromJson(const Json& json, const std::string& file);
// The same, appending every problem to `issues` instead of throwing, and
// returning what could be parsed (for the validator, which reports all).
Session ParseSessionJson(const Json& json, const std::string& file, std::vector<Issue>* issues);
Annotations ParseAnnotationsJson(const Json& json, const std::string& file, std::vector<Issue>* issues);

// ---- Loading and saving ----
struct LoadOptions {
  bool load_annotations = true;
};

// Loads SESSION_DIR/session.json (and the annotation file it names):
// JSON syntax, then schema, then the content a loader must trust (unique
// ids, resolvable camera ids, finite numbers, quaternions within
// kQuaternionRejectTolerance of unit norm, which are then normalised).
// Throws InputError listing every problem.
// Deep checks (files decode, image sizes, PSD covariances, keypoints in
// bounds) are in session_validate.h.
Session LoadSession(const std::filesystem::path& session_dir, const LoadOptions& options = {});

// Writes session.json (and annotations.json when the session has
// annotations) into `session_dir` atomically. Images are not touched.
void SaveSession(const Session& session, const std::filesystem::path& session_dir);

// |q| within this of 1 is silently normalised; beyond kQuaternionRejectTolerance
// it is an error; in between the loader normalises and the validator warns.
inline constexpr double kQuaternionNormTolerance = 1e-6;
inline constexpr double kQuaternionRejectTolerance = 1e-3;

}  // namespace seereach
