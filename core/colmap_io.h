#pragma once
// COLMAP text models (cameras.txt, images.txt, points3D.txt) in and out of
// seereach sessions (docs/importers.md).
//
// Two conventions differ between COLMAP and seereach, and every conversion
// here goes through the two functions that handle them:
//
// - Poses. images.txt stores cam_from_world (QW QX QY QZ TX TY TZ maps world
//   coordinates into the camera); sessions store world_from_cam, its inverse.
//   The camera centre is therefore -R^T t of the COLMAP line.
// - Pixels. COLMAP puts the centre of the top-left pixel at (0.5, 0.5),
//   seereach and OpenCV at (0, 0). Principal points and 2D points shift by
//   0.5 pixel: x_seereach = x_colmap - 0.5.
//
// Camera models. COLMAP SIMPLE_PINHOLE and PINHOLE become PINHOLE;
// SIMPLE_RADIAL, RADIAL and OPENCV become OPENCV with the missing
// coefficients zero; FULL_OPENCV is accepted only when its rational
// denominator k4..k6 is zero (then it is OPENCV with k3). The other COLMAP
// models (fisheye, FOV, thin prism) have no seereach equivalent and are
// rejected. Export maps PINHOLE to PINHOLE, OPENCV with k3 = 0 to OPENCV and
// OPENCV with k3 != 0 to FULL_OPENCV (k4..k6 = 0).
//
// Numbers are written with %.17g, so export followed by import returns the
// same doubles up to the rounding of the pose inversion and the 0.5 shift.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/session.h"

namespace seereach {

inline constexpr const char* kColmapCamerasFile = "cameras.txt";
inline constexpr const char* kColmapImagesFile = "images.txt";
inline constexpr const char* kColmapPoints3DFile = "points3D.txt";

// One line of cameras.txt, as written (COLMAP pixel convention).
struct ColmapCamera {
  int64_t id = 0;
  std::string model;  // COLMAP model name, e.g. "SIMPLE_RADIAL"
  int width = 0;
  int height = 0;
  std::vector<double> params;
  int line = 0;  // 1-based line number in cameras.txt (0 when built in memory)
};

struct ColmapPoint2D {
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();  // COLMAP pixel convention
  int64_t point3d_id = -1;                       // -1: not part of a 3D point
};

// One image (two lines) of images.txt, as written.
struct ColmapImage {
  int64_t id = 0;
  Eigen::Quaterniond cam_from_world_rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d cam_from_world_translation = Eigen::Vector3d::Zero();
  int64_t camera_id = 0;
  std::string name;  // relative to the image directory
  std::vector<ColmapPoint2D> points2d;
  int line = 0;  // 1-based line number of the image line in images.txt
};

struct ColmapModel {
  std::vector<ColmapCamera> cameras;
  std::vector<ColmapImage> images;
};

// Number of parameters of a COLMAP camera model, or nullopt for a name
// COLMAP does not define.
std::optional<int> ColmapModelNumParams(const std::string& model);

// Parse the text files. Syntax and the checks a single line allows (number
// count, finite numbers, unit quaternions within kQuaternionRejectTolerance,
// which are then normalised, positive sizes and focal lengths, known model
// names) are reported with file and line; every problem in the file is
// collected before InputError is thrown.
std::vector<ColmapCamera> ReadColmapCamerasText(const std::filesystem::path& path);
std::vector<ColmapImage> ReadColmapImagesText(const std::filesystem::path& path);
// Both files of MODEL_DIR plus the checks across them (unique ids and
// names, images referencing known cameras, camera models seereach supports).
ColmapModel ReadColmapTextModel(const std::filesystem::path& model_dir);

// The two convention-handling conversions. CameraFromColmap throws
// InputError naming `file` and the camera's line for models seereach cannot
// represent; CameraToColmap always succeeds.
Camera CameraFromColmap(const ColmapCamera& colmap, const std::string& file);
ColmapCamera CameraToColmap(const Camera& camera);
Pose WorldFromCamFromColmap(const ColmapImage& image);

// Text of the three files for a session; POINTS2D lines as in
// ExportColmapModel. Exposed for tests and for writing elsewhere.
std::string ColmapCamerasText(const Session& session);
std::string ColmapImagesText(const Session& session, const std::string& image_prefix);
std::string ColmapPoints3DText();

// ---- seereach import colmap ----
struct ColmapImportOptions {
  std::filesystem::path model_dir;     // holds cameras.txt and images.txt
  std::filesystem::path images_dir;    // image NAMEs of images.txt are relative to this
  std::filesystem::path output_dir;    // the new session directory
  bool overwrite = false;
  std::string session_id;              // empty: the output directory's name
  // Both or neither: written as a diagonal pose covariance on every view.
  std::optional<double> pose_sigma_rotation_deg;
  std::optional<double> pose_sigma_translation_mm;

  bool IsValid(std::string* error) const;
};

struct ColmapImportSummary {
  int num_cameras = 0;
  int num_views = 0;
  int num_hard_linked = 0;  // images hard-linked into SESSION/images
  int num_copied = 0;       // images copied (other filesystem, or linking refused)
  std::vector<std::string> source_models;  // COLMAP model name per camera, in file order
  std::string ToString() const;
};

// Reads the model, checks every listed image exists under images_dir, and
// writes the session directory atomically (nothing is created when anything
// fails). Views get the COLMAP image ids, cameras the COLMAP camera ids,
// images go to SESSION/images/NAME. Throws InputError for bad input and
// UsageError for invalid options or an existing output without overwrite.
ColmapImportSummary ImportColmapModel(const ColmapImportOptions& options);

// ---- seereach export colmap ----
struct ColmapExportOptions {
  std::filesystem::path session_dir;
  std::filesystem::path output_dir;
  bool overwrite = false;

  bool IsValid(std::string* error) const;
};

struct ColmapExportSummary {
  int num_cameras = 0;
  int num_images = 0;
  int num_points2d = 0;
  // Directory (relative to the session) the image NAMEs are relative to:
  // "images" when every view's image lies under images/, else "".
  std::string image_root;
  std::string ToString() const;
};

// Writes cameras.txt, images.txt and an empty points3D.txt into a new
// directory, atomically. Each image's POINTS2D line lists the labelled
// keypoints (COCO v > 0) of that view, annotation by annotation in the
// order of annotations.json, each annotation's keypoints in its category's
// keypoint order, all with POINT3D_ID -1.
ColmapExportSummary ExportColmapModel(const ColmapExportOptions& options);

}  // namespace seereach
