#include "reconstruction/triangulation.h"

#include <algorithm>
#include <cmath>
#include <map>

#include <Eigen/Dense>

#include "core/camera_model.h"
#include "core/keypoints.h"
#include "core/math.h"
#include "core/rng.h"

namespace seereach {

std::string TrackKey::ToString() const {
  return std::string(ObjectCategoryName(category)) + " " + std::to_string(instance_id) + " " + keypoint;
}

std::vector<Track> BuildTracksFromIdentity(const Session& session, double sigma_px, double occluded_sigma_scale,
                                           std::vector<Issue>* warnings, int* num_without_identity) {
  std::map<TrackKey, Track> tracks;
  int without_identity = 0;
  if (session.annotations) {
    const Annotations& a = *session.annotations;
    for (const KeypointAnnotation& an : a.annotations) {
      const KeypointCategory* category = a.FindCategory(an.category_id);
      // LoadSession refuses an unknown category id or name.
      if (category == nullptr || !category->object()) continue;
      const ObjectCategory object = *category->object();
      if (!an.instance_id) {
        ++without_identity;
        continue;
      }
      const size_t n = std::min(an.keypoints.size(), category->keypoint_names.size());
      for (size_t k = 0; k < n; ++k) {
        const Keypoint& kp = an.keypoints[k];
        const std::string& name = category->keypoint_names[k];
        const bool usable = kp.visibility == 2 || (kp.visibility == 1 && occluded_sigma_scale > 0);
        if (!usable || IsRimKeypoint(object, name)) continue;
        const double sigma = kp.visibility == 2 ? sigma_px : sigma_px * occluded_sigma_scale;
        TrackKey key{object, *an.instance_id, name};
        Track& track = tracks[key];
        track.key = key;
        const bool duplicate = std::any_of(track.observations.begin(), track.observations.end(),
                                           [&](const TrackObservation& o) { return o.view_id == an.view_id; });
        if (duplicate) {
          if (warnings) {
            warnings->push_back(Issue{
                kAnnotationsFileName, "annotation " + std::to_string(an.id), "",
                "second detection of " + key.ToString() + " in view " + std::to_string(an.view_id) + "; ignored"});
          }
          continue;
        }
        track.observations.push_back(
            TrackObservation{an.view_id, Eigen::Vector2d(kp.x, kp.y), sigma, an.id, kp.visibility == 1});
      }
    }
  }
  std::vector<Track> out;
  out.reserve(tracks.size());
  for (auto& [key, track] : tracks) {
    std::sort(track.observations.begin(), track.observations.end(),
              [](const TrackObservation& a, const TrackObservation& b) { return a.view_id < b.view_id; });
    out.push_back(std::move(track));
  }
  if (num_without_identity) *num_without_identity = without_identity;
  return out;
}

bool TriangulationOptions::IsValid(std::string* error) const {
  if (!(create_max_angle_error_deg > 0 && create_max_angle_error_deg < 90))
    *error = "create_max_angle_error_deg must be in (0, 90)";
  else if (!(complete_max_reproj_error_px > 0)) *error = "complete_max_reproj_error_px must be positive";
  else if (!(complete_max_reproj_error_sigma >= 0)) *error = "complete_max_reproj_error_sigma must be non-negative";
  else if (!(min_tri_angle_deg >= 0 && min_tri_angle_deg < 90)) *error = "min_tri_angle_deg must be in [0, 90)";
  else if (min_num_inliers < 2) *error = "min_num_inliers must be at least 2";
  else if (!(min_inlier_ratio >= 0 && min_inlier_ratio <= 1)) *error = "min_inlier_ratio must be in [0, 1]";
  else if (max_ransac_trials < 1) *error = "max_ransac_trials must be positive";
  else return true;
  return false;
}

std::string TriangulationStatusName(TriangulationStatus status) {
  switch (status) {
    case TriangulationStatus::kSuccess: return "success";
    case TriangulationStatus::kTooFewViews: return "too_few_views";
    case TriangulationStatus::kSmallAngle: return "small_triangulation_angle";
    case TriangulationStatus::kBehindCameras: return "behind_cameras";
    case TriangulationStatus::kTooFewInliers: return "too_few_inliers";
  }
  return "unknown";
}

std::optional<Eigen::Vector3d> TriangulateDlt(const std::vector<Pose>& cam_from_world,
                                              const std::vector<Eigen::Vector2d>& normalized) {
  const size_t n = cam_from_world.size();
  if (n < 2 || normalized.size() != n) return std::nullopt;
  // Condition: world = mean + scale * conditioned, with the camera centres
  // centred and of unit RMS distance.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> centres(n);
  for (size_t i = 0; i < n; ++i) {
    centres[i] = -(cam_from_world[i].rotation.conjugate() * cam_from_world[i].translation);
    mean += centres[i];
  }
  mean /= static_cast<double>(n);
  double ms = 0;
  for (const auto& c : centres) ms += (c - mean).squaredNorm();
  const double scale = std::max(std::sqrt(ms / n), 1e-12);
  // The null vector of the 2n x 4 system A h = 0 is the eigenvector of the
  // smallest eigenvalue of A^T A: a fixed-size 4x4 problem instead of an SVD
  // of A (RANSAC calls this for every hypothesis). Squaring the condition
  // number costs nothing that matters after the conditioning above.
  Eigen::Matrix4d ata = Eigen::Matrix4d::Zero();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Matrix3d R = cam_from_world[i].rotation.toRotationMatrix();
    Eigen::Matrix<double, 3, 4> P;
    P.leftCols<3>() = R;
    P.col(3) = (R * mean + cam_from_world[i].translation) / scale;
    for (int axis = 0; axis < 2; ++axis) {
      Eigen::RowVector4d row = normalized[i](axis) * P.row(2) - P.row(axis);
      // Equal weight per view regardless of its distance.
      const double norm = row.norm();
      if (norm > 0) row /= norm;
      ata.noalias() += row.transpose() * row;
    }
  }
  if (!ata.allFinite()) return std::nullopt;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(ata);
  if (eig.info() != Eigen::Success) return std::nullopt;
  const Eigen::Vector4d h = eig.eigenvectors().col(0);
  if (!(std::abs(h(3)) > 1e-12 * h.head<3>().norm())) return std::nullopt;
  const Eigen::Vector3d point = mean + scale * h.head<3>() / h(3);
  if (!point.allFinite()) return std::nullopt;
  return point;
}

double TriangulationAngle(const Eigen::Vector3d& centre1, const Eigen::Vector3d& centre2,
                          const Eigen::Vector3d& point) {
  const Eigen::Vector3d a = centre1 - point, b = centre2 - point;
  // atan2 of |a x b| and a.b is accurate for small angles, unlike acos.
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

namespace {

struct PreparedObservation {
  bool usable = false;
  Pose cam_from_world;
  Eigen::Vector3d centre;
  Eigen::Vector2d normalized;
  Eigen::Vector3d ray_world;  // unit
};

bool InFront(const PreparedObservation& o, const Eigen::Vector3d& point) { return (o.cam_from_world * point).z() > 0; }

double AngularError(const PreparedObservation& o, const Eigen::Vector3d& point) {
  const Eigen::Vector3d v = point - o.centre;
  return std::atan2(o.ray_world.cross(v).norm(), o.ray_world.dot(v));
}

double ReprojectionError(const TriangulationObservation& obs, const PreparedObservation& o,
                         const Eigen::Vector3d& point) {
  const auto px = ProjectCamPoint(*obs.camera, o.cam_from_world * point);
  if (!px) return -1.0;
  const double e = (*px - obs.pixel).norm();
  return std::isfinite(e) ? e : -1.0;
}

// The completion threshold of one observation at `point`: the fixed one,
// or widened to `sigmas` standard deviations of the predicted error along
// its worst direction (pixel noise + pose covariance through the
// projection; the pose perturbation is the session's: world-frame rotation
// dtheta about the camera, camera centre C additive).
double CompletionThreshold(const TriangulationObservation& obs, const PreparedObservation& o,
                           const Eigen::Vector3d& point, const TriangulationOptions& options) {
  const double fixed = options.complete_max_reproj_error_px;
  if (!(options.complete_max_reproj_error_sigma > 0) || !obs.pose_covariance || !(obs.sigma_px > 0)) return fixed;
  const Eigen::Vector3d xc = o.cam_from_world * point;
  if (!(xc.z() > 0)) return fixed;
  Eigen::Matrix<double, 2, 3> projection;
  projection << obs.camera->fx / xc.z(), 0, -obs.camera->fx * xc.x() / (xc.z() * xc.z()), 0, obs.camera->fy / xc.z(),
      -obs.camera->fy * xc.y() / (xc.z() * xc.z());
  const Eigen::Matrix3d r_cw = o.cam_from_world.rotation.toRotationMatrix();
  const Eigen::Vector3d d = point - o.centre;
  Eigen::Matrix<double, 2, 6> j;
  j.leftCols<3>() = projection * r_cw * Skew(d);
  j.rightCols<3>() = -projection * r_cw;
  Eigen::Matrix2d cov = j * *obs.pose_covariance * j.transpose();
  cov.diagonal().array() += obs.sigma_px * obs.sigma_px;
  const double largest = Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(cov, Eigen::EigenvaluesOnly).eigenvalues()(1);
  const double widened = options.complete_max_reproj_error_sigma * std::sqrt(std::max(largest, 0.0));
  return std::isfinite(widened) ? std::max(fixed, widened) : fixed;
}

std::optional<Eigen::Vector3d> Dlt(const std::vector<PreparedObservation>& prepared, const std::vector<int>& subset) {
  std::vector<Pose> poses;
  std::vector<Eigen::Vector2d> normalized;
  for (int i : subset) {
    poses.push_back(prepared[i].cam_from_world);
    normalized.push_back(prepared[i].normalized);
  }
  return TriangulateDlt(poses, normalized);
}

double MaxPairAngle(const std::vector<PreparedObservation>& prepared, const std::vector<int>& subset,
                    const Eigen::Vector3d& point) {
  double best = 0;
  for (size_t a = 0; a < subset.size(); ++a) {
    for (size_t b = a + 1; b < subset.size(); ++b) {
      best = std::max(best, TriangulationAngle(prepared[subset[a]].centre, prepared[subset[b]].centre, point));
    }
  }
  return best;
}

}  // namespace

TriangulationResult TriangulateRobust(const std::vector<TriangulationObservation>& observations,
                                      const TriangulationOptions& options, uint64_t seed) {
  TriangulationResult result;
  const int n = static_cast<int>(observations.size());
  result.residuals_px.assign(n, -1.0);
  std::vector<PreparedObservation> prepared(n);
  std::vector<int> usable;
  for (int i = 0; i < n; ++i) {
    const TriangulationObservation& obs = observations[i];
    PreparedObservation& p = prepared[i];
    p.cam_from_world = obs.world_from_cam.Inverse();
    p.centre = obs.world_from_cam.translation;
    const auto normalized = UnprojectToNormalized(*obs.camera, obs.pixel);
    if (!normalized || !p.centre.allFinite()) continue;
    p.normalized = *normalized;
    p.ray_world = (obs.world_from_cam.rotation * Eigen::Vector3d(p.normalized.x(), p.normalized.y(), 1.0)).normalized();
    p.usable = p.ray_world.allFinite();
    if (p.usable) usable.push_back(i);
  }
  if (usable.size() < 2) {
    result.status = TriangulationStatus::kTooFewViews;
    result.message = std::to_string(usable.size()) + " usable observation(s); two views are needed";
    return result;
  }

  // Candidate pairs: all of them when few, else seeded random ones.
  const int m = static_cast<int>(usable.size());
  std::vector<std::pair<int, int>> pairs;
  const int64_t num_pairs = static_cast<int64_t>(m) * (m - 1) / 2;
  if (num_pairs <= options.max_ransac_trials) {
    for (int a = 0; a < m; ++a)
      for (int b = a + 1; b < m; ++b) pairs.emplace_back(usable[a], usable[b]);
  } else {
    Rng rng(seed, 0);
    for (int t = 0; t < options.max_ransac_trials; ++t) {
      const int a = static_cast<int>(rng.UniformInt(m));
      int b = static_cast<int>(rng.UniformInt(m - 1));
      if (b >= a) ++b;
      pairs.emplace_back(usable[std::min(a, b)], usable[std::max(a, b)]);
    }
  }

  const double create_thr = options.create_max_angle_error_deg * kRadiansPerDegree;
  const double min_angle = options.min_tri_angle_deg * kRadiansPerDegree;
  int best_count = 0;
  double best_score = 0;
  Eigen::Vector3d best_point = Eigen::Vector3d::Zero();
  int num_small_angle = 0, num_behind = 0;
  for (const auto& [i, j] : pairs) {
    ++result.num_trials;
    const auto point = Dlt(prepared, {i, j});
    if (!point) {
      ++num_small_angle;  // parallel rays: the solution is at infinity
      continue;
    }
    if (TriangulationAngle(prepared[i].centre, prepared[j].centre, *point) < min_angle) {
      ++num_small_angle;
      continue;
    }
    if (!InFront(prepared[i], *point) || !InFront(prepared[j], *point)) {
      ++num_behind;
      continue;
    }
    // MSAC score: inliers count, ties broken by the truncated error sum.
    int count = 0;
    double score = 0;
    for (int k : usable) {
      const double e = AngularError(prepared[k], *point);
      const bool inlier = e <= create_thr && InFront(prepared[k], *point);
      if (inlier) ++count;
      score += inlier ? e : create_thr;
    }
    if (count > best_count || (count == best_count && score < best_score)) {
      best_count = count;
      best_score = score;
      best_point = *point;
    }
  }
  if (best_count == 0) {
    if (num_behind > 0) {
      result.status = TriangulationStatus::kBehindCameras;
      result.message = "every candidate point lies behind a camera (" + std::to_string(num_behind) + " of " +
                       std::to_string(result.num_trials) + " view pairs)";
    } else {
      result.status = TriangulationStatus::kSmallAngle;
      result.message = "no view pair reaches the minimum triangulation angle of " +
                       std::to_string(options.min_tri_angle_deg) + " degrees (baseline too small)";
    }
    return result;
  }

  // Refit on the creation inliers, then complete with the reprojection
  // threshold and refit again until the inlier set settles.
  std::vector<int> inliers;
  for (int k : usable) {
    if (AngularError(prepared[k], best_point) <= create_thr && InFront(prepared[k], best_point)) inliers.push_back(k);
  }
  Eigen::Vector3d point = best_point;
  if (inliers.size() >= 2) {
    if (const auto refit = Dlt(prepared, inliers)) point = *refit;
  }
  for (int iteration = 0; iteration < 4; ++iteration) {
    std::vector<int> next;
    for (int k : usable) {
      const double e = ReprojectionError(observations[k], prepared[k], point);
      if (e >= 0 && e <= CompletionThreshold(observations[k], prepared[k], point, options)) next.push_back(k);
    }
    const bool settled = next == inliers;
    inliers = std::move(next);
    if (settled || inliers.size() < 2) break;
    const auto refit = Dlt(prepared, inliers);
    if (!refit) break;
    point = *refit;
  }
  // Final residuals and inliers at the final point.
  inliers.clear();
  result.thresholds_px.assign(n, options.complete_max_reproj_error_px);
  for (int k = 0; k < n; ++k) {
    if (!prepared[k].usable) continue;
    result.residuals_px[k] = ReprojectionError(observations[k], prepared[k], point);
    result.thresholds_px[k] = CompletionThreshold(observations[k], prepared[k], point, options);
    if (result.residuals_px[k] >= 0 && result.residuals_px[k] <= result.thresholds_px[k]) inliers.push_back(k);
  }
  result.point_world = point;
  result.inliers = inliers;
  const int required =
      std::max(options.min_num_inliers, static_cast<int>(std::ceil(options.min_inlier_ratio * n - 1e-9)));
  if (static_cast<int>(inliers.size()) < required) {
    result.status = TriangulationStatus::kTooFewInliers;
    result.message = std::to_string(inliers.size()) + " of " + std::to_string(n) +
                     " observations agree within their completion threshold (at least " +
                     std::to_string(options.complete_max_reproj_error_px) + " px); " + std::to_string(required) +
                     " needed";
    return result;
  }
  result.triangulation_angle_deg = MaxPairAngle(prepared, inliers, point) / kRadiansPerDegree;
  if (result.triangulation_angle_deg < options.min_tri_angle_deg) {
    result.status = TriangulationStatus::kSmallAngle;
    result.message = "triangulation angle " + std::to_string(result.triangulation_angle_deg) +
                     " degrees is below the minimum of " + std::to_string(options.min_tri_angle_deg);
    return result;
  }
  result.status = TriangulationStatus::kSuccess;
  return result;
}

}  // namespace seereach
