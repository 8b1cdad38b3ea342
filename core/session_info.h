#pragma once
// A short human summary of a session (`seereach info`).

#include <filesystem>
#include <map>
#include <string>

#include "core/session.h"

namespace seereach {

struct CategoryCounts {
  int annotations = 0;         // detections over all views
  int instances = 0;           // distinct instance ids (0 when identity is unknown)
  int without_identity = 0;    // detections with no instance id
  int visible_keypoints = 0;   // COCO v = 2
  int occluded_keypoints = 0;  // COCO v = 1
};

struct SessionSummary {
  std::string session_id;
  std::string instruction;
  std::string source;
  int num_cameras = 0;
  // Per camera: its model's name, and a line with id, model, size, focal lengths.
  std::vector<std::string> camera_models;
  std::vector<std::string> cameras;
  int num_views = 0;
  int num_views_with_depth = 0;
  double depth_coverage = 0.0;  // share of depth pixels with a reading, over views with depth
  double depth_min_m = 0.0, depth_max_m = 0.0;
  double timestamp_span_s = 0.0;
  std::map<std::string, CategoryCounts> categories;

  std::string ToText() const;
  Json ToJson() const;
};

// Loads the session (throws InputError when it does not load) and summarises it.
SessionSummary SummarizeSession(const std::filesystem::path& session_dir);

}  // namespace seereach
