#pragma once
// The capture writer behind `seereach sim`: plans the robot's views of each
// bunch, renders them, and writes a capture session in the same format as a
// real one (docs/session-format.md) plus ground_truth.json with the exact
// geometry and, for every view × bunch, what the criterion of docs/design.md §2
// says and what ray casting says.
//
// "Measured" versus true: the session holds what a robot would record —
// poses with noise and the matching covariance, keypoints with pixel noise,
// missed and outlier detections, COCO visibility from ray casting, depth with
// noise and holes. ground_truth.json holds the truth those were made from.
//
// Determinism: every view draws from its own Rng stream (seed, view), every
// random choice happens in a fixed order, and views are rendered in
// parallel into preallocated slots, so the output is byte-identical for any
// thread count.

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "core/json.h"
#include "core/session.h"
#include "sim/cultivar.h"
#include "sim/scene.h"

namespace seereach::sim {

struct SensorNoiseOptions {
  double pose_sigma_translation_mm = 2.0;  // per axis, camera centre
  double pose_sigma_rotation_deg = 0.2;    // per axis, world-frame left perturbation
  double keypoint_sigma_px = 1.0;          // isotropic Gaussian per keypoint
  double missed_detection_rate = 0.02;     // an instance is not annotated in a view
  double outlier_rate = 0.05;              // a keypoint lands far from the truth
  double outlier_min_px = 15.0;            // outliers are displaced by at least this
  double outlier_max_px = 80.0;
  double depth_sigma_mm_at_1m = 2.0;  // depth noise grows with z^2 (structured light / stereo)
  double depth_hole_rate = 0.01;      // pixels without a reading

  bool IsValid(std::string* error) const;
  Json ToJson() const;
  static SensorNoiseOptions Exact();  // everything zero
};

// What the sign is about (docs/design.md §2: "the target radius r_B is a
// parameter"): the peduncle's cut zone (a disk of the cut-zone radius at
// the cut point), or the whole bunch (a disk of the bunch radius at its centre).
enum class TargetKind { kCutZone, kBunch };
const char* TargetKindName(TargetKind kind);

// The target of a bunch under `kind`: centre and radius.
struct TargetDisk {
  Eigen::Vector3d centre_world;
  double radius_m;
};
TargetDisk BunchTarget(const Bunch& bunch, TargetKind kind);

struct CaptureOptions {
  TargetKind target = TargetKind::kCutZone;
  int views_per_bunch = 8;
  // Views aim at the target; camera-to-target distances span this range
  // (stratified, one stratum per view), where d* of lateral leaves falls.
  double standoff_min_m = 0.3;
  double standoff_max_m = 1.1;
  // The closest camera-to-target distance the arm can reach; the ray-cast
  // "does approaching clear the target" check goes down to it.
  double closest_reach_m = 0.2;
  // The physical sign s_phys (ground_truth.json): the target counts as
  // visible when at least this fraction of it is (v_min), and its visible
  // fraction is cast at this many distances from d down to the closest
  // admissible reach (at most 2 cm apart).
  double visible_fraction_min = 0.95;
  int approach_distances = 32;
  // Camera centre offsets perpendicular to the bunch's approach axis,
  // uniform in ±this (lateral and height).
  double lateral_offset_max_m = 0.2;
  double height_offset_max_m = 0.2;
  // Wrist camera: the optical axis deviates from the target by N(0, sd)
  // about each image axis, and rolls by N(0, roll_sd).
  double tilt_sd_deg = 2.0;
  double roll_sd_deg = 3.0;
  int width = 640;
  int height = 480;
  double horizontal_fov_deg = 60.0;
  // The wrist camera's model (core/camera_model.h): OPENCV has mild barrel
  // distortion; OPENCV_FISHEYE and FOV are wide-angle lenses whose focal
  // length puts the horizontal field of view at the image border.
  CameraModelType camera_model = CameraModelType::kOpenCV;
  bool identity = true;  // write instance ids on annotations
  bool write_depth = true;
  bool write_masks = true;  // 16-bit instance masks (masks/), as a segmenter would give
  SensorNoiseOptions noise;
  uint64_t seed = 0;
  int num_threads = 1;
  bool show_progress = true;

  bool IsValid(std::string* error) const;
};

struct CaptureSummary {
  int num_bunches = 0;
  int num_leaves = 0;
  int num_views = 0;
  int num_annotations = 0;
  int num_missed = 0;
  int num_outlier_keypoints = 0;
  int num_view_bunch_pairs = 0;
  int signs_helps = 0, signs_hurts = 0, signs_none = 0;  // criterion, per view × bunch
  // Views whose criterion sign and ray-cast outcome disagree (see ground_truth docs).
  int criterion_raycast_disagreements = 0;
  // Confusion matrices against the physical sign s_phys: [model sign][s_phys],
  // index 0 = +1, 1 = −1, 2 = 0. "criterion" is the disk criterion, "polygon"
  // the lobed-polygon model (labeling/leaf_shape.h), "outline" the
  // depth-outline model, all on the true geometry.
  std::array<std::array<int, 3>, 3> criterion_vs_s_phys{};
  std::array<std::array<int, 3>, 3> polygon_vs_s_phys{};
  std::array<std::array<int, 3>, 3> outline_vs_s_phys{};
  double seconds_scene = 0, seconds_render = 0, seconds_write = 0, total_time_s = 0;

  std::string ToText() const;
};

// Simulates and writes SESSION (which must not exist unless `overwrite`).
// The session directory appears atomically. Its provenance records every
// scene and capture option (see OptionsFromProvenance) and a digest of the
// scene, so the same scene can be regenerated from a session's provenance.
CaptureSummary SimulateCapture(const Cultivar& cultivar, const SceneOptions& scene_options,
                               const CaptureOptions& options, const std::filesystem::path& out_dir,
                               bool overwrite = false);

// FNV-1a over the scene's ground-truth geometry (provenance "scene_digest"):
// the same scene gives the same digest, another cultivar file, seed or
// generator another.
std::string SceneDigest(const VineyardScene& scene);

// A view given from outside instead of planned by the simulator (a sample
// plan, docs/sampling.md): rendered exactly at `world_from_cam` (the true
// pose; the session's pose carries the sensor noise of the options).
struct GivenView {
  int64_t view_id = 0;
  int64_t bunch_instance_id = 0;  // the bunch the view is for (annotation instance id)
  Pose world_from_cam;
};

struct GivenViews {
  std::string session_id;  // of the session written
  std::vector<GivenView> views;
  Json plan_provenance = Json::object();  // recorded as provenance.plan
  // The scene the views were planned in (provenance "scene_digest"): the
  // regenerated scene must be the same, else the poses mean nothing.
  std::string scene_digest;
  // Where the views come from, for messages: the file and the JSON pointer
  // of its views array (view i is at views_pointer/i).
  std::string file;
  std::string views_pointer;
};

// Simulates the scene of (cultivar, scene_options, options.seed) and renders
// exactly `given.views`, in their order. Throws InputError naming
// given.file and the field when a view's bunch is not in the scene, view
// ids repeat, or the scene digest differs.
CaptureSummary SimulateGivenViews(const Cultivar& cultivar, const SceneOptions& scene_options,
                                  const CaptureOptions& options, const GivenViews& given,
                                  const std::filesystem::path& out_dir, bool overwrite = false);

// The options a session's provenance records (keys "cultivar", "seed",
// "noise", "scene", "capture", "scene_digest"), as written by
// SimulateCapture. num_threads and show_progress keep their defaults.
// Throws InputError naming `file` and `pointer` + the key when the
// provenance is not a simulator's or lacks an option.
struct SimProvenance {
  std::string cultivar;
  SceneOptions scene;
  CaptureOptions capture;
  std::string scene_digest;
};
SimProvenance OptionsFromProvenance(const Json& provenance, const std::string& file, const std::string& pointer);

}  // namespace seereach::sim
