#include "sim/capture.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "core/atomic_file.h"
#include "core/camera_model.h"
#include "core/image_io.h"
#include "core/log.h"
#include "core/math.h"
#include "core/parallel.h"
#include "core/pose_json.h"
#include "core/progress.h"
#include "core/rng.h"
#include "core/session.h"
#include "labeling/criterion.h"
#include "labeling/leaf_shape.h"
#include "reconstruction/leaf_outline.h"
#include "sim/approach_sign.h"
#include "sim/renderer.h"
#include "sim/visibility.h"

namespace fs = std::filesystem;

namespace seereach::sim {
namespace {

constexpr int64_t kBunchCategoryId = 1;
constexpr int64_t kLeafCategoryId = 2;
// How close the camera may come to a leaf (or other obstacle) it would
// otherwise push through.

// Index of a sign in the confusion matrices: +1 → 0, −1 → 1, 0 → 2.
int SignIndex(int sign) { return sign > 0 ? 0 : (sign < 0 ? 1 : 2); }

Json ConfusionJson(const std::array<std::array<int, 3>, 3>& m) {
  Json rows = Json::array();
  for (const auto& row : m) rows.push_back(Json::array({row[0], row[1], row[2]}));
  return rows;
}

// Rng streams: one per view for planning, one per view for sensor noise, so
// adding a noise draw never changes where the cameras are.
constexpr uint64_t kPlanStream = 1ull << 40;
constexpr uint64_t kNoiseStream = 2ull << 40;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

Json Vec(const Eigen::Vector3d& v) { return Json::array({v.x(), v.y(), v.z()}); }

Eigen::Matrix3d ExpSO3(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (angle < 1e-15) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

// Camera at `centre` looking along `forward`, image y towards world down.
Eigen::Matrix3d LookRotation(const Eigen::Vector3d& forward) {
  const Eigen::Vector3d z = forward.normalized();
  Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ());
  if (x.norm() < 1e-9) x = Eigen::Vector3d::UnitX();
  x.normalize();
  Eigen::Matrix3d r;
  r.col(0) = x;
  r.col(1) = z.cross(x);
  r.col(2) = z;
  return r;
}

Camera MakeCamera(const CaptureOptions& o) {
  Camera c;
  c.id = 1;
  c.width = o.width;
  c.height = o.height;
  c.model = o.camera_model;
  c.cx = 0.5 * (o.width - 1);
  c.cy = 0.5 * (o.height - 1);
  const double half_fov_rad = DegToRad(0.5 * o.horizontal_fov_deg);
  switch (o.camera_model) {
    case CameraModelType::kPinhole:
    case CameraModelType::kOpenCV: {
      c.fx = c.fy = 0.5 * o.width / std::tan(half_fov_rad);
      if (o.camera_model == CameraModelType::kOpenCV) c.distortion = {-0.05, 0.01, 0.0, 0.0, 0.0};
      break;
    }
    case CameraModelType::kOpenCVFisheye:
    case CameraModelType::kFov: {
      // Coefficients of the order real wide-angle wrist cameras calibrate to.
      c.distortion = o.camera_model == CameraModelType::kOpenCVFisheye
                         ? std::array<double, 5>{0.02, -0.01, 0.002, 0.0, 0.0}
                         : std::array<double, 5>{0.9, 0.0, 0.0, 0.0, 0.0};
      double xd, yd;
      ApplyDistortion(c, std::tan(half_fov_rad), 0.0, &xd, &yd);
      c.fx = c.fy = 0.5 * o.width / xd;
      break;
    }
  }
  return c;
}

struct PlannedView {
  int64_t view_id = 0;
  int target_bunch = 0;
  Pose true_world_from_cam;
  Pose measured_world_from_cam;
};

struct ViewOutput {
  std::vector<KeypointAnnotation> annotations;  // ids assigned later, in view order
  Json ground_truth;
  int missed = 0;
  int outliers = 0;
  int helps = 0, hurts = 0, none = 0, pairs = 0, disagreements = 0;
  std::array<std::array<int, 3>, 3> criterion_vs_s_phys{}, polygon_vs_s_phys{}, outline_vs_s_phys{};
};

// What the robot records: the pose with noise; the covariance written with
// it says how much.
Pose MeasuredPose(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& centre, const SensorNoiseOptions& noise,
                  Rng* rng) {
  const double sr = DegToRad(noise.pose_sigma_rotation_deg);
  const double st = noise.pose_sigma_translation_mm * 1e-3;
  // One draw per statement, in the order GCC gives the expression they
  // replace (core/rng.h).
  Eigen::Vector3d dtheta, dt;
  for (int i = 2; i >= 0; --i) dtheta[i] = rng->Normal(0, sr);
  for (int i = 2; i >= 0; --i) dt[i] = rng->Normal(0, st);
  Pose measured;
  measured.rotation = Eigen::Quaterniond(ExpSO3(dtheta) * rotation).normalized();
  measured.translation = centre + dt;
  return measured;
}

// A keypoint's 3D point and the instances it belongs to (ignored when
// testing whether it is hidden).
struct KeypointSource {
  Eigen::Vector3d point_world;
  std::vector<int32_t> own_instances;
};

// The outline of a flat mesh in its xy plane about the origin: along each of
// `num_rays` rays at equal angles, the farthest crossing of a boundary edge
// (an edge of one triangle only); rays that cross none are left out.
std::vector<Eigen::Vector2d> MeshOutline(const TriangleMesh& mesh, int num_rays) {
  std::map<std::pair<int, int>, int> edge_count;
  for (const Eigen::Vector3i& t : mesh.triangles) {
    for (int k = 0; k < 3; ++k) {
      const int a = t[k], b = t[(k + 1) % 3];
      ++edge_count[{std::min(a, b), std::max(a, b)}];
    }
  }
  std::vector<Eigen::Vector2d> out;
  for (int i = 0; i < num_rays; ++i) {
    const double angle = -M_PI + 2.0 * M_PI * i / num_rays;
    const Eigen::Vector2d dir(std::cos(angle), std::sin(angle));
    double best = 0;
    for (const auto& [edge, count] : edge_count) {
      if (count != 1) continue;
      const Eigen::Vector2d p = mesh.vertices[edge.first].head<2>().cast<double>();
      const Eigen::Vector2d q = mesh.vertices[edge.second].head<2>().cast<double>();
      // Solve t dir = p + s (q − p), s in [0, 1].
      const Eigen::Vector2d e = q - p;
      const double den = dir.x() * (-e.y()) - dir.y() * (-e.x());
      if (std::abs(den) < 1e-15) continue;
      const double t = (p.x() * (-e.y()) - p.y() * (-e.x())) / den;
      const double s = (dir.x() * p.y() - dir.y() * p.x()) / den;
      if (s >= 0 && s <= 1 && t > best) best = t;
    }
    if (best > 0) out.push_back(best * dir);
  }
  return out;
}

class CaptureWriter {
 public:
  CaptureWriter(const VineyardScene& scene, const Renderer& renderer, const Camera& camera,
                const CaptureOptions& options)
      : scene_(scene), renderer_(renderer), camera_(camera), o_(options) {
    for (const RenderObject& obj : scene.render.objects) {
      for (const Leaf& leaf : scene.leaves) {
        if (obj.instance_id == leaf.instance_id) leaf_objects_[leaf.id] = &obj;
      }
    }
    leaf_outline_ = LeafOutlinePoints();
    // The lobed-polygon model of every leaf from its true keypoints, as
    // reconstruction would estimate them without noise.
    for (const Leaf& leaf : scene.leaves) {
      const auto it = leaf_objects_.find(leaf.id);
      if (it == leaf_objects_.end() || leaf_outline_.size() != 4) continue;
      LeafKeypoints k;
      k.centre = leaf.centre_world;
      k.tip = it->second->world_from_object * leaf_outline_[0];
      k.base = it->second->world_from_object * leaf_outline_[1];
      k.left = it->second->world_from_object * leaf_outline_[2];
      k.right = it->second->world_from_object * leaf_outline_[3];
      k.normal = leaf.normal_world.normalized();
      LeafShape shape;
      std::string error;
      if (!BuildLeafShape(k, &shape, &error)) continue;
      leaf_keypoints_[leaf.id] = k;
      leaf_polygons_[leaf.id] = PlaceLeafShape(shape, k.centre, k.normal, k.tip - k.centre);
    }
    // The depth-outline model of every leaf from its mesh's own outline
    // (the rays of reconstruction/leaf_outline.h against the mesh's boundary
    // edges), as depth fusion would measure it without noise or occlusion.
    if (!leaf_objects_.empty()) {
      const std::vector<Eigen::Vector2d> unit =
          MeshOutline(*leaf_objects_.begin()->second->mesh, kDefaultLeafOutlineRays);
      for (const auto& [leaf_id, object] : leaf_objects_) {
        std::vector<Eigen::Vector3d>& polygon = leaf_outlines_[leaf_id];
        for (const Eigen::Vector2d& v : unit)
          polygon.push_back(object->world_from_object * Eigen::Vector3d(v.x(), v.y(), 0));
      }
    }
  }

  // True keypoints of a leaf (centre, tip, base, left, right), for ground_truth.json.
  Json LeafKeypointsJson(int leaf_id) const {
    const auto it = leaf_keypoints_.find(leaf_id);
    if (it == leaf_keypoints_.end()) return nullptr;
    const LeafKeypoints& k = it->second;
    return Json{{"centre", Vec(k.centre)},
                {"tip", Vec(k.tip)},
                {"base", Vec(k.base)},
                {"left", Vec(k.left)},
                {"right", Vec(k.right)}};
  }

  std::vector<PlannedView> PlanViews() const {
    std::vector<PlannedView> views;
    const int m = o_.views_per_bunch;
    for (const Bunch& b : scene_.bunches) {
      for (int k = 0; k < m; ++k) {
        PlannedView v;
        v.view_id = static_cast<int64_t>(views.size()) + 1;
        v.target_bunch = b.id;
        Rng rng(o_.seed, kPlanStream + static_cast<uint64_t>(v.view_id));
        const Eigen::Vector3d target = BunchTarget(b, o_.target).centre_world;
        const Eigen::Vector3d u = b.approach_dir_world.normalized();
        Eigen::Vector3d e1 = u.cross(Eigen::Vector3d::UnitZ());
        if (e1.norm() < 1e-9) e1 = Eigen::Vector3d::UnitX();
        e1.normalize();
        const Eigen::Vector3d e2 = e1.cross(u).normalized();
        // Stratified distances: every view of a bunch in its own slice of
        // the standoff range, so the range is covered for any M.
        const double d = o_.standoff_min_m + (k + rng.Uniform()) / m * (o_.standoff_max_m - o_.standoff_min_m);
        // One draw per statement, in the order GCC gives the expression they
        // replace (core/rng.h).
        const double height_offset = rng.Uniform(-o_.height_offset_max_m, o_.height_offset_max_m);
        const double lateral_offset = rng.Uniform(-o_.lateral_offset_max_m, o_.lateral_offset_max_m);
        const Eigen::Vector3d centre = target - d * u + lateral_offset * e1 + height_offset * e2;
        const Eigen::Matrix3d aim = LookRotation(target - centre);
        Eigen::Matrix3d rotation = aim;
        // Wrist tilt: retry until the target stays in the image.
        for (int attempt = 0; attempt < 10; ++attempt) {
          // One draw per statement, in the order GCC gives the expression they
          // replace (core/rng.h).
          const double roll = rng.Normal(0, DegToRad(o_.roll_sd_deg));
          const double tilt_y = rng.Normal(0, DegToRad(o_.tilt_sd_deg));
          const double tilt_x = rng.Normal(0, DegToRad(o_.tilt_sd_deg));
          const Eigen::Matrix3d tilt =
              (Eigen::AngleAxisd(tilt_x, Eigen::Vector3d::UnitX()) *
               Eigen::AngleAxisd(tilt_y, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()))
                  .toRotationMatrix();
          rotation = aim * tilt;
          Pose p;
          p.rotation = Eigen::Quaterniond(rotation);
          p.translation = centre;
          const auto px = ProjectWorldPoint(camera_, p, target);
          if (px && px->x() > 0.1 * camera_.width && px->x() < 0.9 * camera_.width && px->y() > 0.1 * camera_.height &&
              px->y() < 0.9 * camera_.height) {
            break;
          }
          rotation = aim;
        }
        v.true_world_from_cam.rotation = Eigen::Quaterniond(rotation).normalized();
        v.true_world_from_cam.translation = centre;
        v.measured_world_from_cam = MeasuredPose(rotation, centre, o_.noise, &rng);
        views.push_back(v);
      }
    }
    return views;
  }

  // Views given from outside: rendered at their pose, measured with the
  // same pose noise as planned views (from the view's planning stream).
  std::vector<PlannedView> GivenPlannedViews(const GivenViews& given) const {
    std::map<int64_t, int> bunch_by_instance;
    for (const Bunch& b : scene_.bunches) bunch_by_instance[b.instance_id] = b.id;
    std::vector<Issue> issues;
    std::map<int64_t, size_t> seen;
    std::vector<PlannedView> views;
    for (size_t i = 0; i < given.views.size(); ++i) {
      const GivenView& g = given.views[i];
      const std::string at = given.views_pointer + "/" + std::to_string(i);
      const std::string item = "view " + std::to_string(g.view_id);
      const auto bunch = bunch_by_instance.find(g.bunch_instance_id);
      if (bunch == bunch_by_instance.end()) {
        issues.push_back(Issue{given.file, item, at + "/bunch_instance_id",
                               "no bunch with instance id " + std::to_string(g.bunch_instance_id) +
                                   " in the scene (its bunches are " + std::to_string(kBunchInstanceBase) + ".." +
                                   std::to_string(kBunchInstanceBase + static_cast<int>(scene_.bunches.size()) - 1) +
                                   ")"});
        continue;
      }
      if (g.view_id < 1 || !seen.emplace(g.view_id, i).second) {
        issues.push_back(Issue{given.file, item, at, "view ids must be positive and unique"});
        continue;
      }
      PlannedView v;
      v.view_id = g.view_id;
      v.target_bunch = bunch->second;
      v.true_world_from_cam.rotation = g.world_from_cam.rotation.normalized();
      v.true_world_from_cam.translation = g.world_from_cam.translation;
      Rng rng(o_.seed, kPlanStream + static_cast<uint64_t>(v.view_id));
      v.measured_world_from_cam = MeasuredPose(v.true_world_from_cam.rotation.toRotationMatrix(),
                                               v.true_world_from_cam.translation, o_.noise, &rng);
      views.push_back(v);
    }
    if (!issues.empty()) throw InputError(std::move(issues));
    return views;
  }

  ViewOutput ProcessView(const PlannedView& v, const RenderOutput& render, cv::Mat* depth_out) const {
    ViewOutput out;
    Rng rng(o_.seed, kNoiseStream + static_cast<uint64_t>(v.view_id));
    const Pose& pose = v.true_world_from_cam;
    const Eigen::Vector3d camera_centre = pose.translation;
    if (depth_out) *depth_out = NoisyDepth(render.depth_mm, &rng);

    // Annotations: bunches first, then leaves, in scene order.
    const Eigen::Matrix3d r = pose.rotation.toRotationMatrix();
    for (const Bunch& b : scene_.bunches) {
      const std::vector<int32_t> own = {b.instance_id, b.peduncle.instance_id};
      std::vector<KeypointSource> sources = {{b.peduncle.cut_point_world, own},
                                             {b.peduncle.top_world, own},
                                             {b.centre_world, own},
                                             {b.centre_world - b.radius_m * r.col(1), own},
                                             {b.centre_world + b.radius_m * r.col(1), own},
                                             {b.centre_world - b.radius_m * r.col(0), own},
                                             {b.centre_world + b.radius_m * r.col(0), own}};
      Annotate(kBunchCategoryId, b.instance_id, sources, pose, camera_centre, &rng, &out);
    }
    for (const Leaf& leaf : scene_.leaves) {
      const RenderObject* obj = leaf_objects_.at(leaf.id);
      const std::vector<int32_t> own = {leaf.instance_id};
      std::vector<KeypointSource> sources = {{leaf.centre_world, own}};
      for (const Eigen::Vector3d& p : leaf_outline_) sources.push_back({obj->world_from_object * p, own});
      Annotate(kLeafCategoryId, leaf.instance_id, sources, pose, camera_centre, &rng, &out);
    }

    out.ground_truth = ViewGroundTruth(v, &out);
    return out;
  }

 private:
  // tip, base, left, right of the unit leaf mesh: the outline vertices
  // farthest out along +y (top lobe tip), the petiole attachment (the
  // vertex nearest the centre along -y), and the side lobe tips at ±72°
  // from the top lobe, as a person would click them.
  std::vector<Eigen::Vector3d> LeafOutlinePoints() const {
    const RenderObject* any = leaf_objects_.empty() ? nullptr : leaf_objects_.begin()->second;
    if (!any) return {};
    const TriangleMesh& mesh = *any->mesh;
    auto best_along = [&](double angle_rad) {
      const Eigen::Vector2f dir(static_cast<float>(std::cos(angle_rad)), static_cast<float>(std::sin(angle_rad)));
      Eigen::Vector3f best = Eigen::Vector3f::Zero();
      float best_score = -1e30f;
      for (const Eigen::Vector3f& p : mesh.vertices) {
        const Eigen::Vector2f q = p.head<2>();
        const float along = q.dot(dir);
        const float across = std::abs(q.x() * dir.y() - q.y() * dir.x());
        const float score = along - 4.0f * across;
        if (score > best_score) {
          best_score = score;
          best = p;
        }
      }
      return Eigen::Vector3d(best.cast<double>());
    };
    Eigen::Vector3d base = Eigen::Vector3d::Zero();
    double best_base = 1e30;
    for (const Eigen::Vector3f& p : mesh.vertices) {
      // The petiolar sinus: the outline point nearest the centre on the -y side.
      if (p.y() >= -1e-6f || std::abs(p.x()) > 0.05f) continue;
      if (p.head<2>().norm() < 1e-4f) continue;
      if (-p.y() < best_base) {
        best_base = -p.y();
        base = p.cast<double>();
      }
    }
    return {best_along(M_PI / 2), base, best_along(M_PI / 2 + 2 * M_PI / 5), best_along(M_PI / 2 - 2 * M_PI / 5)};
  }

  cv::Mat NoisyDepth(const cv::Mat& depth_mm, Rng* rng) const {
    cv::Mat out = depth_mm.clone();
    const double s1 = o_.noise.depth_sigma_mm_at_1m;
    for (int y = 0; y < out.rows; ++y) {
      uint16_t* row = out.ptr<uint16_t>(y);
      for (int x = 0; x < out.cols; ++x) {
        if (row[x] == 0) continue;
        if (o_.noise.depth_hole_rate > 0 && rng->Bernoulli(o_.noise.depth_hole_rate)) {
          row[x] = 0;
          continue;
        }
        if (s1 > 0) {
          const double z_m = row[x] * 1e-3;
          const double noisy = row[x] + rng->Normal(0.0, s1 * z_m * z_m);
          row[x] = static_cast<uint16_t>(std::clamp(std::lround(noisy), 1l, 65535l));
        }
      }
    }
    return out;
  }

  void Annotate(int64_t category, int32_t instance, const std::vector<KeypointSource>& sources, const Pose& pose,
                const Eigen::Vector3d& camera_centre, Rng* rng, ViewOutput* out) const {
    // Cheap cull before any ray: the instance's first point must be in front
    // and inside the image (bunch: cut point; leaf: centre).
    const auto first = ProjectWorldPoint(camera_, pose, sources[0].point_world);
    const auto centre = ProjectWorldPoint(camera_, pose, sources[category == kBunchCategoryId ? 2 : 0].point_world);
    if ((!first || !IsInsideImage(camera_, *first)) && (!centre || !IsInsideImage(camera_, *centre))) return;
    // Draw the miss decision before anything else so the stream layout is fixed.
    const bool missed = rng->Bernoulli(o_.noise.missed_detection_rate);
    KeypointAnnotation an;
    an.view_id = 0;
    an.category_id = category;
    if (o_.identity) an.instance_id = instance;
    int labelled = 0;
    for (const KeypointSource& src : sources) {
      const double nx = rng->Normal(0, o_.noise.keypoint_sigma_px);
      const double ny = rng->Normal(0, o_.noise.keypoint_sigma_px);
      const bool outlier = rng->Bernoulli(o_.noise.outlier_rate);
      const double angle = rng->Uniform(0, 2 * M_PI);
      const double dist = rng->Uniform(o_.noise.outlier_min_px, o_.noise.outlier_max_px);
      const auto px = ProjectWorldPoint(camera_, pose, src.point_world);
      if (!px || !IsInsideImage(camera_, *px)) {
        an.keypoints.push_back(Keypoint{0, 0, 0});
        continue;
      }
      const Eigen::Vector3d points[1] = {src.point_world};
      const VisibilityResult vis = ComputeVisibility(renderer_, camera_centre, points, src.own_instances);
      Eigen::Vector2d measured = *px + Eigen::Vector2d(nx, ny);
      if (outlier) {
        measured += dist * Eigen::Vector2d(std::cos(angle), std::sin(angle));
        ++out->outliers;
      }
      measured.x() = std::clamp(measured.x(), 0.0, camera_.width - 1.0);
      measured.y() = std::clamp(measured.y(), 0.0, camera_.height - 1.0);
      an.keypoints.push_back(Keypoint{measured.x(), measured.y(), vis.num_visible == 1 ? 2 : 1});
      ++labelled;
    }
    if (labelled == 0) return;
    if (missed) {
      ++out->missed;
      return;
    }
    out->annotations.push_back(std::move(an));
  }

  double TargetVisibility(const Bunch& b, const Eigen::Vector3d& camera_centre) const {
    const TargetDisk t = BunchTarget(b, o_.target);
    DiskTarget disk;
    disk.centre_world = t.centre_world;
    disk.normal_world = camera_centre - disk.centre_world;
    disk.radius_m = t.radius_m;
    const int32_t own[2] = {b.instance_id, b.peduncle.instance_id};
    return ComputeDiskVisibility(renderer_, camera_centre, disk, DiskSampling{}, own).visible_fraction;
  }

  Json ViewGroundTruth(const PlannedView& v, ViewOutput* out) const {
    const Eigen::Vector3d c = v.true_world_from_cam.translation;
    Json bunches = Json::array();
    for (const Bunch& b : scene_.bunches) {
      const TargetDisk t = BunchTarget(b, o_.target);
      const Eigen::Vector3d target = t.centre_world;
      const auto px = ProjectWorldPoint(camera_, v.true_world_from_cam, target);
      if (!px || !IsInsideImage(camera_, *px)) continue;
      const double r_t = t.radius_m;
      Json leaves = Json::array();
      ApproachSign sign = ApproachSign::kNone;
      double d_star_min = std::numeric_limits<double>::infinity();
      const double d = (target - c).norm();
      const Eigen::Vector3d u = (target - c) / d;
      double closest = o_.closest_reach_m;
      for (const Leaf& leaf : scene_.leaves) {
        const LeafGeometry g = ComputeLeafGeometry(c, target, leaf.centre_world);
        const SignResult s = EvaluateLeaf(g, r_t, leaf.radius_m);
        sign = CombineSigns(sign, s.sign);
        // The camera cannot pass through a leaf: a leaf whose disk the line
        // of sight crosses (ΔL < r_L) stops the approach just in front of it.
        if (s.regime == LeafRegime::kNearAxis) closest = std::max(closest, g.L_m + kLeafClearance_m);
        if (s.sign == ApproachSign::kHelps) d_star_min = std::min(d_star_min, s.d_star_m);
        // Record the leaves that matter: candidates near enough the axis to
        // be near-axis, lateral, or within one (r_T + r_L) of the lateral band.
        if (s.regime == LeafRegime::kNotCandidate || s.regime == LeafRegime::kInvalid) continue;
        if (s.regime == LeafRegime::kDistant && g.delta_L_m >= 2.0 * (r_t + leaf.radius_m)) continue;
        Json lj{{"leaf_id", leaf.id},       {"L_m", g.L_m},
                {"delta_L_m", g.delta_L_m}, {"regime", LeafRegimeName(s.regime)},
                {"sign", ToInt(s.sign)},    {"occluded", s.occluded}};
        lj["d_star_m"] = s.has_d_star ? Json(s.d_star_m) : Json(nullptr);
        leaves.push_back(lj);
      }
      const double vis_now = TargetVisibility(b, c);
      Json ray{{"visible_fraction", vis_now}, {"closest_reach_m", closest}};
      bool clears = vis_now >= 1.0;
      if (d > closest) {
        const double vis_closest = TargetVisibility(b, target - closest * u);
        ray["visible_fraction_at_closest_reach"] = vis_closest;
        clears = clears || vis_closest >= 1.0;
      } else {
        ray["visible_fraction_at_closest_reach"] = nullptr;
      }
      if (sign == ApproachSign::kHelps && 0.99 * d_star_min > closest && 0.99 * d_star_min < d) {
        const double vis_star = TargetVisibility(b, target - 0.99 * d_star_min * u);
        ray["visible_fraction_at_d_star_minus_1pct"] = vis_star;
        clears = clears || vis_star >= 1.0;
      } else {
        ray["visible_fraction_at_d_star_minus_1pct"] = nullptr;
      }
      ray["approach_clears"] = clears;
      const Json approach = PhysicalSign(b, c, t, sign, out);
      // The criterion's claims, in ray-cast terms: 0 — clear now; +1 —
      // hidden now, clear after approaching; −1 — hidden and stays hidden.
      bool agrees = true;
      if (sign == ApproachSign::kNone) agrees = vis_now >= 1.0;
      if (sign == ApproachSign::kHelps) agrees = vis_now < 1.0 && clears;
      if (sign == ApproachSign::kHurts) agrees = vis_now < 1.0 && !clears;
      ++out->pairs;
      out->helps += sign == ApproachSign::kHelps;
      out->hurts += sign == ApproachSign::kHurts;
      out->none += sign == ApproachSign::kNone;
      out->disagreements += !agrees;
      Json bj{{"bunch_id", b.id},
              {"d_m", d},
              {"sign", ToInt(sign)},
              {"leaves", leaves},
              {"raycast", ray},
              {"criterion_agrees_with_raycast", agrees},
              {"s_phys", approach["s_phys"]},
              {"lobed_polygon_sign", approach["lobed_polygon_sign"]},
              {"depth_outline_sign", approach["depth_outline_sign"]},
              {"approach", approach["approach"]},
              {"d_star_min_m", std::isfinite(d_star_min) ? Json(d_star_min) : Json(nullptr)}};
      bunches.push_back(bj);
    }
    return Json{{"view_id", v.view_id},
                {"target_bunch_id", v.target_bunch},
                {"true_world_from_cam", PoseToJson(v.true_world_from_cam)},
                {"bunches", bunches}};
  }

  // The physical sign of one view × bunch (the rule of sim/approach_sign.h):
  // the visible fraction cast along C(d') = B − d'u from d down to d_adm, the
  // largest of the arm's closest reach, the plane of a leaf whose disk the
  // line crosses plus kLeafClearance_m (the camera cannot pass through a
  // leaf), and the first other object on the line plus the same clearance.
  // Also the polygon models' signs on the true leaves (the lobed polygon
  // from the true keypoints, the depth outline from the mesh's own outline,
  // both stopped in front of a leaf as s_phys is), and the three models'
  // confusion counts against s_phys.
  Json PhysicalSign(const Bunch& b, const Eigen::Vector3d& c, const TargetDisk& t, ApproachSign criterion_sign,
                    ViewOutput* out) const {
    const double d = (t.centre_world - c).norm();
    const Eigen::Vector3d u = (t.centre_world - c) / d;
    double d_adm = o_.closest_reach_m;
    std::string stopped_by = "reach";
    for (const Leaf& leaf : scene_.leaves) {
      const double stop =
          LeafStopDistance(c, t.centre_world, leaf.centre_world, leaf.normal_world, leaf.radius_m, kLeafClearance_m);
      if (stop > d_adm) {
        d_adm = stop;
        stopped_by = "leaf";
      }
    }
    const double leaf_stop = d_adm;
    const int32_t own[2] = {b.instance_id, b.peduncle.instance_id};
    if (d > d_adm) {
      const RendererOccluder occluder(renderer_);
      const auto hit = FirstObstacleDistance(occluder, c, u, d - d_adm, own);
      if (hit && d - *hit + kLeafClearance_m > d_adm) {
        d_adm = d - *hit + kLeafClearance_m;
        stopped_by = "obstacle";
      }
    }
    ApproachCurveOptions curve_options;
    curve_options.visible_fraction_min = o_.visible_fraction_min;
    curve_options.min_distances = o_.approach_distances;
    const ApproachCurve curve =
        CastApproachCurve(RendererOccluder(renderer_), c, t.centre_world, t.radius_m, own, d_adm, curve_options);

    PolygonModelOptions polygon_options;
    polygon_options.visible_fraction_min = o_.visible_fraction_min;
    polygon_options.closest_reach_m = leaf_stop;
    polygon_options.compute_d_star = false;
    // Each model judges the leaves together, as it does in the belief.
    auto model_sign = [&](const auto& leaf_polygons) {
      std::vector<std::span<const Eigen::Vector3d>> polygons;
      std::vector<PolygonSignResult> per_leaf;
      for (const auto& [leaf_id, polygon] : leaf_polygons) {
        polygons.emplace_back(polygon);
        per_leaf.push_back(EvaluatePolygonLeaf(c, t.centre_world, t.radius_m, polygon, polygon_options));
      }
      return CombinePolygonLeaves(c, t.centre_world, t.radius_m, polygons, per_leaf, polygon_options);
    };
    const ApproachSign polygon_sign = model_sign(leaf_polygons_);
    const ApproachSign outline_sign = model_sign(leaf_outlines_);
    ++out->criterion_vs_s_phys[SignIndex(ToInt(criterion_sign))][SignIndex(curve.sign)];
    ++out->polygon_vs_s_phys[SignIndex(ToInt(polygon_sign))][SignIndex(curve.sign)];
    ++out->outline_vs_s_phys[SignIndex(ToInt(outline_sign))][SignIndex(curve.sign)];
    Json approach{{"v_min", o_.visible_fraction_min},
                  {"closest_admissible_m", curve.closest_admissible_m},
                  {"stopped_by", stopped_by},
                  {"distance_m", curve.distance_m},
                  {"visible_fraction", curve.visible_fraction}};
    return Json{{"s_phys", curve.sign},
                {"lobed_polygon_sign", ToInt(polygon_sign)},
                {"depth_outline_sign", ToInt(outline_sign)},
                {"approach", approach}};
  }

  const VineyardScene& scene_;
  const Renderer& renderer_;
  const Camera& camera_;
  const CaptureOptions& o_;
  std::map<int, const RenderObject*> leaf_objects_;
  std::vector<Eigen::Vector3d> leaf_outline_;
  std::map<int, LeafKeypoints> leaf_keypoints_;
  std::map<int, std::array<Eigen::Vector3d, kLeafPolygonVertices>> leaf_polygons_;
  std::map<int, std::vector<Eigen::Vector3d>> leaf_outlines_;
};

Json SceneGroundTruth(const VineyardScene& scene) {
  Json bunches = Json::array();
  for (const Bunch& b : scene.bunches) {
    bunches.push_back(Json{{"id", b.id},
                           {"instance_id", b.instance_id},
                           {"peduncle_instance_id", b.peduncle.instance_id},
                           {"centre_m", Vec(b.centre_world)},
                           {"radius_m", b.radius_m},
                           {"cut_point_m", Vec(b.peduncle.cut_point_world)},
                           {"cut_zone_radius_m", b.peduncle.cut_zone_radius_m},
                           {"peduncle_top_m", Vec(b.peduncle.top_world)},
                           {"approach_dir", Vec(b.approach_dir_world)},
                           {"num_berries", static_cast<int>(b.berries.size())}});
  }
  Json leaves = Json::array();
  for (const Leaf& l : scene.leaves) {
    leaves.push_back(Json{{"id", l.id},
                          {"instance_id", l.instance_id},
                          {"centre_m", Vec(l.centre_world)},
                          {"normal", Vec(l.normal_world)},
                          {"radius_m", l.radius_m},
                          {"bunch_id", l.bunch_id ? Json(*l.bunch_id) : Json(nullptr)}});
  }
  return Json{{"bunches", bunches}, {"leaves", leaves}};
}

}  // namespace

const char* TargetKindName(TargetKind kind) { return kind == TargetKind::kCutZone ? "cut_zone" : "bunch"; }

TargetDisk BunchTarget(const Bunch& bunch, TargetKind kind) {
  if (kind == TargetKind::kCutZone) return {bunch.peduncle.cut_point_world, bunch.peduncle.cut_zone_radius_m};
  return {bunch.centre_world, bunch.radius_m};
}

bool SensorNoiseOptions::IsValid(std::string* error) const {
  auto nonneg = [&](double v, const char* name) {
    if (std::isfinite(v) && v >= 0) return true;
    *error = std::string(name) + " must be a finite, non-negative number";
    return false;
  };
  auto rate = [&](double v, const char* name) {
    if (std::isfinite(v) && v >= 0 && v <= 1) return true;
    *error = std::string(name) + " must be in [0, 1]";
    return false;
  };
  if (!nonneg(pose_sigma_translation_mm, "pose translation sigma") ||
      !nonneg(pose_sigma_rotation_deg, "pose rotation sigma") || !nonneg(keypoint_sigma_px, "keypoint sigma") ||
      !rate(missed_detection_rate, "missed detection rate") || !rate(outlier_rate, "outlier rate") ||
      !nonneg(outlier_min_px, "outlier min distance") || !nonneg(depth_sigma_mm_at_1m, "depth sigma") ||
      !rate(depth_hole_rate, "depth hole rate")) {
    return false;
  }
  if (outlier_max_px < outlier_min_px) {
    *error = "outlier max distance must be at least the min distance";
    return false;
  }
  return true;
}

Json SensorNoiseOptions::ToJson() const {
  return Json{{"pose_sigma_translation_mm", pose_sigma_translation_mm},
              {"pose_sigma_rotation_deg", pose_sigma_rotation_deg},
              {"keypoint_sigma_px", keypoint_sigma_px},
              {"missed_detection_rate", missed_detection_rate},
              {"outlier_rate", outlier_rate},
              {"outlier_min_px", outlier_min_px},
              {"outlier_max_px", outlier_max_px},
              {"depth_sigma_mm_at_1m", depth_sigma_mm_at_1m},
              {"depth_hole_rate", depth_hole_rate}};
}

SensorNoiseOptions SensorNoiseOptions::Exact() {
  SensorNoiseOptions n;
  n.pose_sigma_translation_mm = n.pose_sigma_rotation_deg = n.keypoint_sigma_px = 0;
  n.missed_detection_rate = n.outlier_rate = n.depth_sigma_mm_at_1m = n.depth_hole_rate = 0;
  return n;
}

bool CaptureOptions::IsValid(std::string* error) const {
  if (views_per_bunch < 1) *error = "views per bunch must be at least 1";
  else if (!(standoff_min_m > 0) || !(standoff_max_m >= standoff_min_m))
    *error = "standoff range must satisfy 0 < min <= max";
  else if (!(closest_reach_m > 0)) *error = "closest reach must be positive";
  else if (!(visible_fraction_min > 0 && visible_fraction_min <= 1)) *error = "v_min must be in (0, 1]";
  else if (approach_distances < 2) *error = "approach distances must be at least 2";
  else if (lateral_offset_max_m < 0 || height_offset_max_m < 0) *error = "offsets must be non-negative";
  else if (tilt_sd_deg < 0 || roll_sd_deg < 0) *error = "tilt and roll sd must be non-negative";
  else if (width < 16 || height < 16 || width > 8192 || height > 8192) *error = "image size must be 16..8192 pixels";
  else if (!(horizontal_fov_deg > 1 && horizontal_fov_deg < 170))
    *error = "horizontal field of view must be in (1, 170) degrees";
  else if (!UnprojectToNormalized(MakeCamera(*this), Eigen::Vector2d(-0.5, -0.5))) {
    *error = "the image corners of a " + CameraModelName(camera_model) + " camera with a " +
             std::to_string(horizontal_fov_deg) +
             " degree horizontal field of view are 90 degrees or more off the "
             "axis, where depth has no meaning: use a smaller field of view";
  } else if (num_threads < 1) *error = "threads must be at least 1";
  else return noise.IsValid(error);
  return false;
}

std::string CaptureSummary::ToText() const {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "%d bunches, %d leaves, %d views, %d annotations (%d missed, %d outlier keypoints); "
                "%d view x bunch pairs: %d helps, %d hurts, %d none; criterion vs ray casting: %d disagree; "
                "%.2f s (scene %.2f, render+annotate %.2f, write %.2f)",
                num_bunches, num_leaves, num_views, num_annotations, num_missed, num_outlier_keypoints,
                num_view_bunch_pairs, signs_helps, signs_hurts, signs_none, criterion_raycast_disagreements,
                total_time_s, seconds_scene, seconds_render, seconds_write);
  std::string text = buf;
  auto matrix = [&](const char* name, const std::array<std::array<int, 3>, 3>& m) {
    int agree = 0, total = 0;
    for (int r = 0; r < 3; ++r) {
      for (int k = 0; k < 3; ++k) total += m[r][k];
      agree += m[r][r];
    }
    char line[256];
    std::snprintf(line, sizeof line,
                  "\n%-15s vs s_phys (rows: model +1/-1/0, columns: s_phys +1/-1/0): "
                  "[%d %d %d] [%d %d %d] [%d %d %d]; agreement %d of %d",
                  name, m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2], agree, total);
    text += line;
  };
  matrix("criterion", criterion_vs_s_phys);
  matrix("lobed polygon", polygon_vs_s_phys);
  matrix("depth outline", outline_vs_s_phys);
  return text;
}

// FNV-1a over the scene's ground-truth geometry: the same scene gives the
// same digest, a different cultivar file, seed or generator another.
std::string SceneDigest(const VineyardScene& scene) {
  uint64_t h = 1469598103934665603ull;
  for (const char c : DumpJson(SceneGroundTruth(scene))) {
    h ^= static_cast<unsigned char>(c);
    h *= 1099511628211ull;
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

namespace {

Json SceneOptionsJson(const SceneOptions& s) {
  return Json{{"num_bunches", s.num_bunches},
              {"seed", s.seed},
              {"approach_yaw_sd_rad", s.approach_yaw_sd_rad},
              {"approach_pitch_sd_rad", s.approach_pitch_sd_rad},
              {"canopy", s.canopy},
              {"ground", s.ground}};
}

Json CaptureOptionsJson(const CaptureOptions& o) {
  return Json{{"target", TargetKindName(o.target)},
              {"views_per_bunch", o.views_per_bunch},
              {"standoff_min_m", o.standoff_min_m},
              {"standoff_max_m", o.standoff_max_m},
              {"closest_reach_m", o.closest_reach_m},
              {"lateral_offset_max_m", o.lateral_offset_max_m},
              {"height_offset_max_m", o.height_offset_max_m},
              {"tilt_sd_deg", o.tilt_sd_deg},
              {"roll_sd_deg", o.roll_sd_deg},
              {"width", o.width},
              {"height", o.height},
              {"horizontal_fov_deg", o.horizontal_fov_deg},
              {"camera_model", CameraModelName(o.camera_model)},
              {"identity", o.identity},
              {"write_depth", o.write_depth},
              {"write_masks", o.write_masks}};
}

CaptureSummary Simulate(const Cultivar& cultivar, const SceneOptions& scene_options, const CaptureOptions& options,
                        const GivenViews* given, const fs::path& out_dir, bool overwrite) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("sim: " + error);
  const auto t0 = std::chrono::steady_clock::now();
  CaptureSummary summary;
  AtomicDirectory out(out_dir, overwrite);

  const VineyardScene scene = GenerateVineyardRow(cultivar, scene_options);
  const std::string scene_digest = SceneDigest(scene);
  if (given && given->scene_digest != scene_digest) {
    throw InputError(Issue{given->file, "", "/session_provenance/scene_digest",
                           "is " + given->scene_digest + ", but cultivar '" + cultivar.name +
                               "' with the recorded options gives scene " + scene_digest +
                               ": the cultivar file or the simulator changed since the plan's session was made"});
  }
  const Camera camera = MakeCamera(options);
  RendererOptions renderer_options;
  renderer_options.num_build_threads = options.num_threads;
  const Renderer renderer(scene.render, renderer_options);
  summary.seconds_scene = Seconds(t0);
  summary.num_bunches = static_cast<int>(scene.bunches.size());
  summary.num_leaves = static_cast<int>(scene.leaves.size());

  CaptureWriter writer(scene, renderer, camera, options);
  const std::vector<PlannedView> planned = given ? writer.GivenPlannedViews(*given) : writer.PlanViews();
  summary.num_views = static_cast<int>(planned.size());

  // Render, annotate and write each view in parallel; results land in
  // per-view slots, so the assembled files do not depend on scheduling.
  const auto t1 = std::chrono::steady_clock::now();
  std::vector<ViewOutput> outputs(planned.size());
  Progress progress("sim: rendering views", planned.size());
  RenderOptions render_options;
  render_options.num_threads = 1;
  ParallelFor(static_cast<int>(planned.size()), options.num_threads, [&](int i) {
    const PlannedView& v = planned[i];
    const RenderOutput render = renderer.Render(camera, v.true_world_from_cam, render_options);
    cv::Mat depth;
    outputs[i] = writer.ProcessView(v, render, options.write_depth ? &depth : nullptr);
    char name[64];
    std::snprintf(name, sizeof name, "%06lld.png", static_cast<long long>(v.view_id));
    WriteImageAtomic(out.staging() / "images" / name, render.bgr);
    if (options.write_depth) WriteImageAtomic(out.staging() / "depth" / name, depth);
    if (options.write_masks) {
      cv::Mat mask;
      render.instance_id.convertTo(mask, CV_16U);
      WriteImageAtomic(out.staging() / "masks" / name, mask);
    }
    if (options.show_progress) progress.Advance();
  });
  progress.Finish();
  summary.seconds_render = Seconds(t1);

  const auto t2 = std::chrono::steady_clock::now();
  Session session;
  session.session_id = given ? given->session_id : "sim-" + cultivar.name + "-" + std::to_string(options.seed);
  session.instruction =
      "harvest the target bunch: cut its peduncle at the cut point without touching leaves or berries";
  session.cameras.push_back(camera);
  Annotations annotations;
  annotations.categories.push_back(KeypointCategory{kBunchCategoryId, "bunch", BunchKeypointNames()});
  annotations.categories.push_back(KeypointCategory{kLeafCategoryId, "leaf", LeafKeypointNames()});
  Json gt_views = Json::array();
  int64_t next_annotation = 1;
  const double sr = DegToRad(options.noise.pose_sigma_rotation_deg);
  const double st = options.noise.pose_sigma_translation_mm * 1e-3;
  for (size_t i = 0; i < planned.size(); ++i) {
    const PlannedView& pv = planned[i];
    char name[64];
    std::snprintf(name, sizeof name, "%06lld.png", static_cast<long long>(pv.view_id));
    View view;
    view.id = pv.view_id;
    view.camera_id = camera.id;
    view.image = std::string("images/") + name;
    if (options.write_depth) view.depth = std::string("depth/") + name;
    if (options.write_masks) view.instance_mask = std::string("masks/") + name;
    view.world_from_cam = pv.measured_world_from_cam;
    Matrix6d cov = Matrix6d::Zero();
    for (int k = 0; k < 3; ++k) {
      cov(k, k) = sr * sr;
      cov(k + 3, k + 3) = st * st;
    }
    view.pose_covariance = cov;
    view.timestamp_s = 0.5 * static_cast<double>(i);
    const Bunch& target = scene.bunches[pv.target_bunch];
    view.robot_state =
        Json{{"base_standoff_m",
              (BunchTarget(target, options.target).centre_world - pv.true_world_from_cam.translation).norm()},
             {"target_bunch_id", target.id}};
    session.views.push_back(view);
    for (KeypointAnnotation& an : outputs[i].annotations) {
      an.id = next_annotation++;
      an.view_id = view.id;
      annotations.annotations.push_back(an);
    }
    summary.num_missed += outputs[i].missed;
    summary.num_outlier_keypoints += outputs[i].outliers;
    summary.num_view_bunch_pairs += outputs[i].pairs;
    summary.signs_helps += outputs[i].helps;
    summary.signs_hurts += outputs[i].hurts;
    summary.signs_none += outputs[i].none;
    summary.criterion_raycast_disagreements += outputs[i].disagreements;
    for (int r = 0; r < 3; ++r) {
      for (int k = 0; k < 3; ++k) {
        summary.criterion_vs_s_phys[r][k] += outputs[i].criterion_vs_s_phys[r][k];
        summary.polygon_vs_s_phys[r][k] += outputs[i].polygon_vs_s_phys[r][k];
        summary.outline_vs_s_phys[r][k] += outputs[i].outline_vs_s_phys[r][k];
      }
    }
    gt_views.push_back(std::move(outputs[i].ground_truth));
  }
  summary.num_annotations = static_cast<int>(annotations.annotations.size());
  session.annotations = std::move(annotations);
  session.provenance =
      Json{{"source", "sim"},
           {"tool", "seereach sim"},
           {"tool_version", SEEREACH_VERSION},
           {"seed", options.seed},
           {"cultivar", cultivar.name},
           {"noise", options.noise.ToJson()},
           {"notes", "poses and keypoints carry simulated sensor noise; ground_truth.json holds the truth"},
           {"scene", SceneOptionsJson(scene_options)},
           {"capture", CaptureOptionsJson(options)},
           {"scene_digest", scene_digest}};
  if (given) session.provenance["plan"] = given->plan_provenance;

  Json gt = SceneGroundTruth(scene);
  for (Json& leaf : gt["leaves"]) leaf["keypoints_m"] = writer.LeafKeypointsJson(leaf["id"].get<int>());
  gt["format"] = "seereach.ground_truth";
  gt["format_version"] = 1;
  gt["session_id"] = session.session_id;
  gt["cultivar"] = cultivar.name;
  gt["seed"] = options.seed;
  gt["target"] = {{"kind", TargetKindName(options.target)},
                  {"description", options.target == TargetKind::kCutZone
                                      ? "disk of the cut-zone radius at the peduncle cut point, facing the camera"
                                      : "disk of the bunch radius at the bunch centre, facing the camera"}};
  gt["closest_reach_m"] = options.closest_reach_m;
  gt["views"] = std::move(gt_views);
  gt["summary"] = {{"view_bunch_pairs", summary.num_view_bunch_pairs},
                   {"helps", summary.signs_helps},
                   {"hurts", summary.signs_hurts},
                   {"none", summary.signs_none},
                   {"criterion_raycast_disagreements", summary.criterion_raycast_disagreements},
                   {"sign_order", Json::array({1, -1, 0})},
                   {"criterion_vs_s_phys", ConfusionJson(summary.criterion_vs_s_phys)},
                   {"lobed_polygon_vs_s_phys", ConfusionJson(summary.polygon_vs_s_phys)},
                   {"depth_outline_vs_s_phys", ConfusionJson(summary.outline_vs_s_phys)}};
  const DiskSampling s_phys_sampling = ApproachCurveOptions{}.sampling;
  gt["s_phys_options"] = {{"v_min", options.visible_fraction_min},
                          {"min_distances", options.approach_distances},
                          {"max_step_m", ApproachCurveOptions{}.max_step_m},
                          {"obstacle_clearance_m", kLeafClearance_m},
                          {"interior_rays", s_phys_sampling.num_interior_points},
                          {"rim_rays", s_phys_sampling.num_rim_points},
                          {"rim_counts_as_area", s_phys_sampling.rim_counts_as_area}};
  RequireJsonSchema(gt, "ground_truth.schema.json", (out_dir / kGroundTruthFileName).string());
  WriteJsonFile(out.staging() / kGroundTruthFileName, gt);
  // session.json names the ground truth, so `seereach validate` checks it too.
  session.ground_truth = kGroundTruthFileName;
  SaveSession(session, out.staging());
  out.Commit();
  summary.seconds_write = Seconds(t2);
  summary.total_time_s = Seconds(t0);
  return summary;
}

// Typed reads of provenance keys; a missing or mistyped key names its field.
class ProvenanceReader {
 public:
  ProvenanceReader(const Json& j, std::string file, std::string pointer)
      : j_(j), file_(std::move(file)), pointer_(std::move(pointer)) {}

  const Json& At(const char* key, bool (Json::*is)() const, const char* what) const {
    if (!j_.is_object() || !j_.contains(key) || !(j_[key].*is)()) {
      throw InputError(Issue{file_, "", pointer_ + "/" + key,
                             std::string("missing or not ") + what +
                                 ": the session was not written by a `seereach sim` that records its options"});
    }
    return j_[key];
  }
  bool Has(const char* key) const { return j_.is_object() && j_.contains(key); }
  double Number(const char* key) const { return At(key, &Json::is_number, "a number").get<double>(); }
  int Int(const char* key) const { return At(key, &Json::is_number_integer, "an integer").get<int>(); }
  uint64_t Seed(const char* key) const {
    return At(key, &Json::is_number_unsigned, "a non-negative integer").get<uint64_t>();
  }
  bool Bool(const char* key) const { return At(key, &Json::is_boolean, "true or false").get<bool>(); }
  std::string String(const char* key) const { return At(key, &Json::is_string, "a string").get<std::string>(); }
  ProvenanceReader Object(const char* key) const {
    return ProvenanceReader(At(key, &Json::is_object, "an object"), file_, pointer_ + "/" + key);
  }
  void Fail(const char* key, const std::string& message) const {
    throw InputError(Issue{file_, "", pointer_ + "/" + key, message});
  }

 private:
  const Json& j_;
  std::string file_;
  std::string pointer_;
};

}  // namespace

CaptureSummary SimulateCapture(const Cultivar& cultivar, const SceneOptions& scene_options,
                               const CaptureOptions& options, const fs::path& out_dir, bool overwrite) {
  return Simulate(cultivar, scene_options, options, nullptr, out_dir, overwrite);
}

CaptureSummary SimulateGivenViews(const Cultivar& cultivar, const SceneOptions& scene_options,
                                  const CaptureOptions& options, const GivenViews& given, const fs::path& out_dir,
                                  bool overwrite) {
  return Simulate(cultivar, scene_options, options, &given, out_dir, overwrite);
}

SimProvenance OptionsFromProvenance(const Json& provenance, const std::string& file, const std::string& pointer) {
  const ProvenanceReader p(provenance, file, pointer);
  if (p.String("source") != "sim") p.Fail("source", "is not \"sim\": only simulated sessions can be regenerated");
  SimProvenance out;
  out.cultivar = p.String("cultivar");
  out.scene_digest = p.String("scene_digest");
  const ProvenanceReader s = p.Object("scene");
  out.scene.num_bunches = s.Int("num_bunches");
  out.scene.seed = s.Seed("seed");
  out.scene.approach_yaw_sd_rad = s.Number("approach_yaw_sd_rad");
  out.scene.approach_pitch_sd_rad = s.Number("approach_pitch_sd_rad");
  out.scene.canopy = s.Bool("canopy");
  out.scene.ground = s.Bool("ground");
  const ProvenanceReader c = p.Object("capture");
  CaptureOptions& o = out.capture;
  o.seed = p.Seed("seed");
  const std::string target = c.String("target");
  if (target != "cut_zone" && target != "bunch") c.Fail("target", "must be cut_zone or bunch");
  o.target = target == "bunch" ? TargetKind::kBunch : TargetKind::kCutZone;
  o.views_per_bunch = c.Int("views_per_bunch");
  o.standoff_min_m = c.Number("standoff_min_m");
  o.standoff_max_m = c.Number("standoff_max_m");
  o.closest_reach_m = c.Number("closest_reach_m");
  o.lateral_offset_max_m = c.Number("lateral_offset_max_m");
  o.height_offset_max_m = c.Number("height_offset_max_m");
  o.tilt_sd_deg = c.Number("tilt_sd_deg");
  o.roll_sd_deg = c.Number("roll_sd_deg");
  o.width = c.Int("width");
  o.height = c.Int("height");
  o.horizontal_fov_deg = c.Number("horizontal_fov_deg");
  // Sessions written before the fisheye models record "distortion" instead.
  const std::string model = !c.Has("camera_model") && c.Has("distortion")
                                ? (c.Bool("distortion") ? "OPENCV" : "PINHOLE")
                                : c.String("camera_model");
  const std::optional<CameraModelType> type = CameraModelFromName(model);
  if (!type) c.Fail("camera_model", "'" + model + "' is not PINHOLE, OPENCV, OPENCV_FISHEYE or FOV");
  o.camera_model = *type;
  o.identity = c.Bool("identity");
  o.write_depth = c.Bool("write_depth");
  o.write_masks = c.Bool("write_masks");
  const ProvenanceReader n = p.Object("noise");
  SensorNoiseOptions& noise = o.noise;
  noise.pose_sigma_translation_mm = n.Number("pose_sigma_translation_mm");
  noise.pose_sigma_rotation_deg = n.Number("pose_sigma_rotation_deg");
  noise.keypoint_sigma_px = n.Number("keypoint_sigma_px");
  noise.missed_detection_rate = n.Number("missed_detection_rate");
  noise.outlier_rate = n.Number("outlier_rate");
  noise.outlier_min_px = n.Number("outlier_min_px");
  noise.outlier_max_px = n.Number("outlier_max_px");
  noise.depth_sigma_mm_at_1m = n.Number("depth_sigma_mm_at_1m");
  noise.depth_hole_rate = n.Number("depth_hole_rate");
  std::string error;
  if (!o.IsValid(&error)) p.Fail("capture", "records invalid capture options: " + error);
  if (!out.scene.IsValid(&error)) p.Fail("scene", "records invalid scene options: " + error);
  return out;
}

}  // namespace seereach::sim
