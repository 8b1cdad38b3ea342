#include "core/session_info.h"

#include <algorithm>
#include <cstdio>
#include <limits>
#include <set>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

namespace seereach {

SessionSummary SummarizeSession(const std::filesystem::path& session_dir) {
  const Session s = LoadSession(session_dir);
  SessionSummary out;
  out.session_id = s.session_id;
  out.instruction = s.instruction;
  out.source = s.provenance.value("source", std::string("unknown"));
  out.num_cameras = static_cast<int>(s.cameras.size());
  for (const Camera& c : s.cameras) {
    char line[160];
    std::snprintf(line, sizeof line, "camera %lld: %s %dx%d, fx %.1f, fy %.1f", static_cast<long long>(c.id),
                  CameraModelName(c.model).c_str(), c.width, c.height, c.fx, c.fy);
    out.cameras.push_back(line);
    out.camera_models.push_back(CameraModelName(c.model));
  }
  out.num_views = static_cast<int>(s.views.size());
  double t_min = std::numeric_limits<double>::infinity(), t_max = -t_min;
  uint64_t valid = 0, total = 0;
  uint16_t d_min = std::numeric_limits<uint16_t>::max(), d_max = 0;
  for (const View& v : s.views) {
    t_min = std::min(t_min, v.timestamp_s);
    t_max = std::max(t_max, v.timestamp_s);
    if (!v.depth) continue;
    const cv::Mat depth = cv::imread((s.root / *v.depth).string(), cv::IMREAD_UNCHANGED);
    if (depth.empty() || depth.type() != CV_16UC1) {
      throw InputError(Issue{(s.root / *v.depth).string(), "view " + std::to_string(v.id), "",
                             "depth map missing or not 16-bit; run 'seereach validate'"});
    }
    ++out.num_views_with_depth;
    total += depth.total();
    for (int r = 0; r < depth.rows; ++r) {
      const uint16_t* row = depth.ptr<uint16_t>(r);
      for (int c = 0; c < depth.cols; ++c) {
        if (row[c] == 0) continue;
        ++valid;
        d_min = std::min(d_min, row[c]);
        d_max = std::max(d_max, row[c]);
      }
    }
  }
  out.timestamp_span_s = s.views.empty() ? 0.0 : t_max - t_min;
  out.depth_coverage = total ? static_cast<double>(valid) / static_cast<double>(total) : 0.0;
  if (valid) {
    out.depth_min_m = d_min / 1000.0;
    out.depth_max_m = d_max / 1000.0;
  }
  if (s.annotations) {
    std::map<std::string, std::set<int64_t>> instances;
    for (const auto& c : s.annotations->categories) out.categories[c.name];
    for (const auto& a : s.annotations->annotations) {
      const KeypointCategory* cat = s.annotations->FindCategory(a.category_id);
      CategoryCounts& counts = out.categories[cat->name];
      ++counts.annotations;
      if (a.instance_id) instances[cat->name].insert(*a.instance_id);
      else ++counts.without_identity;
      for (const Keypoint& k : a.keypoints) {
        counts.visible_keypoints += k.visibility == 2;
        counts.occluded_keypoints += k.visibility == 1;
      }
    }
    for (auto& [name, ids] : instances) out.categories[name].instances = static_cast<int>(ids.size());
  }
  return out;
}

std::string SessionSummary::ToText() const {
  char buf[512];
  std::string out;
  std::snprintf(buf, sizeof buf, "session %s (source: %s)\n", session_id.c_str(), source.c_str());
  out += buf;
  if (!instruction.empty()) out += "  instruction: " + instruction + "\n";
  std::snprintf(buf, sizeof buf, "  cameras: %d\n", num_cameras);
  out += buf;
  for (const std::string& c : cameras) out += "    " + c + "\n";
  std::snprintf(buf, sizeof buf, "  views: %d (%.2f s span)\n", num_views, timestamp_span_s);
  out += buf;
  if (num_views_with_depth) {
    std::snprintf(buf, sizeof buf, "  depth: %d views, %.1f %% of pixels with a reading, %.3f-%.3f m\n",
                  num_views_with_depth, 100.0 * depth_coverage, depth_min_m, depth_max_m);
  } else {
    std::snprintf(buf, sizeof buf, "  depth: none\n");
  }
  out += buf;
  if (categories.empty()) out += "  annotations: none\n";
  for (const auto& [name, c] : categories) {
    std::snprintf(
        buf, sizeof buf, "  %s: %d detections, %d instances%s, keypoints %d visible / %d occluded\n", name.c_str(),
        c.annotations, c.instances,
        c.without_identity ? (" (" + std::to_string(c.without_identity) + " detections without identity)").c_str() : "",
        c.visible_keypoints, c.occluded_keypoints);
    out += buf;
  }
  return out;
}

Json SessionSummary::ToJson() const {
  Json cats = Json::object();
  for (const auto& [name, c] : categories) {
    cats[name] = {{"annotations", c.annotations},
                  {"instances", c.instances},
                  {"without_identity", c.without_identity},
                  {"visible_keypoints", c.visible_keypoints},
                  {"occluded_keypoints", c.occluded_keypoints}};
  }
  return Json{{"session_id", session_id},
              {"instruction", instruction},
              {"source", source},
              {"cameras", num_cameras},
              {"camera_models", camera_models},
              {"views", num_views},
              {"views_with_depth", num_views_with_depth},
              {"depth_coverage", depth_coverage},
              {"depth_min_m", depth_min_m},
              {"depth_max_m", depth_max_m},
              {"timestamp_span_s", timestamp_span_s},
              {"categories", cats}};
}

}  // namespace seereach
