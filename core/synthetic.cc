#include "core/synthetic.h"

#include <cmath>

#include <opencv2/imgproc.hpp>

#include "core/atomic_file.h"
#include "core/camera_model.h"
#include "core/image_io.h"
#include "core/rng.h"

namespace fs = std::filesystem;

namespace seereach {

bool SyntheticSessionOptions::IsValid(std::string* error) const {
  if (num_views < 1) *error = "num_views must be at least 1";
  else if (num_bunches < 1) *error = "num_bunches must be at least 1";
  else if (leaves_per_bunch < 0) *error = "leaves_per_bunch must be non-negative";
  else if (width < 16 || height < 16) *error = "image must be at least 16x16";
  else if (!(standoff_min_m > 0 && standoff_max_m >= standoff_min_m)) *error = "bad standoff range";
  else if (sigma_rotation_rad < 0 || sigma_translation_m < 0) *error = "sigmas must be non-negative";
  else return true;
  return false;
}

namespace {

// Camera at `centre` looking at `target`, world z up, image y down.
Pose LookAt(const Eigen::Vector3d& centre, const Eigen::Vector3d& target) {
  const Eigen::Vector3d z = (target - centre).normalized();
  Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ());
  if (x.norm() < 1e-9) x = Eigen::Vector3d::UnitX();
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d r;
  r.col(0) = x;
  r.col(1) = y;
  r.col(2) = z;
  Pose pose;
  pose.rotation = Eigen::Quaterniond(r).normalized();
  pose.translation = centre;
  return pose;
}

Keypoint MakeKeypoint(const Camera& camera, const Pose& world_from_cam, const Eigen::Vector3d& p) {
  const auto px = ProjectWorldPoint(camera, world_from_cam, p);
  if (!px || !IsInsideImage(camera, *px)) return Keypoint{0, 0, 0};
  return Keypoint{px->x(), px->y(), 2};
}

}  // namespace

SyntheticSession MakeSyntheticSession(const SyntheticSessionOptions& o) {
  std::string error;
  if (!o.IsValid(&error)) throw UsageError("synthetic session: " + error);
  Rng rng(o.seed, 0);
  SyntheticSession out;
  Session& s = out.session;
  s.session_id = "synthetic-" + std::to_string(o.seed);
  s.instruction = "harvest the ripe bunches; cut at the peduncle";
  s.provenance = Json{{"source", "synthetic"},
                      {"tool", "seereach synthetic session generator"},
                      {"tool_version", SEEREACH_VERSION},
                      {"seed", o.seed}};

  Camera cam;
  cam.id = 1;
  cam.width = o.width;
  cam.height = o.height;
  cam.model = o.camera_model;
  // The fisheye models get a wide-angle focal length (about 130 degrees
  // across the width, corners 80 degrees off the axis), the others a normal
  // one (about 58 degrees).
  const bool wide = o.camera_model == CameraModelType::kOpenCVFisheye || o.camera_model == CameraModelType::kFov;
  cam.fx = cam.fy = (wide ? 0.45 : 0.9) * o.width;
  cam.cx = 0.5 * o.width - 0.5 + 1.5;
  cam.cy = 0.5 * o.height - 0.5 - 1.0;
  if (o.camera_model == CameraModelType::kOpenCV) cam.distortion = {-0.08, 0.02, 0.0005, -0.0003, 0.0};
  if (o.camera_model == CameraModelType::kOpenCVFisheye) cam.distortion = {0.03, -0.012, 0.003, -0.0004, 0.0};
  if (o.camera_model == CameraModelType::kFov) cam.distortion = {0.85, 0.0, 0.0, 0.0, 0.0};
  s.cameras.push_back(cam);

  // Bunches along the row (x axis) at y = 0, hanging at z ~ 1 m.
  for (int b = 0; b < o.num_bunches; ++b) {
    SyntheticBunch bunch;
    bunch.instance_id = b + 1;
    bunch.radius_m = rng.Uniform(0.04, 0.07);
    // One draw per statement, in the order GCC gives the expression they
    // replace (core/rng.h).
    const double dz = rng.Uniform(-0.05, 0.05);
    const double y = rng.Uniform(-0.02, 0.02);
    const double dx = rng.Uniform(-0.03, 0.03);
    bunch.centre = Eigen::Vector3d(0.25 * (b - 0.5 * (o.num_bunches - 1)) + dx, y, 1.0 + dz);
    bunch.peduncle_top = bunch.centre + Eigen::Vector3d(0, 0, bunch.radius_m + 0.05);
    bunch.cut_point = bunch.centre + Eigen::Vector3d(0, 0, bunch.radius_m + 0.025);
    out.bunches.push_back(bunch);
    for (int l = 0; l < o.leaves_per_bunch; ++l) {
      SyntheticLeaf leaf;
      leaf.instance_id = 1000 + b * 100 + l;
      leaf.radius_m = rng.Uniform(0.05, 0.08);
      // One draw per statement, in the order GCC gives the expression they
      // replace (core/rng.h).
      const double offset_z = rng.Uniform(-0.08, 0.1);
      const double offset_y = rng.Uniform(0.08, 0.2);
      const double offset_x = rng.Uniform(-0.12, 0.12);
      leaf.centre = bunch.centre + Eigen::Vector3d(offset_x, offset_y, offset_z);
      const double normal_z = rng.Uniform(-0.2, 0.2);
      const double normal_x = rng.Uniform(-0.2, 0.2);
      leaf.normal = Eigen::Vector3d(normal_x, 1.0, normal_z).normalized();
      const Eigen::Vector3d e1 = leaf.normal.cross(Eigen::Vector3d::UnitX()).normalized();
      const Eigen::Vector3d e2 = leaf.normal.cross(e1).normalized();
      leaf.rim = {leaf.centre + leaf.radius_m * e1, leaf.centre - leaf.radius_m * e1, leaf.centre + leaf.radius_m * e2,
                  leaf.centre - leaf.radius_m * e2};
      out.leaves.push_back(leaf);
    }
  }

  // Views from the robot side (y > 0), spread along the row and in height.
  const Eigen::Vector3d row_centre(0, 0, 1.0);
  for (int v = 0; v < o.num_views; ++v) {
    View view;
    view.id = v + 1;
    view.camera_id = cam.id;
    char name[64];
    std::snprintf(name, sizeof name, "images/%06d.png", v + 1);
    view.image = name;
    if (o.with_depth) {
      std::snprintf(name, sizeof name, "depth/%06d.png", v + 1);
      view.depth = std::string(name);
    }
    const double standoff = rng.Uniform(o.standoff_min_m, o.standoff_max_m);
    const double along = 0.3 * (o.num_views > 1 ? (2.0 * v / (o.num_views - 1) - 1.0) : 0.0);
    // One draw per statement, in the order GCC gives the expression they
    // replace (core/rng.h).
    const double dz = rng.Uniform(-0.15, 0.15);
    const double dx = rng.Uniform(-0.05, 0.05);
    const Eigen::Vector3d centre(along + dx, standoff, 1.0 + dz);
    const double look_z = rng.Uniform(-0.05, 0.05);
    const double look_x = rng.Uniform(-0.05, 0.05);
    const Eigen::Vector3d look = row_centre + Eigen::Vector3d(look_x, 0, look_z);
    view.world_from_cam = LookAt(centre, look);
    if (o.with_pose_covariance) {
      Matrix6d cov = Matrix6d::Zero();
      for (int i = 0; i < 3; ++i) {
        cov(i, i) = o.sigma_rotation_rad * o.sigma_rotation_rad;
        cov(i + 3, i + 3) = o.sigma_translation_m * o.sigma_translation_m;
      }
      view.pose_covariance = cov;
    }
    view.timestamp_s = 0.5 * v;
    view.robot_state = Json{{"base_standoff_m", standoff}, {"arm_extension_m", 0.3}};
    s.views.push_back(view);
  }

  if (o.with_annotations) {
    Annotations a;
    a.categories.push_back(KeypointCategory{1, "bunch", BunchKeypointNames()});
    a.categories.push_back(KeypointCategory{2, "leaf", LeafKeypointNames()});
    int64_t next_id = 1;
    for (const View& view : s.views) {
      const Pose cam_from_world = view.world_from_cam.Inverse();
      for (const SyntheticBunch& b : out.bunches) {
        KeypointAnnotation an;
        an.id = next_id++;
        an.view_id = view.id;
        an.category_id = 1;
        if (o.with_identity) an.instance_id = b.instance_id;
        an.keypoints.push_back(MakeKeypoint(cam, view.world_from_cam, b.cut_point));
        an.keypoints.push_back(MakeKeypoint(cam, view.world_from_cam, b.peduncle_top));
        const Keypoint c = MakeKeypoint(cam, view.world_from_cam, b.centre);
        an.keypoints.push_back(c);
        // The silhouette's half-size to first order: radius / depth through
        // the lens's local magnification at the centre.
        const Eigen::Vector3d centre_cam = cam_from_world * b.centre;
        const Eigen::Matrix2d magnification = NormalizedToPixelJacobian(cam, centre_cam.head<2>() / centre_cam.z());
        const double rx_px = magnification(0, 0) * b.radius_m / centre_cam.z();
        const double ry_px = magnification(1, 1) * b.radius_m / centre_cam.z();
        for (const Eigen::Vector2d& off : {Eigen::Vector2d(0, -ry_px), Eigen::Vector2d(0, ry_px),
                                           Eigen::Vector2d(-rx_px, 0), Eigen::Vector2d(rx_px, 0)}) {
          Keypoint k{c.x + off.x(), c.y + off.y(), c.visibility};
          if (k.visibility == 0 || !IsInsideImage(cam, Eigen::Vector2d(k.x, k.y))) k = Keypoint{0, 0, 0};
          an.keypoints.push_back(k);
        }
        if (c.visibility == 0) continue;
        a.annotations.push_back(an);
      }
      for (const SyntheticLeaf& l : out.leaves) {
        KeypointAnnotation an;
        an.id = next_id++;
        an.view_id = view.id;
        an.category_id = 2;
        if (o.with_identity) an.instance_id = l.instance_id;
        an.keypoints.push_back(MakeKeypoint(cam, view.world_from_cam, l.centre));
        for (const auto& p : l.rim) an.keypoints.push_back(MakeKeypoint(cam, view.world_from_cam, p));
        if (an.keypoints[0].visibility == 0) continue;
        a.annotations.push_back(an);
      }
    }
    s.annotations = a;
  }
  return out;
}

void WriteSyntheticSession(const SyntheticSession& synthetic, const fs::path& dir) {
  const Session& s = synthetic.session;
  AtomicDirectory out(dir, /*replace=*/false);
  for (const View& view : s.views) {
    const Camera& cam = *s.FindCamera(view.camera_id);
    const Pose cam_from_world = view.world_from_cam.Inverse();
    cv::Mat image(cam.height, cam.width, CV_8UC3, cv::Scalar(70, 120, 90));
    cv::Mat depth;
    if (view.depth) {
      // Background: the plane y = -0.3 (behind the row), exact z-depth per pixel.
      depth = cv::Mat(cam.height, cam.width, CV_16UC1, cv::Scalar(0));
      for (int r = 0; r < cam.height; ++r) {
        for (int c = 0; c < cam.width; ++c) {
          const auto ray = PixelRayCam(cam, Eigen::Vector2d(c, r));
          if (!ray) continue;
          const Eigen::Vector3d dir_world = view.world_from_cam.rotation * *ray;
          if (dir_world.y() >= -1e-9) continue;
          const double t = (-0.3 - view.world_from_cam.translation.y()) / dir_world.y();
          const double z_mm = 1000.0 * t * ray->z();
          if (z_mm > 0 && z_mm < 65535) depth.at<uint16_t>(r, c) = static_cast<uint16_t>(std::lround(z_mm));
        }
      }
    }
    auto draw = [&](const Eigen::Vector3d& p, double radius_m, const cv::Scalar& colour) {
      const Eigen::Vector3d pc = cam_from_world * p;
      const auto px = ProjectCamPoint(cam, pc);
      if (!px) return;
      const double magnification = NormalizedToPixelJacobian(cam, pc.head<2>() / pc.z())(0, 0);
      const int r_px = std::max(1, static_cast<int>(std::lround(magnification * radius_m / pc.z())));
      const cv::Point centre(static_cast<int>(std::lround(px->x())), static_cast<int>(std::lround(px->y())));
      cv::circle(image, centre, r_px, colour, cv::FILLED);
      if (!depth.empty()) {
        cv::circle(depth, centre, r_px, cv::Scalar(std::lround(1000.0 * pc.z())), cv::FILLED);
      }
    };
    for (const auto& b : synthetic.bunches) {
      draw(b.centre, b.radius_m, cv::Scalar(110, 40, 90));
      draw(b.cut_point, 0.006, cv::Scalar(40, 160, 200));
    }
    for (const auto& l : synthetic.leaves) draw(l.centre, l.radius_m, cv::Scalar(40, 170, 60));
    WriteImageAtomic(out.staging() / view.image, image);
    if (!depth.empty()) WriteImageAtomic(out.staging() / *view.depth, depth);
  }
  SaveSession(s, out.staging());
  out.Commit();
}

}  // namespace seereach
