#include "reconstruction/depth_fusion.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <sstream>
#include <utility>

#include <fmt/format.h>
#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

// PCL and OctoMap stay in this file: their headers are heavy.
// OctoMap's header templates print debug lines on stderr unless told not to.
#define OCTOMAP_NODEBUGOUT
#include <octomap/OcTree.h>
#include <pcl/ModelCoefficients.h>
#include <pcl/PointIndices.h>
#include <pcl/console/print.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/segmentation/sac_segmentation.h>

#include "core/atomic_file.h"
#include "core/camera_model.h"
#include "core/error.h"
#include "core/flat_index.h"
#include "core/math.h"
#include "core/parallel.h"
#include "reconstruction/leaf_disk.h"
#include "reconstruction/point_filters.h"
#include "reconstruction/sphere_fit.h"

namespace seereach {
namespace {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;
using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

// ---- Inputs gathered per view ----

struct ViewInfo {
  Eigen::Vector3d centre_world = Eigen::Vector3d::Zero();
  std::optional<Matrix6d> pose_covariance;
};

struct ViewData {
  std::optional<std::string> reject;
  bool has_mask = false;
  int64_t num_back_projected = 0;
  // Per instance, voxel-downsampled world points.
  std::map<int64_t, std::vector<Eigen::Vector3d>> instances;
  // Instances whose eroded mask touches the image border in this view.
  std::vector<int64_t> touches_border;
  // World points for the occupancy map: every object pixel, and the
  // strided background.
  std::vector<Eigen::Vector3f> scan_objects, scan_background;
  // Distance from the camera centre to the farthest bunch point (0: no
  // bunch in view) and to the farthest object point.
  double farthest_bunch_m = 0, farthest_object_m = 0;
};

// Unit-z rays (x, y, 1) of every pixel of a camera; NaN where the
// distortion cannot be inverted.
std::vector<Eigen::Vector3d> RayTable(const Camera& camera) {
  std::vector<Eigen::Vector3d> rays(static_cast<size_t>(camera.width) * camera.height,
                                    Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
  for (int y = 0; y < camera.height; ++y) {
    for (int x = 0; x < camera.width; ++x) {
      const auto ray = PixelRayCam(camera, Eigen::Vector2d(x, y));
      if (ray && ray->z() > 1e-6) rays[static_cast<size_t>(y) * camera.width + x] = *ray / ray->z();
    }
  }
  return rays;
}

std::optional<cv::Mat> ReadUint16Image(const std::filesystem::path& path, const Camera& camera, std::string* reason) {
  cv::Mat image = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  if (image.empty()) {
    *reason = "cannot read " + path.string();
    return std::nullopt;
  }
  if (image.type() != CV_16UC1) {
    *reason = path.string() + " is not a 16-bit single-channel image";
    return std::nullopt;
  }
  if (image.cols != camera.width || image.rows != camera.height) {
    *reason = fmt::format("{} is {}x{}, the camera is {}x{}", path.string(), image.cols, image.rows, camera.width,
                          camera.height);
    return std::nullopt;
  }
  return image;
}

ViewData BackProjectView(const Session& session, const View& view, const Camera& camera,
                         const std::vector<Eigen::Vector3d>& rays, const std::map<int64_t, ObjectCategory>& categories,
                         const DepthFusionOptions& options) {
  ViewData out;
  if (!view.depth) {
    out.reject = "no depth image";
    return out;
  }
  std::string reason;
  const std::optional<cv::Mat> depth = ReadUint16Image(session.root / *view.depth, camera, &reason);
  if (!depth) {
    out.reject = reason;
    return out;
  }
  std::optional<cv::Mat> mask;
  if (view.instance_mask) {
    mask = ReadUint16Image(session.root / *view.instance_mask, camera, &reason);
    if (!mask) {
      out.reject = reason;
      return out;
    }
  }
  out.has_mask = mask.has_value();
  const Eigen::Matrix3d r = view.world_from_cam.rotation.toRotationMatrix();
  const Eigen::Vector3d t = view.world_from_cam.translation;
  const int stride = options.octomap_pixel_stride;
  std::map<int64_t, std::vector<Eigen::Vector3d>> raw;
  std::map<int64_t, bool> border;
  // Instance ids come in runs along a row: the map lookups are redone only
  // when the id changes.
  int64_t last_id = -1;
  auto category = categories.end();
  std::vector<Eigen::Vector3d>* points = nullptr;
  for (int y = 0; y < camera.height; ++y) {
    const uint16_t* drow = depth->ptr<uint16_t>(y);
    const uint16_t* mrow = mask ? mask->ptr<uint16_t>(y) : nullptr;
    const bool scan_row = options.build_octomap && y % stride == 0;
    for (int x = 0; x < camera.width; ++x) {
      if (drow[x] == 0) continue;
      const int64_t id = mrow ? mrow[x] : 0;
      if (id != last_id) {
        last_id = id;
        category = id == 0 ? categories.end() : categories.find(id);
        points = nullptr;
      }
      const bool object = category != categories.end();
      const bool scan = options.build_octomap && (object || (scan_row && x % stride == 0));
      if (!object && !scan) continue;
      const double z = drow[x] * 1e-3;
      if (z < options.min_depth_m || z > options.max_depth_m) continue;
      const Eigen::Vector3d& ray = rays[static_cast<size_t>(y) * camera.width + x];
      if (!std::isfinite(ray.x())) continue;
      const Eigen::Vector3d p_world = r * (ray * z) + t;
      if (!object) {
        if (scan) out.scan_background.push_back(p_world.cast<float>());
        continue;
      }
      if (scan) {
        out.scan_objects.push_back(p_world.cast<float>());
        const double range = (ray * z).norm();
        out.farthest_object_m = std::max(out.farthest_object_m, range);
        if (category->second == ObjectCategory::kBunch) out.farthest_bunch_m = std::max(out.farthest_bunch_m, range);
      }
      const int e =
          category->second == ObjectCategory::kLeaf ? options.leaf_mask_erosion_px : options.bunch_mask_erosion_px;
      // Eroded mask: the whole neighbourhood inside the image and the same id.
      bool keep = y - e >= 0 && y + e < camera.height && x - e >= 0 && x + e < camera.width;
      for (int dy = -e; keep && dy <= e; ++dy) {
        const uint16_t* nrow = mask->ptr<uint16_t>(y + dy);
        for (int dx = -e; dx <= e; ++dx) {
          if (nrow[x + dx] != id) {
            keep = false;
            break;
          }
        }
      }
      if (!keep) continue;
      if (y - e == 0 || x - e == 0 || y + e == camera.height - 1 || x + e == camera.width - 1) border[id] = true;
      if (!points) points = &raw[id];
      points->push_back(p_world);
      ++out.num_back_projected;
    }
  }
  for (auto& [id, points] : raw) {
    out.instances[id] = VoxelCentroids(points, options.voxel_size_m);
    if (border.count(id)) out.touches_border.push_back(id);
  }
  return out;
}

// ---- Fits ----

// Points of one instance, each tagged with the view it came from.
struct InstancePoints {
  std::vector<Eigen::Vector3d> points;
  std::vector<int> view_index;  // into the session's views
};

InstancePoints Subset(const InstancePoints& pts, const std::vector<int>& indices) {
  InstancePoints out;
  out.points.reserve(indices.size());
  out.view_index.reserve(indices.size());
  for (int i : indices) {
    out.points.push_back(pts.points[i]);
    out.view_index.push_back(pts.view_index[i]);
  }
  return out;
}

struct LeafFit {
  Eigen::Vector3d centre, normal;
  double radius = 0;
  Matrix7d fit_covariance = Matrix7d::Zero();  // plane noise + outline model
  std::vector<int> inliers;
  double rms = 0;
  // The delete-one-view refits of the circumscribed circle (its per-view
  // outlines also gave the full fit's circle).
  std::optional<PlaneDiskJackknife> refits;
};

// Every k-th point, k the smallest stride that leaves at most `max_points`.
std::vector<Eigen::Vector3d> EveryKth(const std::vector<Eigen::Vector3d>& points, int max_points) {
  const size_t stride = std::max<size_t>(1, (points.size() + max_points - 1) / static_cast<size_t>(max_points));
  std::vector<Eigen::Vector3d> out;
  out.reserve(points.size() / stride + 1);
  for (size_t i = 0; i < points.size(); i += stride) out.push_back(points[i]);
  return out;
}

Cloud::Ptr ToCloud(const std::vector<Eigen::Vector3d>& points) {
  Cloud::Ptr cloud(new Cloud);
  cloud->reserve(points.size());
  for (const auto& p : points) {
    cloud->push_back(pcl::PointXYZ(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z())));
  }
  return cloud;
}

// Orientation of a normal: towards the points' cameras, weighted by points.
Eigen::Vector3d OrientTowardsCameras(const Eigen::Vector3d& normal, const Eigen::Vector3d& at,
                                     const InstancePoints& pts, const std::vector<int>& used,
                                     const std::vector<ViewInfo>& views) {
  double s = 0;
  for (int i : used) s += normal.dot(views[pts.view_index[i]].centre_world - at);
  return s < 0 ? -normal : normal;
}

// PCL's RANSAC (fixed seed, one thread) on every k-th point of `sub` (at
// most ransac_max_points); the model's coefficients, empty when none was
// found. Radius limits only for spheres.
std::vector<float> RansacModel(const std::vector<Eigen::Vector3d>& sub, int model, double threshold_m,
                               int max_iterations, const DepthFusionOptions& options) {
  pcl::SACSegmentation<pcl::PointXYZ> seg;
  seg.setModelType(model);
  seg.setMethodType(pcl::SAC_RANSAC);
  seg.setDistanceThreshold(threshold_m);
  seg.setMaxIterations(max_iterations);
  if (model == pcl::SACMODEL_SPHERE) seg.setRadiusLimits(options.sphere_min_radius_m, options.sphere_max_radius_m);
  seg.setOptimizeCoefficients(true);
  seg.setInputCloud(ToCloud(EveryKth(sub, options.ransac_max_points)));
  pcl::PointIndices sample_inliers;
  pcl::ModelCoefficients coefficients;
  seg.segment(sample_inliers, coefficients);
  return coefficients.values;
}

// The plane through the points and the disk of the centroid method: the
// centroid of the projected points, radius their `quantile` distance from it.
PlaneDisk CentroidDisk(const std::vector<Eigen::Vector3d>& points, double quantile) {
  PlaneDisk d = FitPlaneDisk(points);
  Eigen::Vector2d m = Eigen::Vector2d::Zero();
  std::vector<Eigen::Vector2d> q;
  for (const auto& p : points) {
    q.emplace_back((p - d.mean).dot(d.u), (p - d.mean).dot(d.w));
    m += q.back();
  }
  m /= static_cast<double>(q.size());
  std::vector<double> dist;
  for (const auto& x : q) dist.push_back((x - m).norm());
  d.centre = d.mean + m.x() * d.u + m.y() * d.w;
  d.radius = Quantile(std::move(dist), quantile);
  return d;
}

// RANSAC finds the plane on every k-th point of `subset` (at most
// ransac_max_points); the inliers are then all points within the threshold
// of it, and the least-squares plane and the disk are fitted to them.
std::optional<LeafFit> FitLeafOnce(const InstancePoints& pts, const std::vector<int>& subset,
                                   const std::vector<ViewInfo>& views, const DepthFusionOptions& options,
                                   std::string* reason) {
  const std::vector<Eigen::Vector3d> sub = Subset(pts, subset).points;
  pcl::PointIndices inliers;
  const std::vector<float> plane =
      RansacModel(sub, pcl::SACMODEL_PLANE, options.plane_distance_threshold_m, options.plane_max_iterations, options);
  if (plane.size() == 4) {
    const Eigen::Vector3d normal(plane[0], plane[1], plane[2]);
    const double offset = plane[3];
    for (int i = 0; i < static_cast<int>(sub.size()); ++i) {
      if (std::abs(normal.dot(sub[i]) + offset) <= options.plane_distance_threshold_m) inliers.indices.push_back(i);
    }
  }
  if (static_cast<int>(inliers.indices.size()) < options.min_points) {
    *reason = fmt::format("plane fit found {} inliers (fewer than {})", inliers.indices.size(), options.min_points);
    return std::nullopt;
  }
  // Least-squares plane through the inliers (PCA).
  const int n = static_cast<int>(inliers.indices.size());
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int i : inliers.indices) mean += sub[i];
  mean /= n;
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (int i : inliers.indices) scatter += (sub[i] - mean) * (sub[i] - mean).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter);
  LeafFit fit;
  for (int i : inliers.indices) fit.inliers.push_back(subset[i]);
  fit.normal = OrientTowardsCameras(eig.eigenvectors().col(0), mean, pts, fit.inliers, views);
  const Eigen::Vector3d u = eig.eigenvectors().col(2);
  const Eigen::Vector3d w = fit.normal.cross(u);
  std::vector<Eigen::Vector2d> q(n);
  double ss = 0;
  Eigen::Matrix2d qq = Eigen::Matrix2d::Zero();
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d d = sub[inliers.indices[k]] - mean;
    q[k] = Eigen::Vector2d(d.dot(u), d.dot(w));
    qq += q[k] * q[k].transpose();
    ss += d.dot(fit.normal) * d.dot(fit.normal);
  }
  fit.rms = std::sqrt(ss / n);
  Eigen::Vector2d m;
  if (options.leaf_centre_method == LeafCentreMethod::kCircumscribedCircle) {
    const InstancePoints inliers_of_fit = Subset(pts, fit.inliers);
    fit.refits.emplace(inliers_of_fit.points, inliers_of_fit.view_index, fit.normal);
    std::vector<Eigen::Vector2d> outline;
    for (const Eigen::Vector3d& p : fit.refits->OutlinePoints())
      outline.emplace_back((p - mean).dot(u), (p - mean).dot(w));
    const Circle2 c = SmallestEnclosingCircle(outline);
    m = c.centre;
    fit.radius = c.radius;
  } else {
    m = Eigen::Vector2d::Zero();
    for (const auto& p : q) m += p;
    m /= n;
    std::vector<double> dist(n);
    for (int k = 0; k < n; ++k) dist[k] = (q[k] - m).norm();
    fit.radius = Quantile(std::move(dist), options.radius_quantile);
  }
  fit.centre = mean + m.x() * u + m.y() * w;
  // Gauss-Newton covariance of the plane height h(q) = o + g . q over the
  // in-plane coordinates q (slopes g along u, w and offset o), from the
  // residual variance; q is centred, so o decouples from g.
  const double sigma2 = ss / std::max(1, n - 3);
  Eigen::Matrix3d plane_cov = Eigen::Matrix3d::Zero();
  plane_cov.topLeftCorner<2, 2>() = sigma2 * qq.inverse();
  plane_cov(2, 2) = sigma2 / n;
  Eigen::Matrix<double, 7, 3> j = Eigen::Matrix<double, 7, 3>::Zero();
  j.block<3, 1>(0, 0) = fit.normal * m.x();
  j.block<3, 1>(0, 1) = fit.normal * m.y();
  j.block<3, 1>(0, 2) = fit.normal;
  j.block<3, 1>(3, 0) = -u;  // the plane rising along u tilts the normal away from u
  j.block<3, 1>(3, 1) = -w;
  fit.fit_covariance = j * plane_cov * j.transpose();
  const double outline_var = std::pow(options.outline_sigma_fraction * fit.radius, 2);
  fit.fit_covariance.topLeftCorner<3, 3>() += outline_var * (u * u.transpose() + w * w.transpose());
  fit.fit_covariance(6, 6) += outline_var;
  return fit;
}

struct SphereFit {
  Eigen::Vector3d centre;
  double radius = 0;
  Eigen::Matrix4d fit_covariance = Eigen::Matrix4d::Zero();  // (centre, radius)
  std::vector<int> inliers;
  double rms = 0;
  bool fit_covariance_ok = false;
};

// RANSAC on every k-th point of `subset` (as for leaves), then the sphere is
// refined on all points within the threshold of it.
std::optional<SphereFit> FitSphereOnce(const InstancePoints& pts, const std::vector<int>& subset,
                                       const DepthFusionOptions& options, std::string* reason) {
  const std::vector<Eigen::Vector3d> sub = Subset(pts, subset).points;
  pcl::PointIndices inliers;
  pcl::ModelCoefficients coefficients;
  const std::vector<float> sphere = RansacModel(sub, pcl::SACMODEL_SPHERE, options.sphere_distance_threshold_m,
                                                options.sphere_max_iterations, options);
  if (sphere.size() == 4) {
    const Eigen::Vector3d c(sphere[0], sphere[1], sphere[2]);
    const double r = sphere[3];
    for (int i = 0; i < static_cast<int>(sub.size()); ++i) {
      if (std::abs((sub[i] - c).norm() - r) <= options.sphere_distance_threshold_m) inliers.indices.push_back(i);
    }
    if (static_cast<int>(inliers.indices.size()) >= options.min_points) {
      // Gauss-Newton with the analytic Jacobian (sphere_fit.h): PCL's own
      // refinement is Levenberg-Marquardt with numeric differences, which was
      // a quarter of the fitting time.
      const Eigen::Vector4d refined = RefineSphere(sub, inliers.indices, Eigen::Vector4d(c.x(), c.y(), c.z(), r));
      coefficients.values = {static_cast<float>(refined(0)), static_cast<float>(refined(1)),
                             static_cast<float>(refined(2)), static_cast<float>(refined(3))};
    }
  }
  if (static_cast<int>(inliers.indices.size()) < options.min_points || coefficients.values.size() != 4) {
    *reason = fmt::format("sphere fit found {} inliers (fewer than {})", inliers.indices.size(), options.min_points);
    return std::nullopt;
  }
  SphereFit fit;
  fit.centre = Eigen::Vector3d(coefficients.values[0], coefficients.values[1], coefficients.values[2]);
  fit.radius = coefficients.values[3];
  if (!fit.centre.allFinite() || !std::isfinite(fit.radius) || fit.radius < options.sphere_min_radius_m ||
      fit.radius > options.sphere_max_radius_m) {
    *reason = fmt::format("sphere radius {:.4f} m outside [{}, {}] after refinement", fit.radius,
                          options.sphere_min_radius_m, options.sphere_max_radius_m);
    return std::nullopt;
  }
  // Gauss-Newton covariance of (centre, radius): residual |p - c| - r.
  Eigen::Matrix4d jtj = Eigen::Matrix4d::Zero();
  double ss = 0;
  for (int i : inliers.indices) {
    const Eigen::Vector3d d = sub[i] - fit.centre;
    const double len = d.norm();
    if (len <= 0) continue;
    Eigen::Vector4d ji;
    ji << -d / len, -1.0;
    jtj += ji * ji.transpose();
    ss += (len - fit.radius) * (len - fit.radius);
    fit.inliers.push_back(subset[i]);
  }
  const int n = static_cast<int>(fit.inliers.size());
  fit.rms = std::sqrt(ss / std::max(1, n));
  const Eigen::LDLT<Eigen::Matrix4d> ldlt(jtj);
  if (ldlt.info() == Eigen::Success && ldlt.isPositive() &&
      ldlt.vectorD().minCoeff() > 1e-9 * ldlt.vectorD().maxCoeff()) {
    fit.fit_covariance = ss / std::max(1, n - 4) * ldlt.solve(Eigen::Matrix4d::Identity());
    fit.fit_covariance_ok = fit.fit_covariance.allFinite();
  }
  if (!fit.fit_covariance_ok) fit.fit_covariance.setZero();
  return fit;
}

// The bunch as seen: the smallest circle enclosing its points projected
// onto the plane across the mean viewing direction v gives the lateral
// centre and the radius (the bounding radius, as the silhouette shows it);
// the centre lies one radius behind the visible surface on the axis
// through the circle's centre (median depth along v of the points within
// half a radius of that axis).
std::optional<SphereFit> FitSilhouetteOnce(const InstancePoints& pts, const std::vector<int>& subset,
                                           const std::vector<ViewInfo>& views, const DepthFusionOptions& options,
                                           std::string* reason) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero(), v = Eigen::Vector3d::Zero();
  for (int i : subset) mean += pts.points[i];
  mean /= static_cast<double>(subset.size());
  for (int i : subset) v += (pts.points[i] - views[pts.view_index[i]].centre_world).normalized();
  if (!(v.norm() > 0)) {
    *reason = "no viewing direction";
    return std::nullopt;
  }
  v.normalize();
  const Eigen::Vector3d u = v.unitOrthogonal(), w = v.cross(u);
  std::vector<Eigen::Vector2d> q;
  q.reserve(subset.size());
  for (int i : subset) q.emplace_back((pts.points[i] - mean).dot(u), (pts.points[i] - mean).dot(w));
  const Circle2 c = SmallestEnclosingCircle(q);
  if (c.radius < options.sphere_min_radius_m || c.radius > options.sphere_max_radius_m) {
    *reason = fmt::format("silhouette radius {:.4f} m outside [{}, {}]", c.radius, options.sphere_min_radius_m,
                          options.sphere_max_radius_m);
    return std::nullopt;
  }
  std::vector<double> depth;
  SphereFit fit;
  for (size_t k = 0; k < subset.size(); ++k) {
    if ((q[k] - c.centre).norm() < 0.5 * c.radius) {
      depth.push_back((pts.points[subset[k]] - mean).dot(v));
      fit.inliers.push_back(subset[k]);
    }
  }
  if (static_cast<int>(depth.size()) < options.min_points / 4) {
    *reason = fmt::format("{} points near the silhouette axis", depth.size());
    return std::nullopt;
  }
  const double front = Quantile(depth, 0.5);
  fit.radius = c.radius;
  fit.centre = mean + c.centre.x() * u + c.centre.y() * w + (front + c.radius) * v;
  double ss = 0;
  for (double d : depth) ss += (d - front) * (d - front);
  fit.rms = std::sqrt(ss / depth.size());
  // No residual model for a silhouette: the outline model term, isotropic.
  const double var = std::pow(options.outline_sigma_fraction * c.radius, 2);
  fit.fit_covariance = var * Eigen::Matrix4d::Identity();
  fit.fit_covariance_ok = true;
  return fit;
}

// Delete-one-view jackknife: covariance of a parameter vector from the
// refits without each contributing view (`refit(view)`, the view an index
// into the session's views); nullopt with fewer than 3 views.
template <int N, typename Refit>
std::optional<Eigen::Matrix<double, N, N>> JackknifeOverViews(const InstancePoints& pts, const std::vector<int>& all,
                                                              Refit&& refit) {
  std::vector<int> views;
  for (int i : all) views.push_back(pts.view_index[i]);
  std::sort(views.begin(), views.end());
  views.erase(std::unique(views.begin(), views.end()), views.end());
  if (views.size() < 3) return std::nullopt;
  std::vector<Eigen::Matrix<double, N, 1>> estimates;
  for (int v : views) {
    const std::optional<Eigen::Matrix<double, N, 1>> theta = refit(v);
    if (theta) estimates.push_back(*theta);
  }
  const int k = static_cast<int>(estimates.size());
  if (k < 3) return std::nullopt;
  Eigen::Matrix<double, N, 1> mean = Eigen::Matrix<double, N, 1>::Zero();
  for (const auto& e : estimates) mean += e;
  mean /= k;
  Eigen::Matrix<double, N, N> cov = Eigen::Matrix<double, N, N>::Zero();
  for (const auto& e : estimates) cov += (e - mean) * (e - mean).transpose();
  return cov * (static_cast<double>(k - 1) / k);
}

std::vector<int> WithoutView(const InstancePoints& pts, const std::vector<int>& all, int view) {
  std::vector<int> subset;
  subset.reserve(all.size());
  for (int i : all) {
    if (pts.view_index[i] != view) subset.push_back(i);
  }
  return subset;
}

// Share of points per view among `used`, and the views.
std::map<int, double> ViewShares(const InstancePoints& pts, const std::vector<int>& used) {
  std::map<int, double> share;
  for (int i : used) share[pts.view_index[i]] += 1.0;
  for (auto& [v, s] : share) s /= static_cast<double>(used.size());
  return share;
}

// Pose uncertainty propagated to (centre, normal): a view's pose error
// (dtheta world-frame rotation, dc centre) moves its points by
// dtheta x (p - C) + dc and turns normals by dtheta x n; the estimate moves
// by the view's share of that.
Matrix7d PoseCovariance(const Eigen::Vector3d& centre, const std::optional<Eigen::Vector3d>& normal,
                        const std::map<int, double>& shares, const std::vector<ViewInfo>& views) {
  Matrix7d cov = Matrix7d::Zero();
  for (const auto& [v, w] : shares) {
    if (!views[v].pose_covariance) continue;
    Eigen::Matrix<double, 7, 6> j = Eigen::Matrix<double, 7, 6>::Zero();
    j.block<3, 3>(0, 0) = -Skew(centre - views[v].centre_world);
    j.block<3, 3>(0, 3) = Eigen::Matrix3d::Identity();
    if (normal) j.block<3, 3>(3, 0) = -Skew(*normal);
    cov += w * w * j * *views[v].pose_covariance * j.transpose();
  }
  return cov;
}

std::vector<int64_t> ViewIds(const std::map<int, double>& shares, const Session& session) {
  std::vector<int64_t> ids;
  for (const auto& [v, s] : shares) ids.push_back(session.views[v].id);
  return ids;
}

constexpr const char* kFlagNoJackknife = "fewer_than_3_views";
constexpr const char* kFlagImageBorder = "cut_by_image_border";

struct InstanceOutcome {
  std::optional<DepthLeaf> leaf;
  std::optional<DepthBunch> bunch;
  std::optional<std::string> reject;
  int64_t removed_as_outliers = 0;
};

InstanceOutcome FitInstance(int64_t id, ObjectCategory category, const InstancePoints& raw,
                            const std::vector<ViewInfo>& views, const Session& session,
                            const DepthFusionOptions& options) {
  InstanceOutcome out;
  if (static_cast<int>(raw.points.size()) < options.min_points) {
    out.reject = fmt::format("{} depth points (fewer than {})", raw.points.size(), options.min_points);
    return out;
  }
  // Statistical outlier removal on one point per voxel of all views
  // together (the views' clouds overlap, so this is several times fewer
  // points than the union); a point stays when its voxel does.
  std::vector<int> voxel_of;
  const std::vector<Eigen::Vector3d> voxels = VoxelCentroids(raw.points, options.outlier_voxel_size_m, &voxel_of);
  if (static_cast<int>(voxels.size()) <= options.outlier_mean_k) {
    out.reject =
        fmt::format("{} occupied voxels (outlier removal needs more than {})", voxels.size(), options.outlier_mean_k);
    return out;
  }
  // The neighbour search's cells: three voxels, so a surface's 16 nearest
  // voxel centroids lie within a cell's 3x3x3 block.
  const std::vector<char> voxel_kept =
      StatisticalInliers(voxels, options.outlier_mean_k, options.outlier_stddev_mult, 3 * options.outlier_voxel_size_m);
  std::vector<int> all;
  all.reserve(raw.points.size());
  for (size_t i = 0; i < raw.points.size(); ++i) {
    if (voxel_kept[voxel_of[i]]) all.push_back(static_cast<int>(i));
  }
  out.removed_as_outliers = static_cast<int64_t>(raw.points.size() - all.size());
  if (static_cast<int>(all.size()) < options.min_points) {
    out.reject = fmt::format("{} points after outlier removal (fewer than {})", all.size(), options.min_points);
    return out;
  }
  std::string reason;
  if (category == ObjectCategory::kLeaf) {
    const std::optional<LeafFit> fit = FitLeafOnce(raw, all, views, options, &reason);
    if (!fit) {
      out.reject = reason;
      return out;
    }
    DepthLeaf leaf;
    leaf.instance_id = id;
    leaf.centre = fit->centre;
    leaf.normal = fit->normal;
    leaf.radius_m = fit->radius;
    leaf.num_points = static_cast<int>(all.size());
    leaf.num_inliers = static_cast<int>(fit->inliers.size());
    leaf.plane_rms_m = fit->rms;
    if (options.leaf_outline_rays > 0) {
      const InstancePoints inliers = Subset(raw, fit->inliers);
      LeafOutlineOptions outline_options;
      outline_options.num_rays = options.leaf_outline_rays;
      outline_options.half_width_m = options.voxel_size_m;
      leaf.outline = MeasureLeafOutline(inliers.points, inliers.view_index, leaf.centre, leaf.normal, outline_options);
    }
    const std::map<int, double> shares = ViewShares(raw, fit->inliers);
    leaf.view_ids = ViewIds(shares, session);
    leaf.covariance = fit->fit_covariance + PoseCovariance(fit->centre, fit->normal, shares, views);
    // Refits of the inliers without each view: the plane and the disk
    // change with the view left out, the inlier selection hardly does, so
    // RANSAC is not repeated (it was 8 of 9 RANSAC runs per leaf).
    // Refits without each view: the circumscribed circle's from the fit's
    // per-view sums and outlines (leaf_disk.h), the centroid's directly.
    const auto jack = JackknifeOverViews<7>(raw, fit->inliers, [&](int view) {
      std::optional<Eigen::Matrix<double, 7, 1>> theta;
      std::optional<PlaneDisk> f;
      if (fit->refits) {
        if (fit->refits->NumPointsWithout(view) >= options.min_points) f = fit->refits->Without(view);
      } else {
        std::vector<Eigen::Vector3d> rest;
        for (int i : WithoutView(raw, fit->inliers, view)) rest.push_back(raw.points[i]);
        if (static_cast<int>(rest.size()) >= options.min_points) f = CentroidDisk(rest, options.radius_quantile);
      }
      if (f) {
        theta.emplace();
        *theta << f->centre, (f->normal.dot(fit->normal) < 0 ? -f->normal : f->normal), f->radius;
      }
      return theta;
    });
    if (jack) {
      leaf.covariance += *jack;
    } else {
      leaf.flags.push_back(kFlagNoJackknife);
    }
    out.leaf = leaf;
  } else {
    auto fit_bunch = [&](const std::vector<int>& subset, std::string* why) {
      return options.bunch_method == BunchMethod::kSphere ? FitSphereOnce(raw, subset, options, why)
                                                          : FitSilhouetteOnce(raw, subset, views, options, why);
    };
    const std::optional<SphereFit> fit = fit_bunch(all, &reason);
    if (!fit) {
      out.reject = reason;
      return out;
    }
    DepthBunch bunch;
    bunch.instance_id = id;
    bunch.centre = fit->centre;
    bunch.radius_m = fit->radius;
    bunch.num_points = static_cast<int>(all.size());
    bunch.num_inliers = static_cast<int>(fit->inliers.size());
    bunch.sphere_rms_m = fit->rms;
    const std::map<int, double> shares = ViewShares(raw, fit->inliers);
    bunch.view_ids = ViewIds(shares, session);
    Eigen::Matrix4d cov = fit->fit_covariance;
    cov.topLeftCorner<3, 3>() += PoseCovariance(fit->centre, std::nullopt, shares, views).topLeftCorner<3, 3>();
    // Refits without each view: the sphere's by one Gauss-Newton step from
    // the fit (sphere_fit.h), the silhouette's directly.
    const bool sphere = options.bunch_method == BunchMethod::kSphere;
    std::optional<SphereJackknife> refits;
    if (sphere) {
      const InstancePoints inliers = Subset(raw, fit->inliers);
      refits.emplace(inliers.points, inliers.view_index,
                     Eigen::Vector4d(fit->centre.x(), fit->centre.y(), fit->centre.z(), fit->radius));
    }
    const std::vector<int>& jack_points = sphere ? fit->inliers : all;
    const auto jack = JackknifeOverViews<4>(raw, jack_points, [&](int view) {
      std::optional<Eigen::Vector4d> theta;
      if (refits) {
        if (refits->NumPointsWithout(view) < options.min_points) return theta;
        theta = refits->Without(view);
        if (theta && ((*theta)(3) < options.sphere_min_radius_m || (*theta)(3) > options.sphere_max_radius_m)) {
          theta.reset();
        }
        return theta;
      }
      std::string ignored;
      if (const std::optional<SphereFit> f = fit_bunch(WithoutView(raw, jack_points, view), &ignored)) {
        theta = Eigen::Vector4d(f->centre.x(), f->centre.y(), f->centre.z(), f->radius);
      }
      return theta;
    });
    if (jack) {
      cov += *jack;
    } else {
      bunch.flags.push_back(kFlagNoJackknife);
    }
    cov += std::pow(options.bunch_model_sigma_fraction * fit->radius, 2) * Eigen::Matrix4d::Identity();
    if (!fit->fit_covariance_ok) bunch.flags.push_back("sphere_fit_covariance_singular");
    bunch.centre_covariance = cov.topLeftCorner<3, 3>();
    bunch.radius_variance_m2 = cov(3, 3);
    out.bunch = bunch;
  }
  return out;
}

}  // namespace

const char* LeafCentreMethodName(LeafCentreMethod method) {
  switch (method) {
    case LeafCentreMethod::kCircumscribedCircle: return "circumscribed_circle";
    case LeafCentreMethod::kCentroid: return "centroid";
  }
  return "unknown";
}

const char* BunchMethodName(BunchMethod method) {
  switch (method) {
    case BunchMethod::kSilhouette: return "silhouette";
    case BunchMethod::kSphere: return "sphere";
  }
  return "unknown";
}

const char* DepthFusionStatusName(DepthFusionStatus status) {
  switch (status) {
    case DepthFusionStatus::kOk: return "ok";
    case DepthFusionStatus::kNoDepth: return "no_depth";
  }
  return "unknown";
}

bool DepthFusionOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& message) {
    if (error) *error = message;
    return false;
  };
  for (int e : {leaf_mask_erosion_px, bunch_mask_erosion_px}) {
    if (e < 0 || e > 10) return fail("mask erosion must be in [0, 10] pixels");
  }
  if (!(min_depth_m > 0) || !(max_depth_m > min_depth_m) || !std::isfinite(max_depth_m)) {
    return fail("need 0 < min_depth_m < max_depth_m (finite)");
  }
  if (!(voxel_size_m > 0) || !std::isfinite(voxel_size_m)) return fail("voxel_size_m must be positive");
  if (!(outlier_voxel_size_m > 0) || !std::isfinite(outlier_voxel_size_m)) {
    return fail("outlier_voxel_size_m must be positive");
  }
  if (outlier_mean_k < 2) return fail("outlier_mean_k must be at least 2");
  if (!(outlier_stddev_mult > 0)) return fail("outlier_stddev_mult must be positive");
  if (min_points < 10) return fail("min_points must be at least 10");
  if (!(plane_distance_threshold_m > 0) || !(sphere_distance_threshold_m > 0)) {
    return fail("distance thresholds must be positive");
  }
  if (plane_max_iterations < 1 || sphere_max_iterations < 1) return fail("max iterations must be at least 1");
  if (ransac_max_points < 100) return fail("ransac_max_points must be at least 100");
  if (!(radius_quantile > 0.5 && radius_quantile <= 1.0)) return fail("radius_quantile must be in (0.5, 1]");
  if (leaf_outline_rays != 0 && (leaf_outline_rays < 3 || leaf_outline_rays > 4096)) {
    return fail("leaf_outline_rays must be 0 (no outline) or in [3, 4096]");
  }
  if (!(outline_sigma_fraction >= 0 && outline_sigma_fraction < 1)) {
    return fail("outline_sigma_fraction must be in [0, 1)");
  }
  if (!(bunch_model_sigma_fraction >= 0 && bunch_model_sigma_fraction < 1)) {
    return fail("bunch_model_sigma_fraction must be in [0, 1)");
  }
  if (!(sphere_min_radius_m > 0) || !(sphere_max_radius_m > sphere_min_radius_m)) {
    return fail("need 0 < sphere_min_radius_m < sphere_max_radius_m");
  }
  if (!(octomap_resolution_m > 0) || !std::isfinite(octomap_resolution_m)) {
    return fail("octomap_resolution_m must be positive");
  }
  if (!(octomap_max_range_m > 0)) return fail("octomap_max_range_m must be positive");
  if (octomap_pixel_stride < 1) return fail("octomap_pixel_stride must be at least 1");
  if (!(octomap_corridor_margin_m >= 0)) return fail("octomap_corridor_margin_m must be non-negative (or infinity)");
  if (num_threads < 1) return fail("num_threads must be at least 1");
  return true;
}

std::string DepthFusionSummary::ToText() const {
  return fmt::format(
      "depth fusion: {} | views {}/{} used | points {} back-projected, {} after voxel grid, {} outliers removed | "
      "leaves {} bunches {} | octomap {} scans, {} occupied leaves | {:.2f} s (back-projection {:.2f}, fits "
      "{:.2f}, octomap {:.2f})",
      DepthFusionStatusName(status), num_views_used, num_views, num_points_back_projected, num_points_after_voxel,
      num_points_removed_as_outliers, num_leaves, num_bunches, num_octomap_scans, num_octomap_occupied_leaves,
      total_time_s, back_projection_time_s, fitting_time_s, octomap_time_s);
}

DepthFusionResult FuseDepth(const Session& session, const DepthFusionOptions& options) {
  // RANSAC's rejected degenerate samples are logged by PCL as errors; they
  // are routine here, and the fit's own summary reports what failed.
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("depth fusion options: " + error);
  const auto start = Clock::now();
  DepthFusionResult result;
  DepthFusionSummary& summary = result.summary;
  summary.num_views = static_cast<int>(session.views.size());

  // Category of each instance id, from the annotations.
  std::map<int64_t, ObjectCategory> categories;
  if (session.annotations) {
    for (const KeypointAnnotation& a : session.annotations->annotations) {
      const KeypointCategory* c = session.annotations->FindCategory(a.category_id);
      const std::optional<ObjectCategory> object = c != nullptr ? c->object() : std::nullopt;
      if (a.instance_id && object) categories.emplace(*a.instance_id, *object);
    }
  }

  // Ray tables per camera, then every view in parallel into its slot.
  std::map<int64_t, std::vector<Eigen::Vector3d>> rays;
  for (const Camera& camera : session.cameras) rays[camera.id] = RayTable(camera);
  std::vector<ViewData> data(session.views.size());
  std::vector<ViewInfo> views(session.views.size());
  ParallelFor(static_cast<int>(session.views.size()), options.num_threads, [&](int i) {
    const View& view = session.views[i];
    views[i].centre_world = view.world_from_cam.translation;
    views[i].pose_covariance = view.pose_covariance;
    const Camera* camera = session.FindCamera(view.camera_id);
    if (!camera) {
      data[i].reject = fmt::format("camera {} not in the session", view.camera_id);
      return;
    }
    data[i] = BackProjectView(session, view, *camera, rays.at(camera->id), categories, options);
  });
  summary.back_projection_time_s = SecondsSince(start);

  std::map<int64_t, InstancePoints> instances;
  std::map<int64_t, int> border_views, views_seen;
  for (size_t v = 0; v < data.size(); ++v) {
    if (data[v].reject) {
      result.view_rejects.push_back({session.views[v].id, *data[v].reject});
      continue;
    }
    ++summary.num_views_used;
    summary.num_points_back_projected += data[v].num_back_projected;
    for (const auto& [id, cloud] : data[v].instances) {
      InstancePoints& ip = instances[id];
      ip.points.insert(ip.points.end(), cloud.begin(), cloud.end());
      ip.view_index.insert(ip.view_index.end(), cloud.size(), static_cast<int>(v));
      summary.num_points_after_voxel += static_cast<int64_t>(cloud.size());
      ++views_seen[id];
    }
    for (int64_t id : data[v].touches_border) ++border_views[id];
  }
  if (summary.num_views_used == 0) {
    summary.status = DepthFusionStatus::kNoDepth;
    summary.total_time_s = SecondsSince(start);
    return result;
  }

  const auto fit_start = Clock::now();
  std::vector<int64_t> ids;
  for (const auto& [id, pts] : instances) ids.push_back(id);
  std::vector<InstanceOutcome> outcomes(ids.size());
  ParallelFor(static_cast<int>(ids.size()), options.num_threads, [&](int i) {
    outcomes[i] = FitInstance(ids[i], categories.at(ids[i]), instances.at(ids[i]), views, session, options);
  });
  for (size_t i = 0; i < ids.size(); ++i) {
    summary.num_points_removed_as_outliers += outcomes[i].removed_as_outliers;
    if (outcomes[i].reject) {
      result.object_rejects.push_back({ids[i], categories.at(ids[i]), *outcomes[i].reject});
      continue;
    }
    // Seen only where the image border cuts it: the outline is incomplete.
    const bool cut_by_border = border_views[ids[i]] == views_seen[ids[i]];
    if (outcomes[i].leaf) {
      if (cut_by_border) outcomes[i].leaf->flags.push_back(kFlagImageBorder);
      result.leaves.push_back(*outcomes[i].leaf);
    } else if (outcomes[i].bunch) {
      if (cut_by_border) outcomes[i].bunch->flags.push_back(kFlagImageBorder);
      result.bunches.push_back(*outcomes[i].bunch);
    }
  }
  summary.num_leaves = static_cast<int>(result.leaves.size());
  summary.num_bunches = static_cast<int>(result.bunches.size());
  summary.fitting_time_s = SecondsSince(fit_start);

  if (options.build_octomap) {
    const auto octo_start = Clock::now();
    octomap::OcTree tree(options.octomap_resolution_m);
    // Each view is one scan, as OcTree::insertPointCloud (discretised: one
    // ray per endpoint voxel, to its centre) inserts it, except that the
    // background's rays are cut at the corridor's end (the farthest object
    // point plus a margin) and so mark no endpoint: free and occupied cells
    // of both parts, occupied winning, then the updates. The cells come from
    // the tree's const ray casting with buffers of our own (the library's
    // own update shares one buffer), for a few views in parallel, and are
    // applied in view order, so the map does not depend on the thread count;
    // within a scan every cell is updated once, so the order of its updates
    // does not change the map, and sorting them keeps the tree walks local.
    struct ScanUpdate {
      std::vector<uint64_t> free, occupied;  // packed keys, z major, ascending
    };
    const auto pack = [](const octomap::OcTreeKey& k) {
      return uint64_t{k[2]} << 32 | uint64_t{k[1]} << 16 | uint64_t{k[0]};
    };
    auto compute = [&](size_t v) {
      const Eigen::Vector3d& c = views[v].centre_world;
      const octomap::point3d origin(static_cast<float>(c.x()), static_cast<float>(c.y()), static_cast<float>(c.z()));
      ScanUpdate u;
      FlatIndex free(1 << 16), occupied(1 << 12);
      std::vector<uint64_t> free_keys;
      octomap::KeyRay ray;
      const auto carve = [&](const octomap::point3d& end) {
        if (!tree.computeRayKeys(origin, end, ray)) return;
        for (const octomap::OcTreeKey& k : ray) {
          bool inserted = false;
          free.Insert(pack(k), &inserted);
          if (inserted) free_keys.push_back(pack(k));
        }
      };
      const auto cast = [&](const std::vector<Eigen::Vector3f>& points, double max_range) {
        FlatIndex endpoints(points.size() / 4);
        for (const Eigen::Vector3f& p : points) {
          const octomap::OcTreeKey key = tree.coordToKey(octomap::point3d(p.x(), p.y(), p.z()));
          bool inserted = false;
          endpoints.Insert(pack(key), &inserted);
          if (!inserted) continue;
          const octomap::point3d end = tree.keyToCoord(key);
          if ((end - origin).norm() <= max_range) {
            carve(end);
            octomap::OcTreeKey end_key;
            if (tree.coordToKeyChecked(end, end_key)) {
              occupied.Insert(pack(end_key), &inserted);
              if (inserted) u.occupied.push_back(pack(end_key));
            }
          } else {
            carve(origin + (end - origin).normalized() * static_cast<float>(max_range));
          }
        }
      };
      cast(data[v].scan_objects, options.octomap_max_range_m);
      const double corridor_end = data[v].farthest_bunch_m > 0    ? data[v].farthest_bunch_m
                                  : data[v].farthest_object_m > 0 ? data[v].farthest_object_m
                                                                  : options.octomap_max_range_m;
      cast(data[v].scan_background,
           std::min(options.octomap_max_range_m, corridor_end + options.octomap_corridor_margin_m));
      u.free.reserve(free_keys.size());
      for (uint64_t k : free_keys) {
        if (occupied.Find(k) < 0) u.free.push_back(k);
      }
      std::sort(u.free.begin(), u.free.end());
      std::sort(u.occupied.begin(), u.occupied.end());
      return u;
    };
    std::vector<size_t> used;
    for (size_t v = 0; v < data.size(); ++v) {
      if (!data[v].reject) used.push_back(v);
    }
    // Views per batch: enough for the threads, few enough to bound the
    // memory of the pending updates.
    const size_t batch = static_cast<size_t>(std::max(1, 2 * options.num_threads));
    for (size_t first = 0; first < used.size(); first += batch) {
      const size_t count = std::min(batch, used.size() - first);
      std::vector<ScanUpdate> updates(count);
      ParallelFor(static_cast<int>(count), options.num_threads, [&](int i) { updates[i] = compute(used[first + i]); });
      for (const ScanUpdate& u : updates) {
        const auto unpack = [](uint64_t k) {
          return octomap::OcTreeKey(static_cast<uint16_t>(k), static_cast<uint16_t>(k >> 16),
                                    static_cast<uint16_t>(k >> 32));
        };
        for (uint64_t k : u.free) tree.updateNode(unpack(k), false, /*lazy_eval=*/true);
        for (uint64_t k : u.occupied) tree.updateNode(unpack(k), true, /*lazy_eval=*/true);
        ++summary.num_octomap_scans;
      }
    }
    tree.updateInnerOccupancy();
    // The .bt layout of AbstractOccupancyOcTree::writeBinary, byte for byte (maximum-likelihood
    // map, pruned; then the header and the node data), written here because
    // the library's writer prints " done." on stderr. Occupied leaves are
    // counted after it, as a reader will see them.
    tree.toMaxLikelihood();
    tree.prune();
    std::ostringstream stream;
    stream << "# Octomap OcTree binary file"
           << "\n# (feel free to add / change comments, but leave the first line as it is!)\n#\n"
           << "id " << tree.getTreeType() << "\nsize " << tree.size() << "\nres " << tree.getResolution() << "\ndata\n";
    tree.writeBinaryData(stream);
    result.octomap_binary = stream.str();
    for (auto it = tree.begin_leafs(); it != tree.end_leafs(); ++it) {
      if (tree.isNodeOccupied(*it)) ++summary.num_octomap_occupied_leaves;
    }
    summary.octomap_time_s = SecondsSince(octo_start);
  }
  summary.total_time_s = SecondsSince(start);
  return result;
}

void WriteOctoMap(const DepthFusionResult& result, const std::filesystem::path& path) {
  SEEREACH_CHECK(!result.octomap_binary.empty(), "no occupancy map was built");
  AtomicWriteFile(path, result.octomap_binary);
}

struct OccupancyMap::Impl {
  std::unique_ptr<octomap::OcTree> tree;
};

OccupancyMap::OccupancyMap(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
OccupancyMap::OccupancyMap(OccupancyMap&&) noexcept = default;
OccupancyMap& OccupancyMap::operator=(OccupancyMap&&) noexcept = default;
OccupancyMap::~OccupancyMap() = default;

OccupancyMap OccupancyMap::FromBinary(const std::string& bytes, const std::string& name) {
  auto impl = std::make_unique<Impl>();
  impl->tree = std::make_unique<octomap::OcTree>(0.1);
  std::istringstream stream(bytes);
  if (bytes.empty() || !impl->tree->readBinary(stream)) {
    throw InputError(Issue{name, "", "", "not an OctoMap binary (.bt) occupancy map"});
  }
  return OccupancyMap(std::move(impl));
}

OccupancyMap OccupancyMap::Load(const std::filesystem::path& path) {
  return FromBinary(ReadFileBytes(path), path.string());
}

OccupancyMap::State OccupancyMap::Query(const Eigen::Vector3d& point_world) const {
  const octomap::OcTreeNode* node = impl_->tree->search(point_world.x(), point_world.y(), point_world.z());
  if (!node) return State::kUnknown;
  return impl_->tree->isNodeOccupied(node) ? State::kOccupied : State::kFree;
}

double OccupancyMap::resolution_m() const { return impl_->tree->getResolution(); }

int64_t OccupancyMap::NumLeaves() const { return static_cast<int64_t>(impl_->tree->getNumLeafNodes()); }

int64_t OccupancyMap::NumOccupiedLeaves() const {
  int64_t n = 0;
  for (auto it = impl_->tree->begin_leafs(); it != impl_->tree->end_leafs(); ++it) {
    if (impl_->tree->isNodeOccupied(*it)) ++n;
  }
  return n;
}

std::optional<GaussianEstimate3> CombineEstimates(const GaussianEstimate3& a, const GaussianEstimate3& b) {
  const Eigen::LLT<Eigen::Matrix3d> la(a.covariance), lb(b.covariance);
  if (la.info() != Eigen::Success || lb.info() != Eigen::Success) return std::nullopt;
  const Eigen::Matrix3d ia = la.solve(Eigen::Matrix3d::Identity());
  const Eigen::Matrix3d ib = lb.solve(Eigen::Matrix3d::Identity());
  const Eigen::LLT<Eigen::Matrix3d> sum(ia + ib);
  if (sum.info() != Eigen::Success) return std::nullopt;
  GaussianEstimate3 out;
  out.covariance = sum.solve(Eigen::Matrix3d::Identity());
  out.covariance = 0.5 * (out.covariance + out.covariance.transpose());
  out.mean = out.covariance * (ia * a.mean + ib * b.mean);
  return out;
}

std::optional<GaussianEstimate1> CombineEstimates(const GaussianEstimate1& a, const GaussianEstimate1& b) {
  if (!(a.variance > 0) || !(b.variance > 0) || !std::isfinite(a.variance) || !std::isfinite(b.variance)) {
    return std::nullopt;
  }
  GaussianEstimate1 out;
  out.variance = 1.0 / (1.0 / a.variance + 1.0 / b.variance);
  out.mean = out.variance * (a.mean / a.variance + b.mean / b.variance);
  return out;
}

}  // namespace seereach
