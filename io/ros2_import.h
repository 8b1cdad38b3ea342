#pragma once
// `seereach import ros2`: a robot recording (a ROS 2 bag in rosbag2's SQLite
// storage, io/ros2_bag.h) to a session (docs/importers.md).
//
// - Images: sensor_msgs/msg/Image in rgb8, bgr8 or mono8 become
//   SESSION/images/NNNNNN.png (lossless), one view per message, in
//   recording order; view ids 1, 2, ...; timestamp_s = header.stamp.
// - Depth (optional): sensor_msgs/msg/Image in 16UC1 (millimetres, REP 118)
//   or 32FC1 (metres) registered to the colour camera (same size), paired
//   with the colour image of the nearest header stamp within a tolerance,
//   written as 16-bit PNG millimetres (non-finite, non-positive and beyond
//   65.535 m readings become 0 = no reading).
// - Camera: sensor_msgs/msg/CameraInfo (K, D, size; every message must
//   agree). plumb_bob and rational_polynomial with k4..k6 = 0 become OPENCV
//   (PINHOLE when D is zero), equidistant becomes OPENCV_FISHEYE; other
//   models are refused by name. ROS and seereach both put pixel centres at integers,
//   so K is taken as it is.
// - Poses: world_from_cam = the tf chain (tf2_msgs/msg/TFMessage on /tf and
//   /tf_static) from the camera frame to the world frame at each image's
//   header stamp. Dynamic transforms are interpolated between the two
//   samples around the stamp (translation linearly, rotation by slerp), as
//   tf2 does; a stamp outside a transform's samples is an error (no
//   extrapolation). The camera frame must be an optical frame (x right,
//   y down, z forward: REP 103's *_optical_frame), as the session's camera
//   axes are.
//
// Everything is decoded and checked before anything is written; problems
// name the .db3 file, the topic and message index and the CDR field.

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/json.h"
#include "core/session.h"
#include "io/ros2_bag.h"

namespace seereach {

// The tf tree over a whole bag: for each child frame its parent and its
// samples (one for a static transform).
class TfBuffer {
 public:
  // Adds one transform. Returns an empty string, or why it was refused (a
  // quaternion that is not unit within kQuaternionRejectTolerance, a child
  // that already has another parent, a frame that is its own parent).
  std::string Add(const RosTransformStamped& transform, bool is_static);

  // target_from_source at time t: maps source-frame coordinates into the
  // target frame. nullopt with `why` set when a frame is unknown, the two
  // are not connected, or a dynamic transform on the path has no samples
  // around t.
  std::optional<Pose> Lookup(const std::string& target, const std::string& source, int64_t t_ns,
                             std::string* why) const;

  bool HasFrame(const std::string& frame) const;
  // The root of `frame`'s tree (the frame itself when it has no parent).
  std::string Root(const std::string& frame) const;
  std::vector<std::string> Frames() const;  // sorted

 private:
  struct Edge {
    std::string parent;
    bool is_static = false;
    std::vector<std::pair<int64_t, Pose>> samples;  // parent_from_child, sorted by stamp
  };
  // parent_from_child of `child`'s edge at t.
  std::optional<Pose> EdgeAt(const std::string& child, const Edge& edge, int64_t t_ns, std::string* why) const;

  std::map<std::string, Edge> edges_;  // by child frame
  std::map<std::string, int> frames_;  // every frame named, parent or child
};

// Images left out by skip_unposed (schemas/ros2_import_rejects.schema.json).
inline constexpr const char* kRos2ImportRejectsFileName = "ros2_import_rejects.json";

struct Ros2ImportOptions {
  std::filesystem::path bag_dir;     // holds metadata.yaml
  std::filesystem::path output_dir;  // the new session directory
  bool overwrite = false;
  std::string session_id;         // empty: the output directory's name
  std::string image_topic;        // empty: the bag's only Image topic (besides depth_topic)
  std::string depth_topic;        // empty: no depth
  std::string camera_info_topic;  // empty: IMAGE_TOPIC's sibling camera_info, else the only CameraInfo topic
  std::string world_frame;        // empty: the root of the camera frame's tf tree
  std::string camera_frame;       // empty: the images' header.frame_id
  std::string tf_topic = "/tf";
  std::string tf_static_topic = "/tf_static";
  // A depth image pairs with the colour image whose header stamp is nearest,
  // when at most this far apart.
  double depth_max_offset_ms = 10.0;
  // Images whose stamp the tf samples do not cover (typically the first
  // frames, before tf is published) are left out and listed in
  // SESSION/ros2_import_rejects.json instead of being errors.
  bool skip_unposed = false;

  bool IsValid(std::string* error) const;
};

struct Ros2ImportSummary {
  int num_views = 0;
  int num_with_depth = 0;
  std::string image_topic, depth_topic, camera_info_topic;
  std::string camera_model;  // session model name
  std::string world_frame, camera_frame;
  int num_tf_transforms = 0;  // transforms read from the tf topics
  double first_stamp_s = 0, last_stamp_s = 0;
  std::vector<std::string> warnings;
  // With skip_unposed: the images left out (entries of ros2_import_rejects.json).
  std::vector<Json> skipped;
  std::string ToText() const;
};

// Throws InputError for bad input (nothing is written) and UsageError for
// invalid options or an existing output without overwrite.
Ros2ImportSummary ImportRos2Bag(const Ros2ImportOptions& options);

}  // namespace seereach
