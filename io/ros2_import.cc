#include "io/ros2_import.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <set>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/json.h"

namespace fs = std::filesystem;

namespace seereach {

// ------------------------------------------------------------------ tf

std::string TfBuffer::Add(const RosTransformStamped& t, bool is_static) {
  const std::string& parent = t.header.frame_id;
  const std::string& child = t.child_frame_id;
  if (parent.empty() || child.empty()) return "empty frame name (header.frame_id or child_frame_id)";
  if (parent == child) return "frame '" + child + "' is its own parent";
  const double norm = t.rotation.norm();
  if (!std::isfinite(norm) || std::abs(norm - 1.0) > kQuaternionRejectTolerance) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.6g", norm);
    return "rotation of " + parent + " -> " + child + " is not a unit quaternion (norm " + buf + ", tolerance 1e-3)";
  }
  if (!t.translation.allFinite()) return "translation of " + parent + " -> " + child + " is not finite";
  auto [it, inserted] = edges_.try_emplace(child);
  Edge& edge = it->second;
  if (inserted) {
    edge.parent = parent;
    edge.is_static = is_static;
  } else if (edge.parent != parent) {
    return "frame '" + child + "' already has parent '" + edge.parent +
           "'; a tf tree gives each frame one parent, "
           "this transform names '" +
           parent + "'";
  } else if (edge.is_static != is_static) {
    return "transform " + parent + " -> " + child + " is published both on the static and the dynamic tf topic";
  }
  Pose pose;
  pose.rotation = t.rotation.normalized();
  pose.translation = t.translation;
  if (is_static) {
    // A newer static transform replaces the old one, as in tf2.
    edge.samples.assign(1, {0, pose});
  } else {
    const int64_t stamp = t.header.stamp.Nanoseconds();
    auto pos = std::lower_bound(edge.samples.begin(), edge.samples.end(), stamp,
                                [](const auto& s, int64_t v) { return s.first < v; });
    if (pos != edge.samples.end() && pos->first == stamp) {
      pos->second = pose;  // the later message for one stamp wins
    } else {
      edge.samples.insert(pos, {stamp, pose});
    }
  }
  ++frames_[parent];
  ++frames_[child];
  return "";
}

bool TfBuffer::HasFrame(const std::string& frame) const { return frames_.count(frame) > 0; }

std::vector<std::string> TfBuffer::Frames() const {
  std::vector<std::string> out;
  for (const auto& [name, n] : frames_) out.push_back(name);
  return out;
}

std::string TfBuffer::Root(const std::string& frame) const {
  std::string f = frame;
  for (size_t guard = 0; guard <= edges_.size(); ++guard) {
    auto it = edges_.find(f);
    if (it == edges_.end()) return f;
    f = it->second.parent;
  }
  return f;  // a cycle; Lookup reports it
}

namespace {
std::string Seconds(int64_t ns) {
  char buf[48];
  std::snprintf(buf, sizeof(buf), "%lld.%09lld", static_cast<long long>(ns / 1000000000),
                static_cast<long long>(std::llabs(ns % 1000000000)));
  return buf;
}
}  // namespace

std::optional<Pose> TfBuffer::EdgeAt(const std::string& child, const Edge& edge, int64_t t, std::string* why) const {
  if (edge.is_static) return edge.samples.front().second;
  const auto& s = edge.samples;
  auto hi = std::lower_bound(s.begin(), s.end(), t, [](const auto& a, int64_t v) { return a.first < v; });
  if (hi != s.end() && hi->first == t) return hi->second;
  if (hi == s.begin() || hi == s.end()) {
    const bool before = hi == s.begin();
    const double gap = before ? (s.front().first - t) * 1e-9 : (t - s.back().first) * 1e-9;
    char buf[48];
    std::snprintf(buf, sizeof(buf), "%.6f", gap);
    *why = "transform " + edge.parent + " -> " + child + " has no sample around t = " + Seconds(t) + " s: its " +
           std::to_string(s.size()) + " samples span [" + Seconds(s.front().first) + ", " + Seconds(s.back().first) +
           "] s, t is " + buf + " s " + (before ? "before the first" : "after the last") + " (tf does not extrapolate)";
    return std::nullopt;
  }
  const auto lo = hi - 1;
  const double alpha = static_cast<double>(t - lo->first) / static_cast<double>(hi->first - lo->first);
  Pose p;
  p.translation = (1.0 - alpha) * lo->second.translation + alpha * hi->second.translation;
  p.rotation = lo->second.rotation.slerp(alpha, hi->second.rotation).normalized();
  return p;
}

std::optional<Pose> TfBuffer::Lookup(const std::string& target, const std::string& source, int64_t t,
                                     std::string* why) const {
  for (const std::string* f : {&target, &source}) {
    if (!HasFrame(*f)) {
      std::string names;
      for (const std::string& n : Frames()) names += (names.empty() ? "" : ", ") + n;
      *why = "frame '" + *f + "' is not in the tf tree (frames: " + (names.empty() ? "none" : names) + ")";
      return std::nullopt;
    }
  }
  // root_from_frame for every frame on the way from `from` to its root.
  const auto chain = [&](const std::string& from, std::vector<std::pair<std::string, Pose>>* out) -> bool {
    std::string f = from;
    Pose acc;  // f_from_from, composed as we climb: parent_from_from = parent_from_f * f_from_from
    out->push_back({f, acc});
    while (true) {
      auto it = edges_.find(f);
      if (it == edges_.end()) return true;
      if (out->size() > edges_.size() + 1) {
        *why = "the tf tree has a cycle through '" + f + "'";
        return false;
      }
      const std::optional<Pose> step = EdgeAt(f, it->second, t, why);
      if (!step) return false;
      acc = *step * acc;
      f = it->second.parent;
      out->push_back({f, acc});
    }
  };
  std::vector<std::pair<std::string, Pose>> up_source, up_target;  // (frame, frame_from_start)
  if (!chain(source, &up_source) || !chain(target, &up_target)) return std::nullopt;
  // The lowest common ancestor: the first frame above source that is also above target.
  for (const auto& [frame, frame_from_source] : up_source) {
    for (const auto& [tframe, frame_from_target] : up_target) {
      if (tframe == frame) return frame_from_target.Inverse() * frame_from_source;
    }
  }
  *why = "frames '" + target + "' and '" + source + "' are not connected: '" + source + "' is in the tree of root '" +
         up_source.back().first + "', '" + target + "' in that of root '" + up_target.back().first + "'";
  return std::nullopt;
}

// ------------------------------------------------------------------ import

bool Ros2ImportOptions::IsValid(std::string* error) const {
  if (bag_dir.empty()) *error = "the bag directory is required";
  else if (output_dir.empty()) *error = "--out is required";
  else if (!std::isfinite(depth_max_offset_ms) || depth_max_offset_ms < 0)
    *error = "--depth-max-offset-ms must be >= 0";
  else if (!depth_topic.empty() && depth_topic == image_topic) *error = "--depth-topic and --image-topic are the same";
  else return true;
  return false;
}

std::string Ros2ImportSummary::ToText() const {
  char span[64];
  std::snprintf(span, sizeof(span), "%.3f s", last_stamp_s - first_stamp_s);
  return std::to_string(num_views) + " views from " + image_topic + " (" + std::to_string(num_with_depth) +
         " with depth" + (depth_topic.empty() ? std::string() : " from " + depth_topic) + "), camera " + camera_model +
         " from " + camera_info_topic + ", poses world_from_cam = " + world_frame + " <- " + camera_frame + " from " +
         std::to_string(num_tf_transforms) + " tf transforms, over " + span +
         (skipped.empty() ? std::string()
                          : "; " + std::to_string(skipped.size()) + " images without a pose skipped (listed in " +
                                kRos2ImportRejectsFileName + ")");
}

namespace {

std::string MessageItem(const std::string& topic, const Ros2Message& m) {
  return "topic " + topic + " message " + std::to_string(m.index) + " (row " + std::to_string(m.row_id) + ")";
}

Issue CdrIssue(const std::string& topic, const Ros2Message& m, const CdrError& e) {
  return Issue{
      m.file.string(), MessageItem(topic, m), e.field(),
      std::string(e.what()) + " (byte " + std::to_string(e.offset()) + " of " + std::to_string(m.data.size()) + ")"};
}

// Bytes per pixel of the encodings read; 0 for others.
int BytesPerPixel(const std::string& encoding) {
  if (encoding == "rgb8" || encoding == "bgr8") return 3;
  if (encoding == "mono8") return 1;
  if (encoding == "16UC1" || encoding == "mono16") return 2;
  if (encoding == "32FC1") return 4;
  return 0;
}

bool IsColour(const std::string& e) { return e == "rgb8" || e == "bgr8" || e == "mono8"; }
bool IsDepth(const std::string& e) { return e == "16UC1" || e == "mono16" || e == "32FC1"; }

// Size and layout checks shared by colour and depth; empty when fine.
std::string CheckImageLayout(const RosImage& img) {
  const int bpp = BytesPerPixel(img.encoding);
  if (img.width == 0 || img.height == 0)
    return "image is " + std::to_string(img.width) + "x" + std::to_string(img.height);
  if (static_cast<uint64_t>(img.step) < static_cast<uint64_t>(img.width) * bpp) {
    return "step " + std::to_string(img.step) + " is less than width " + std::to_string(img.width) + " x " +
           std::to_string(bpp) + " bytes per pixel of " + img.encoding;
  }
  if (static_cast<uint64_t>(img.step) * img.height != img.data.size()) {
    return "data holds " + std::to_string(img.data.size()) + " bytes, step x height = " + std::to_string(img.step) +
           " x " + std::to_string(img.height) + " = " + std::to_string(static_cast<uint64_t>(img.step) * img.height);
  }
  return "";
}

// BGR (or grey) image for PNG encoding.
cv::Mat ColourToMat(const RosImage& img) {
  const int type = img.encoding == "mono8" ? CV_8UC1 : CV_8UC3;
  const cv::Mat view(static_cast<int>(img.height), static_cast<int>(img.width), type,
                     const_cast<uint8_t*>(img.data.data()), img.step);
  cv::Mat out;
  if (img.encoding == "rgb8") {
    cv::cvtColor(view, out, cv::COLOR_RGB2BGR);
  } else {
    out = view.clone();
  }
  return out;
}

// 16-bit millimetres, 0 = no reading.
cv::Mat DepthToMillimetres(const RosImage& img) {
  const bool swap = (img.is_bigendian != 0) != (std::endian::native == std::endian::big);
  cv::Mat out(static_cast<int>(img.height), static_cast<int>(img.width), CV_16UC1);
  for (uint32_t y = 0; y < img.height; ++y) {
    const uint8_t* row = img.data.data() + static_cast<size_t>(y) * img.step;
    for (uint32_t x = 0; x < img.width; ++x) {
      uint16_t mm = 0;
      if (img.encoding == "32FC1") {
        uint8_t b[4];
        std::memcpy(b, row + 4 * x, 4);
        if (swap) std::reverse(b, b + 4);
        float metres;
        std::memcpy(&metres, b, 4);
        const double v = std::round(static_cast<double>(metres) * 1000.0);
        if (std::isfinite(v) && v > 0 && v <= 65535.0) mm = static_cast<uint16_t>(v);
      } else {
        uint8_t b[2];
        std::memcpy(b, row + 2 * x, 2);
        if (swap) std::swap(b[0], b[1]);
        std::memcpy(&mm, b, 2);
      }
      out.at<uint16_t>(static_cast<int>(y), static_cast<int>(x)) = mm;
    }
  }
  return out;
}

std::string TopicsOfType(const Ros2Bag& bag, const std::string& type) {
  std::string out;
  for (const Ros2Topic& t : bag.topics) {
    if (t.type == type) out += (out.empty() ? "" : ", ") + t.name;
  }
  return out.empty() ? "none" : out;
}

Camera CameraFromInfo(const RosCameraInfo& info, const std::string& file, const std::string& item,
                      std::vector<Issue>* issues) {
  Camera c;
  c.id = 1;
  c.width = static_cast<int>(info.width);
  c.height = static_cast<int>(info.height);
  const auto& k = info.k;
  c.fx = k[0];
  c.fy = k[4];
  c.cx = k[2];
  c.cy = k[5];
  const auto bad = [&](const std::string& field, const std::string& what) {
    issues->push_back(Issue{file, item, field, what});
  };
  if (info.width == 0 || info.height == 0 || info.width > 1000000 || info.height > 1000000) {
    bad("width", "camera size " + std::to_string(info.width) + "x" + std::to_string(info.height) +
                     " (0 means an uncalibrated camera)");
  }
  for (double v : k) {
    if (!std::isfinite(v)) {
      bad("k", "K holds a non-finite number");
      return c;
    }
  }
  if (!(k[0] > 0) || !(k[4] > 0)) bad("k", "focal lengths K[0], K[4] must be positive (all zero: not calibrated)");
  if (k[1] != 0) bad("k", "skew K[1] is not 0; seereach cameras have no skew");
  if (k[3] != 0 || k[6] != 0 || k[7] != 0 || k[8] != 1) bad("k", "K is not of the form [fx 0 cx; 0 fy cy; 0 0 1]");
  if (info.binning_x > 1 || info.binning_y > 1) bad("binning_x", "binning is not supported");
  const bool full_roi =
      (info.roi_width == 0 && info.roi_height == 0) || (info.roi_x_offset == 0 && info.roi_y_offset == 0 &&
                                                        info.roi_width == info.width && info.roi_height == info.height);
  if (!full_roi) bad("roi", "a region of interest is not supported");
  for (double v : info.d) {
    if (!std::isfinite(v)) {
      bad("d", "D holds a non-finite number");
      return c;
    }
  }
  const std::string& model = info.distortion_model;
  const bool all_zero = std::all_of(info.d.begin(), info.d.end(), [](double v) { return v == 0; });
  if (model == "plumb_bob" || model == "rational_polynomial") {
    const size_t want = model == "plumb_bob" ? 5 : 8;
    if (info.d.size() != want) {
      bad("d", model + " has " + std::to_string(want) + " coefficients, D has " + std::to_string(info.d.size()));
      return c;
    }
    if (model == "rational_polynomial" && (info.d[5] != 0 || info.d[6] != 0 || info.d[7] != 0)) {
      bad("d", "rational_polynomial with k4..k6 != 0 has no seereach camera model (OPENCV holds k1, k2, p1, p2, k3)");
      return c;
    }
    for (size_t i = 0; i < 5; ++i) c.distortion[i] = info.d[i];
    c.model = all_zero ? CameraModelType::kPinhole : CameraModelType::kOpenCV;
  } else if (model.empty() && all_zero) {
    c.model = CameraModelType::kPinhole;
  } else if (model == "equidistant" || model == "fisheye") {
    // ROS's equidistant model is OpenCV's cv::fisheye: D = k1, k2, k3, k4.
    if (info.d.size() != 4) {
      bad("d", model + " has 4 coefficients, D has " + std::to_string(info.d.size()));
      return c;
    }
    for (size_t i = 0; i < 4; ++i) c.distortion[i] = info.d[i];
    c.model = CameraModelType::kOpenCVFisheye;
  } else {
    bad("distortion_model",
        "'" + model + "' is not read (plumb_bob, rational_polynomial with k4..k6 = 0, equidistant, or none)");
  }
  return c;
}

bool SameCalibration(const RosCameraInfo& a, const RosCameraInfo& b) {
  return a.width == b.width && a.height == b.height && a.distortion_model == b.distortion_model && a.d == b.d &&
         a.k == b.k;
}

struct PendingView {
  int64_t stamp_ns = 0;
  bool skipped = false;  // no pose, left out with skip_unposed
  Ros2Message where;     // data not kept
  Pose world_from_cam;
  std::optional<size_t> depth;  // index into the depth messages
};

}  // namespace

Ros2ImportSummary ImportRos2Bag(const Ros2ImportOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("import ros2: " + error);
  if (!options.overwrite && fs::exists(options.output_dir)) {
    throw UsageError("output " + options.output_dir.string() +
                     " already exists; choose another path or pass --overwrite");
  }
  const Ros2Bag bag = OpenRos2Bag(options.bag_dir);
  const std::string metadata_file = (bag.dir / kRos2MetadataFile).string();
  Ros2ImportSummary summary;

  // Topics, by option or by type.
  const auto require_type = [&](const std::string& topic, const std::string& type, const std::string& option) {
    const Ros2Topic* t = bag.FindTopic(topic);
    if (t == nullptr) {
      throw InputError(Issue{metadata_file, "topic " + topic, "",
                             "not in the bag (" + option + "); " + type + " topics: " + TopicsOfType(bag, type)});
    }
    if (t->type != type) {
      throw InputError(Issue{metadata_file, "topic " + topic, "", "is " + t->type + ", " + option + " needs " + type});
    }
  };
  summary.image_topic = options.image_topic;
  if (summary.image_topic.empty()) {
    std::vector<std::string> candidates;
    for (const Ros2Topic& t : bag.topics) {
      if (t.type == kRosImageType && t.name != options.depth_topic) candidates.push_back(t.name);
    }
    if (candidates.size() != 1) {
      throw InputError(Issue{metadata_file, "", "",
                             std::to_string(candidates.size()) + " sensor_msgs/msg/Image topics (" +
                                 TopicsOfType(bag, kRosImageType) + "); name the colour one with --image-topic"});
    }
    summary.image_topic = candidates.front();
  }
  require_type(summary.image_topic, kRosImageType, "--image-topic");
  summary.depth_topic = options.depth_topic;
  if (!summary.depth_topic.empty()) require_type(summary.depth_topic, kRosImageType, "--depth-topic");
  summary.camera_info_topic = options.camera_info_topic;
  if (summary.camera_info_topic.empty()) {
    const std::string& it = summary.image_topic;
    const size_t slash = it.rfind('/');
    const std::string sibling = (slash == std::string::npos ? std::string() : it.substr(0, slash)) + "/camera_info";
    const Ros2Topic* s = bag.FindTopic(sibling);
    if (s != nullptr && s->type == kRosCameraInfoType) {
      summary.camera_info_topic = sibling;
    } else {
      std::vector<std::string> infos;
      for (const Ros2Topic& t : bag.topics) {
        if (t.type == kRosCameraInfoType) infos.push_back(t.name);
      }
      if (infos.size() != 1) {
        throw InputError(Issue{metadata_file, "", "",
                               "no camera calibration: " + std::to_string(infos.size()) +
                                   " sensor_msgs/msg/CameraInfo topics (" + TopicsOfType(bag, kRosCameraInfoType) +
                                   ") and no " + sibling + "; name one with --camera-info-topic"});
      }
      summary.camera_info_topic = infos.front();
    }
  }
  require_type(summary.camera_info_topic, kRosCameraInfoType, "--camera-info-topic");

  std::vector<Issue> issues;
  // The camera.
  std::optional<RosCameraInfo> info;
  std::string info_item;
  std::string info_file;
  ForEachRos2Message(bag, summary.camera_info_topic, [&](const Ros2Message& m) {
    try {
      RosCameraInfo ci = DecodeRosCameraInfo(m.data);
      if (!info) {
        info = ci;
        info_item = MessageItem(summary.camera_info_topic, m);
        info_file = m.file.string();
      } else if (!SameCalibration(*info, ci)) {
        issues.push_back(Issue{m.file.string(), MessageItem(summary.camera_info_topic, m), "",
                               "calibration (size, distortion_model, D or K) differs from " + info_item +
                                   "; a session camera has one calibration"});
      }
    } catch (const CdrError& e) {
      issues.push_back(CdrIssue(summary.camera_info_topic, m, e));
    }
  });
  if (!issues.empty()) throw InputError(std::move(issues));
  if (!info) throw InputError(Issue{metadata_file, "topic " + summary.camera_info_topic, "", "has no messages"});
  const Camera camera = CameraFromInfo(*info, info_file, info_item, &issues);
  if (!issues.empty()) throw InputError(std::move(issues));
  summary.camera_model = CameraModelName(camera.model);

  // The tf tree.
  TfBuffer tf;
  for (const auto& entry : {std::pair{options.tf_static_topic, true}, std::pair{options.tf_topic, false}}) {
    // Named copies: lambdas cannot capture structured bindings before clang 16.
    const std::string topic = entry.first;
    const bool is_static = entry.second;
    const Ros2Topic* t = bag.FindTopic(topic);
    if (t == nullptr) continue;
    if (t->type != kRosTfMessageType) {
      throw InputError(
          Issue{metadata_file, "topic " + topic, "", "is " + t->type + ", tf topics are " + kRosTfMessageType});
    }
    ForEachRos2Message(bag, topic, [&](const Ros2Message& m) {
      try {
        const std::vector<RosTransformStamped> transforms = DecodeRosTfMessage(m.data);
        for (size_t i = 0; i < transforms.size(); ++i) {
          const std::string why = tf.Add(transforms[i], is_static);
          if (!why.empty()) {
            issues.push_back(
                Issue{m.file.string(), MessageItem(topic, m), "transforms[" + std::to_string(i) + "]", why});
          }
          ++summary.num_tf_transforms;
        }
      } catch (const CdrError& e) {
        issues.push_back(CdrIssue(topic, m, e));
      }
    });
  }
  if (!issues.empty()) throw InputError(std::move(issues));

  // Depth stamps, for pairing.
  std::vector<int64_t> depth_stamps;
  if (!summary.depth_topic.empty()) {
    ForEachRos2Message(bag, summary.depth_topic, [&](const Ros2Message& m) {
      try {
        const RosImage img = DecodeRosImage(m.data);
        if (!IsDepth(img.encoding)) {
          issues.push_back(Issue{m.file.string(), MessageItem(summary.depth_topic, m), "encoding",
                                 "'" + img.encoding + "' is not a depth encoding (16UC1 millimetres, 32FC1 metres)"});
        } else if (const std::string why = CheckImageLayout(img); !why.empty()) {
          issues.push_back(Issue{m.file.string(), MessageItem(summary.depth_topic, m), "data", why});
        } else if (static_cast<int>(img.width) != camera.width || static_cast<int>(img.height) != camera.height) {
          issues.push_back(Issue{m.file.string(), MessageItem(summary.depth_topic, m), "width",
                                 "depth is " + std::to_string(img.width) + "x" + std::to_string(img.height) +
                                     " but the camera is " + std::to_string(camera.width) + "x" +
                                     std::to_string(camera.height) +
                                     ": depth must be registered to the colour camera (e.g. aligned_depth_to_color)"});
        }
        depth_stamps.push_back(img.header.stamp.Nanoseconds());
      } catch (const CdrError& e) {
        issues.push_back(CdrIssue(summary.depth_topic, m, e));
        depth_stamps.push_back(INT64_MIN);
      }
    });
  }

  // Colour images: decode, check, pose.
  std::vector<PendingView> pending;
  std::set<std::string> frame_ids;
  const int64_t depth_tolerance_ns = static_cast<int64_t>(std::llround(options.depth_max_offset_ms * 1e6));
  ForEachRos2Message(bag, summary.image_topic, [&](const Ros2Message& m) {
    const std::string item = MessageItem(summary.image_topic, m);
    RosImage img;
    try {
      img = DecodeRosImage(m.data);
    } catch (const CdrError& e) {
      issues.push_back(CdrIssue(summary.image_topic, m, e));
      return;
    }
    if (!IsColour(img.encoding)) {
      issues.push_back(Issue{m.file.string(), item, "encoding",
                             "'" + img.encoding + "' is not read (rgb8, bgr8, mono8" +
                                 (IsDepth(img.encoding) ? "; a depth image: pass its topic as --depth-topic" : "") +
                                 ")"});
      return;
    }
    if (const std::string why = CheckImageLayout(img); !why.empty()) {
      issues.push_back(Issue{m.file.string(), item, "data", why});
      return;
    }
    if (static_cast<int>(img.width) != camera.width || static_cast<int>(img.height) != camera.height) {
      issues.push_back(Issue{m.file.string(), item, "width",
                             "image is " + std::to_string(img.width) + "x" + std::to_string(img.height) +
                                 " but the camera (" + info_item + ") is " + std::to_string(camera.width) + "x" +
                                 std::to_string(camera.height)});
      return;
    }
    frame_ids.insert(img.header.frame_id);
    PendingView v;
    v.stamp_ns = img.header.stamp.Nanoseconds();
    v.where = m;
    v.where.data = {};
    pending.push_back(v);
  });
  if (!issues.empty()) throw InputError(std::move(issues));
  if (pending.empty()) throw InputError(Issue{metadata_file, "topic " + summary.image_topic, "", "has no messages"});

  summary.camera_frame = options.camera_frame;
  if (summary.camera_frame.empty()) {
    if (frame_ids.size() != 1) {
      std::string names;
      for (const std::string& f : frame_ids) names += (names.empty() ? "'" : ", '") + f + "'";
      throw InputError(Issue{metadata_file, "topic " + summary.image_topic, "header.frame_id",
                             "the images name " + std::to_string(frame_ids.size()) + " frames (" + names +
                                 "); name the camera's optical frame with --camera-frame"});
    }
    summary.camera_frame = *frame_ids.begin();
  }
  if (summary.camera_frame.empty()) {
    throw InputError(Issue{metadata_file, "topic " + summary.image_topic, "header.frame_id",
                           "is empty; name the camera's optical frame with --camera-frame"});
  }
  if (info->header.frame_id != summary.camera_frame) {
    summary.warnings.push_back("camera info frame '" + info->header.frame_id + "' differs from the camera frame '" +
                               summary.camera_frame + "'");
  }
  if (summary.camera_frame.find("optical") == std::string::npos) {
    summary.warnings.push_back("camera frame '" + summary.camera_frame +
                               "' is not named *_optical_frame: poses assume its axes are x right, y down, z forward "
                               "(REP 103 optical frame); pass the optical frame with --camera-frame if not");
  }
  if (!tf.HasFrame(summary.camera_frame) && options.world_frame != summary.camera_frame) {
    std::string names;
    for (const std::string& n : tf.Frames()) names += (names.empty() ? "" : ", ") + n;
    throw InputError(Issue{metadata_file, "topic " + summary.image_topic, "header.frame_id",
                           "camera frame '" + summary.camera_frame + "' is not in the tf tree of " + options.tf_topic +
                               " and " + options.tf_static_topic + " (frames: " + (names.empty() ? "none" : names) +
                               "); name it with --camera-frame, or pass --world-frame " + summary.camera_frame +
                               " for identity poses"});
  }
  summary.world_frame = options.world_frame.empty() ? tf.Root(summary.camera_frame) : options.world_frame;
  for (PendingView& v : pending) {
    std::string why;
    std::optional<Pose> pose;
    if (summary.world_frame == summary.camera_frame) {
      pose = Pose{};
    } else {
      pose = tf.Lookup(summary.world_frame, summary.camera_frame, v.stamp_ns, &why);
    }
    if (!pose && options.skip_unposed) {
      v.skipped = true;
      summary.skipped.push_back(
          Json{{"topic", summary.image_topic},
               {"message_index", v.where.index},
               {"file", v.where.file.filename().string()},
               {"row_id", v.where.row_id},
               {"stamp_ns", v.stamp_ns},
               {"reason", "no_pose"},
               {"message", "no pose " + summary.world_frame + " <- " + summary.camera_frame + ": " + why}});
      continue;
    }
    if (!pose) {
      issues.push_back(Issue{v.where.file.string(), MessageItem(summary.image_topic, v.where), "header.stamp",
                             "no pose " + summary.world_frame + " <- " + summary.camera_frame + ": " + why});
      continue;
    }
    v.world_from_cam = *pose;
    if (!depth_stamps.empty()) {
      size_t best = 0;
      int64_t best_gap = INT64_MAX;
      for (size_t d = 0; d < depth_stamps.size(); ++d) {
        if (depth_stamps[d] == INT64_MIN) continue;
        const int64_t gap = depth_stamps[d] > v.stamp_ns ? depth_stamps[d] - v.stamp_ns : v.stamp_ns - depth_stamps[d];
        if (gap < best_gap) {
          best_gap = gap;
          best = d;
        }
      }
      if (best_gap <= depth_tolerance_ns) v.depth = best;
    }
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  std::erase_if(pending, [](const PendingView& v) { return v.skipped; });
  if (pending.empty()) {
    throw InputError(Issue{metadata_file, "topic " + summary.image_topic, "header.stamp",
                           "no image has a pose " + summary.world_frame + " <- " + summary.camera_frame + " (" +
                               summary.skipped.front()["message"].get<std::string>() + ")"});
  }
  if (!summary.depth_topic.empty()) {
    const auto n =
        std::count_if(pending.begin(), pending.end(), [](const PendingView& v) { return v.depth.has_value(); });
    if (static_cast<size_t>(n) < pending.size()) {
      summary.warnings.push_back(std::to_string(pending.size() - n) + " of " + std::to_string(pending.size()) +
                                 " images have no depth image within " + std::to_string(options.depth_max_offset_ms) +
                                 " ms on " + summary.depth_topic);
    }
  }

  // The session.
  Session session;
  session.session_id = options.session_id;
  if (session.session_id.empty()) {
    fs::path out = options.output_dir;
    if (out.filename().empty()) out = out.parent_path();
    session.session_id = out.filename().string();
  }
  if (session.session_id.empty() || session.session_id == "." || session.session_id == "..")
    session.session_id = "ros2";
  session.provenance = Json{{"source", "capture"},
                            {"tool", "seereach import ros2"},
                            {"tool_version", SEEREACH_VERSION},
                            {"bag", fs::absolute(options.bag_dir).lexically_normal().string()},
                            {"image_topic", summary.image_topic},
                            {"camera_info_topic", summary.camera_info_topic},
                            {"world_frame", summary.world_frame},
                            {"camera_frame", summary.camera_frame}};
  if (!summary.depth_topic.empty()) session.provenance["depth_topic"] = summary.depth_topic;
  session.cameras.push_back(camera);
  std::map<size_t, std::vector<size_t>> views_of_depth;  // depth message index -> views
  std::map<int64_t, size_t> view_of_message;             // image message index -> view
  for (size_t i = 0; i < pending.size(); ++i) {
    view_of_message[pending[i].where.index] = i;
    char name[32];
    std::snprintf(name, sizeof(name), "%06zu.png", i + 1);
    View view;
    view.id = static_cast<int64_t>(i + 1);
    view.camera_id = camera.id;
    view.image = std::string("images/") + name;
    if (pending[i].depth) {
      view.depth = std::string("depth/") + name;
      views_of_depth[*pending[i].depth].push_back(i);
      ++summary.num_with_depth;
    }
    view.world_from_cam = pending[i].world_from_cam;
    view.timestamp_s = static_cast<double>(pending[i].stamp_ns) * 1e-9;
    session.views.push_back(std::move(view));
  }
  summary.first_stamp_s = session.views.front().timestamp_s;
  summary.last_stamp_s = session.views.back().timestamp_s;

  AtomicDirectory dir(options.output_dir, options.overwrite);
  ForEachRos2Message(bag, summary.image_topic, [&](const Ros2Message& m) {
    // Every message passed the checks above.
    const auto it = view_of_message.find(m.index);
    if (it == view_of_message.end()) return;  // skipped: no pose
    WriteImageAtomic(dir.staging() / session.views[it->second].image, ColourToMat(DecodeRosImage(m.data)));
  });
  if (!summary.depth_topic.empty()) {
    ForEachRos2Message(bag, summary.depth_topic, [&](const Ros2Message& m) {
      auto it = views_of_depth.find(static_cast<size_t>(m.index));
      if (it == views_of_depth.end()) return;
      const cv::Mat mm = DepthToMillimetres(DecodeRosImage(m.data));
      for (size_t v : it->second) WriteImageAtomic(dir.staging() / *session.views[v].depth, mm);
    });
  }
  SaveSession(session, dir.staging());
  if (!summary.skipped.empty()) {
    const Json rejects{{"format", "seereach.ros2_import_rejects"},
                       {"format_version", 1},
                       {"session_id", session.session_id},
                       {"bag", fs::absolute(options.bag_dir).lexically_normal().string()},
                       {"images", summary.skipped}};
    RequireJsonSchema(rejects, "ros2_import_rejects.schema.json", kRos2ImportRejectsFileName);
    WriteJsonFile(dir.staging() / kRos2ImportRejectsFileName, rejects);
  }
  dir.Commit();
  summary.num_views = static_cast<int>(session.views.size());
  return summary;
}

}  // namespace seereach
