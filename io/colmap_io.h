#pragma once
// COLMAP models in and out of seereach sessions (docs/importers.md): text
// models (cameras.txt, images.txt, points3D.txt) both ways, binary models
// (cameras.bin, images.bin, points3D.bin, and COLMAP 3.12's rigs.bin and
// frames.bin) on import.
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
// denominator k4..k6 is zero (then it is OPENCV with k3). Every other model
// COLMAP defines (kColmapCameraModels) is rejected by name. Export maps PINHOLE to PINHOLE, OPENCV with k3 = 0 to
// OPENCV and OPENCV with k3 != 0 to FULL_OPENCV (k4..k6 = 0).
//
// Numbers are written with %.17g, so export followed by import returns the
// same doubles up to the rounding of the pose inversion and the 0.5 shift.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/json.h"
#include "core/session.h"

namespace seereach {

inline constexpr const char* kColmapCamerasFile = "cameras.txt";
inline constexpr const char* kColmapImagesFile = "images.txt";
inline constexpr const char* kColmapPoints3DFile = "points3D.txt";
inline constexpr const char* kColmapPoints3DBinaryFile = "points3D.bin";
inline constexpr const char* kColmapCamerasBinaryFile = "cameras.bin";
inline constexpr const char* kColmapImagesBinaryFile = "images.bin";
inline constexpr const char* kColmapRigsBinaryFile = "rigs.bin";
inline constexpr const char* kColmapFramesBinaryFile = "frames.bin";
// Layout of `seereach export colmap --database` (docs/importers.md).
inline constexpr const char* kColmapDatabaseFile = "database.db";
inline constexpr const char* kColmapKeypointMapFile = "keypoint_map.json";
inline constexpr const char* kColmapSparseDir = "sparse";

// One line of cameras.txt, as written (COLMAP pixel convention).
struct ColmapCamera {
  int64_t id = 0;
  std::string model;  // COLMAP model name, e.g. "SIMPLE_RADIAL"
  int width = 0;
  int height = 0;
  std::vector<double> params;
  int line = 0;        // 1-based line number in cameras.txt (0 when built in memory or binary)
  std::string record;  // binary: "record 2 at byte 56" (empty for text)

  // Where the camera is in its file: "line 4", "record 2 at byte 56", or
  // "camera ID" when built in memory.
  std::string Item() const;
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
  int line = 0;        // 1-based line number of the image line in images.txt (0 for binary)
  std::string record;  // binary: "record 2 at byte 56" (empty for text)

  std::string Item() const;  // as ColmapCamera::Item
};

// COLMAP 3.12 rigs (rigs.bin): the sensors of one rigid platform, the first
// being the reference sensor (identity sensor_from_rig).
struct ColmapRigSensor {
  int type = 0;                         // COLMAP SensorType: 0 camera, 1 IMU
  int64_t id = 0;                       // camera id for cameras
  std::optional<Pose> sensor_from_rig;  // absent: the reference sensor, or not calibrated
};

struct ColmapRig {
  int64_t id = 0;
  std::vector<ColmapRigSensor> sensors;  // sensors[0] is the reference sensor
  std::string record;
};

struct ColmapFrameData {
  int sensor_type = 0;
  int64_t sensor_id = 0;
  int64_t data_id = 0;  // the image id for camera sensors
};

// One frame (frames.bin): the rig's pose at one instant and the images taken.
struct ColmapFrame {
  int64_t id = 0;
  int64_t rig_id = 0;
  Pose rig_from_world;
  std::vector<ColmapFrameData> data;
  std::string record;
};

struct ColmapModel {
  std::vector<ColmapCamera> cameras;
  std::vector<ColmapImage> images;
  // Only binary models of COLMAP 3.12 and later have rigs and frames.
  std::vector<ColmapRig> rigs;
  std::vector<ColmapFrame> frames;
  bool binary = false;  // read from the .bin files
};

// Every camera model COLMAP defines, by its model id (the index), with its
// parameter count: the ids of cameras.bin and of the database.
struct ColmapCameraModelInfo {
  const char* name;
  int num_params;
};
inline constexpr ColmapCameraModelInfo kColmapCameraModels[] = {{"SIMPLE_PINHOLE", 3},
                                                                {"PINHOLE", 4},
                                                                {"SIMPLE_RADIAL", 4},
                                                                {"RADIAL", 5},
                                                                {"OPENCV", 8},
                                                                {"OPENCV_FISHEYE", 8},
                                                                {"FULL_OPENCV", 12},
                                                                {"FOV", 5},
                                                                {"SIMPLE_RADIAL_FISHEYE", 4},
                                                                {"RADIAL_FISHEYE", 5},
                                                                {"THIN_PRISM_FISHEYE", 12},
                                                                {"RAD_TAN_THIN_PRISM_FISHEYE", 16},
                                                                {"SIMPLE_DIVISION", 4},
                                                                {"DIVISION", 5},
                                                                {"SIMPLE_FISHEYE", 3},
                                                                {"FISHEYE", 4},
                                                                {"EUCM", 6},
                                                                {"EQUIRECTANGULAR", 2}};

// One line of points3D.txt (or one record of points3D.bin).
struct ColmapPoint3D {
  int64_t id = 0;
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();  // world frame, metres for seereach sessions
  double error_px = 0;                            // COLMAP's mean reprojection error
  std::vector<std::pair<int64_t, int>> track;     // (IMAGE_ID, POINT2D_IDX)
  int line = 0;                                   // 1-based line in points3D.txt (0 for .bin)
};

// Identity of each 2D point COLMAP sees: entry POINT2D_IDX of an image is
// one labelled keypoint of one annotation (keypoint_map.json, schema
// colmap_keypoint_map.schema.json). The order is the POINTS2D order of
// ExportColmapModel and the row order of the database's keypoints table.
struct ColmapKeypointRef {
  int64_t annotation_id = 0;
  std::optional<ObjectCategory> category;  // unset for an annotation of an unknown category id
  std::optional<int64_t> instance_id;      // absent when the annotation has no identity
  std::string keypoint;                    // keypoint name of the category
};

struct ColmapKeypointMapImage {
  int64_t image_id = 0;                      // == view id
  std::string name;                          // NAME in images.txt and the database
  std::vector<ColmapKeypointRef> keypoints;  // indexed by POINT2D_IDX
};

struct ColmapKeypointMap {
  std::string session_id;
  std::vector<ColmapKeypointMapImage> images;  // in session view order

  const ColmapKeypointMapImage* FindImage(int64_t image_id) const;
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

// The binary files (COLMAP's WriteCamerasBinary / WriteImagesBinary /
// WriteRigsBinary / WriteFramesBinary layouts, little endian; documented in
// docs/importers.md), with the same checks and messages as the text files:
// each problem names the file and the record ("record 3 at byte 120").
// A truncated file or an unknown model id ends that file's parse (the rest
// cannot be framed); other problems are collected record by record.
std::vector<ColmapCamera> ReadColmapCamerasBinary(const std::filesystem::path& path);
std::vector<ColmapImage> ReadColmapImagesBinary(const std::filesystem::path& path);
std::vector<ColmapRig> ReadColmapRigsBinary(const std::filesystem::path& path);
std::vector<ColmapFrame> ReadColmapFramesBinary(const std::filesystem::path& path);
// cameras.bin and images.bin, and rigs.bin with frames.bin when present
// (both or neither), plus the text model's checks across files and, with
// rigs: every image in exactly one frame, of a rig that holds its camera,
// and its pose equal to sensor_from_rig * rig_from_world of that frame.
// Cameras and images are returned in id order (the files' order is
// arbitrary: COLMAP 3.8 writes them from a hash map).
ColmapModel ReadColmapBinaryModel(const std::filesystem::path& model_dir);
// The binary model when MODEL_DIR has cameras.bin (COLMAP reads binary
// first, too), else the text model; an error naming both when neither.
ColmapModel ReadColmapModel(const std::filesystem::path& model_dir);

// The two convention-handling conversions. CameraFromColmap throws
// InputError naming `file` and the camera's line for models seereach cannot
// represent; CameraToColmap always succeeds.
Camera CameraFromColmap(const ColmapCamera& colmap, const std::string& file);
ColmapCamera CameraToColmap(const Camera& camera);
Pose WorldFromCamFromColmap(const ColmapImage& image);

// Text of the three files for a session; POINTS2D lines as in
// ExportColmapModel. Exposed for tests and for writing elsewhere.
std::string ColmapCamerasText(const Session& session);
// With with_points2d false every POINTS2D line is empty, as
// `colmap point_triangulator` expects when the keypoints come from the
// database.
std::string ColmapImagesText(const Session& session, const std::string& image_prefix, bool with_points2d = true);
std::string ColmapPoints3DText();

// The keypoint identity of every POINTS2D entry that ColmapImagesText writes.
ColmapKeypointMap BuildColmapKeypointMap(const Session& session, const std::string& image_prefix);
Json ColmapKeypointMapToJson(const ColmapKeypointMap& map);
// Schema-checked; throws InputError naming the file.
ColmapKeypointMap ReadColmapKeypointMap(const std::filesystem::path& file);

// points3D.txt, or points3D.bin when MODEL_DIR has no text file (COLMAP
// writes binary models by default). Coordinates are returned as written;
// InputError with file and line for malformed input.
std::vector<ColmapPoint3D> ReadColmapPoints3D(const std::filesystem::path& model_dir);

// COLMAP's image pair id (image_id1 < image_id2), as in its database.
int64_t ColmapPairId(int64_t image_id1, int64_t image_id2);

struct ColmapDatabaseSummary {
  int num_cameras = 0;
  int num_images = 0;
  int num_keypoints = 0;
  int num_image_pairs = 0;  // rows of matches (and of two_view_geometries)
  int64_t num_matches = 0;  // keypoint correspondences over all pairs
};

// Writes a new SQLite database in COLMAP 3.8's schema (the Debian 12
// package) at `file`, which must not exist:
// - cameras: one row per session camera (CameraToColmap; prior_focal_length 1);
// - images: IMAGE_ID = view id, NAME as in images.txt, priors = the session pose;
// - keypoints: per image, the labelled keypoints in keypoint-map order, as
//   float32 (x, y) rows in COLMAP's pixel convention;
// - matches and two_view_geometries: for every pair of images, the keypoints
//   of the same (category, instance_id, keypoint name); the geometry is
//   CALIBRATED (config 2) with E, qvec, tvec of the relative pose
//   cam2_from_cam1 from the session's poses, and every match an inlier.
// Annotations without instance identity, and the bunch rim keypoints (silhouette
// points, a different 3D point in every view), get keypoints but no matches.
ColmapDatabaseSummary WriteColmapDatabase(const Session& session, const ColmapKeypointMap& map,
                                          const std::filesystem::path& file);

// ---- seereach import colmap ----
struct ColmapImportOptions {
  std::filesystem::path model_dir;   // holds cameras.bin and images.bin, or cameras.txt and images.txt
  std::filesystem::path images_dir;  // image NAMEs of images.txt are relative to this
  std::filesystem::path output_dir;  // the new session directory
  bool overwrite = false;
  std::string session_id;  // empty: the output directory's name
  // Both or neither: written as a diagonal pose covariance on every view.
  std::optional<double> pose_sigma_rotation_deg;
  std::optional<double> pose_sigma_translation_mm;

  bool IsValid(std::string* error) const;
};

struct ColmapImportSummary {
  int num_cameras = 0;
  int num_views = 0;
  int num_hard_linked = 0;                 // images hard-linked into SESSION/images
  int num_copied = 0;                      // images copied (other filesystem, or linking refused)
  std::vector<std::string> source_models;  // COLMAP model name per camera, in file order
  bool binary = false;                     // the model was read from the .bin files
  int num_rigs = 0;                        // rigs.bin records (COLMAP 3.12 binary models)
  int num_frames = 0;                      // frames.bin records
  std::string ToText() const;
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
  // Also the inputs of `colmap point_triangulator`: database.db,
  // keypoint_map.json and sparse/ with empty POINTS2D lines (see
  // ExportColmapModel).
  bool write_database = false;

  bool IsValid(std::string* error) const;
};

struct ColmapExportSummary {
  int num_cameras = 0;
  int num_images = 0;
  int num_points2d = 0;
  // Directory (relative to the session) the image NAMEs are relative to:
  // "images" when every view's image lies under images/, else "".
  std::string image_root;
  std::optional<ColmapDatabaseSummary> database;  // with write_database
  std::string ToText() const;
};

// Writes cameras.txt, images.txt and an empty points3D.txt into a new
// directory, atomically. Each image's POINTS2D line lists the labelled
// keypoints (COCO v > 0) of that view, annotation by annotation in the
// order of annotations.json, each annotation's keypoints in its category's
// keypoint order, all with POINT3D_ID -1.
//
// With write_database the directory instead holds database.db
// (WriteColmapDatabase), keypoint_map.json and sparse/cameras.txt,
// sparse/images.txt (empty POINTS2D lines), sparse/points3D.txt (empty):
// `colmap point_triangulator --database_path DIR/database.db
// --input_path DIR/sparse` triangulates the session's observations with its
// poses fixed.
ColmapExportSummary ExportColmapModel(const ColmapExportOptions& options);

}  // namespace seereach
