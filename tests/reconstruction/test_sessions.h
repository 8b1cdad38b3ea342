#pragma once
// Noisy synthetic sessions for the reconstruction tests: seeded pixel
// noise, pose noise drawn from the recorded pose covariance, and outlier
// detections, with the ground truth kept for assertions.

#include <cmath>
#include <map>
#include <set>
#include <utility>

#include <Eigen/Geometry>

#include "core/camera_model.h"
#include "core/rng.h"
#include "core/synthetic.h"
#include "reconstruction/evaluation.h"
#include "reconstruction/triangulation.h"

namespace seereach::testing {

struct NoisySession {
  SyntheticSession truth;  // exact poses and projections
  Session session;         // what the pipeline sees
  // (annotation id, keypoint index) of each detection replaced by an outlier.
  std::set<std::pair<int64_t, int>> outliers;
};

inline Eigen::Quaterniond ExpRotation(const Eigen::Vector3d& w) {
  const double a = w.norm();
  return a > 0 ? Eigen::Quaterniond(Eigen::AngleAxisd(a, w / a)) : Eigen::Quaterniond::Identity();
}

inline NoisySession MakeNoisySession(const SyntheticSessionOptions& options, double sigma_px, bool pose_noise,
                                     double outlier_rate, uint64_t seed) {
  NoisySession out;
  out.truth = MakeSyntheticSession(options);
  out.session = out.truth.session;
  Rng rng(seed, 1);
  if (pose_noise) {
    for (View& v : out.session.views) {
      const Matrix6d& cov = *v.pose_covariance;
      // One draw per statement, in the order GCC gives the expressions
      // they replace (core/rng.h), so every compiler tests the same noise.
      Eigen::Vector3d dtheta, dc;
      for (int i = 2; i >= 0; --i) dtheta[i] = std::sqrt(cov(i, i)) * rng.Normal();
      for (int i = 2; i >= 0; --i) dc[i] = std::sqrt(cov(3 + i, 3 + i)) * rng.Normal();
      v.world_from_cam.rotation = (ExpRotation(dtheta) * v.world_from_cam.rotation).normalized();
      v.world_from_cam.translation += dc;
    }
  }
  const Camera& cam = out.session.cameras.front();
  for (KeypointAnnotation& an : out.session.annotations->annotations) {
    for (size_t k = 0; k < an.keypoints.size(); ++k) {
      Keypoint& kp = an.keypoints[k];
      if (kp.visibility != 2) continue;
      if (outlier_rate > 0 && rng.Bernoulli(outlier_rate)) {
        // Anywhere in the image, but clearly away from the true detection.
        double x, y;
        do {
          x = rng.Uniform(0, cam.width - 1);
          y = rng.Uniform(0, cam.height - 1);
        } while (std::hypot(x - kp.x, y - kp.y) < 25.0);
        kp.x = x;
        kp.y = y;
        out.outliers.emplace(an.id, static_cast<int>(k));
      } else {
        kp.x += sigma_px * rng.Normal();
        kp.y += sigma_px * rng.Normal();
      }
    }
  }
  return out;
}

// The true 3D point of a point track.
inline Eigen::Vector3d TruePoint(const SyntheticSession& s, const TrackKey& key) {
  if (key.category == ObjectCategory::kBunch) {
    for (const auto& b : s.bunches) {
      if (b.instance_id != key.instance_id) continue;
      if (key.keypoint == "cut_point") return b.cut_point;
      if (key.keypoint == "peduncle_top") return b.peduncle_top;
      return b.centre;
    }
  }
  for (const auto& l : s.leaves) {
    if (l.instance_id != key.instance_id) continue;
    const auto& names = LeafKeypointNames();
    const size_t i = std::find(names.begin(), names.end(), key.keypoint) - names.begin();
    return i == 0 ? l.centre : l.rim[i - 1];
  }
  return Eigen::Vector3d::Constant(1e9);
}

inline ReconstructionTruth TruthOf(const SyntheticSession& s) {
  ReconstructionTruth t;
  for (const auto& b : s.bunches) t.bunches.push_back(TruthBunch{b.instance_id, b.cut_point, b.centre, b.radius_m});
  for (const auto& l : s.leaves) t.leaves.push_back(TruthLeaf{l.instance_id, l.centre, l.normal, l.radius_m});
  return t;
}

}  // namespace seereach::testing

namespace seereach::testing {

// Fisher information of the measurement model, built independently of
// the library (central differences of the projection): parameters are
// every point (3 each) then every free pose (6 each: world-frame left
// rotation perturbation, camera centre), at the given values. Pose priors
// add their inverse covariance.
struct FisherObservation {
  int point = 0;
  int view = 0;
  double sigma_px = 1.0;
};

inline Eigen::Vector2d ProjectPerturbed(const Camera& camera, const Pose& world_from_cam, const Eigen::Vector3d& point,
                                        const Eigen::Matrix<double, 6, 1>& delta) {
  Pose p = world_from_cam;
  p.rotation = (ExpRotation(delta.head<3>()) * p.rotation).normalized();
  p.translation += delta.tail<3>();
  return *ProjectWorldPoint(camera, p, point);
}

inline Eigen::MatrixXd FisherInformation(const Camera& camera, const std::vector<Pose>& poses,
                                         const std::vector<std::optional<Matrix6d>>& pose_covariance,
                                         const std::vector<Eigen::Vector3d>& points,
                                         const std::vector<FisherObservation>& observations) {
  const int np = static_cast<int>(points.size());
  std::vector<int> pose_col(poses.size(), -1);
  int n = 3 * np;
  for (size_t v = 0; v < poses.size(); ++v) {
    if (pose_covariance[v]) {
      pose_col[v] = n;
      n += 6;
    }
  }
  Eigen::MatrixXd info = Eigen::MatrixXd::Zero(n, n);
  const double h = 1e-6;
  for (const FisherObservation& o : observations) {
    Eigen::MatrixXd j = Eigen::MatrixXd::Zero(2, n);
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d plus = points[o.point], minus = points[o.point];
      plus(k) += h;
      minus(k) -= h;
      const Eigen::Matrix<double, 6, 1> zero = Eigen::Matrix<double, 6, 1>::Zero();
      j.col(3 * o.point + k) =
          (ProjectPerturbed(camera, poses[o.view], plus, zero) - ProjectPerturbed(camera, poses[o.view], minus, zero)) /
          (2 * h);
    }
    if (pose_col[o.view] >= 0) {
      for (int k = 0; k < 6; ++k) {
        Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
        d(k) = h;
        j.col(pose_col[o.view] + k) = (ProjectPerturbed(camera, poses[o.view], points[o.point], d) -
                                       ProjectPerturbed(camera, poses[o.view], points[o.point], -d)) /
                                      (2 * h);
      }
    }
    info += j.transpose() * j / (o.sigma_px * o.sigma_px);
  }
  for (size_t v = 0; v < poses.size(); ++v) {
    if (pose_col[v] >= 0) info.block<6, 6>(pose_col[v], pose_col[v]) += pose_covariance[v]->inverse();
  }
  return info;
}

}  // namespace seereach::testing
