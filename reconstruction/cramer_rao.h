#pragma once
// The Cramér–Rao bound of the keypoint reconstruction, for sessions whose
// true geometry is known (the simulator's ground truth).
//
// The measurement model is the bundle adjustment's: every inlier detection
// of a track is its true projection plus isotropic Gaussian pixel noise of
// `sigma_px`, and every free pose has a Gaussian prior with the session's
// pose covariance about the true pose. The bound is the inverse of the
// Fisher information of that model at the true values, marginalised over
// the poses (a Bayesian bound: the pose priors are the prior information),
// so a point's 3x3 block is the smallest error covariance any unbiased
// estimator from the same detections, cameras and pose priors can reach.
//
// The information is exactly the Gauss–Newton information of the bundle
// adjustment with no robust loss, evaluated at the truth instead of at the
// estimate; its inverse blocks come from ComputeCovariances (covariance.h),
// which is tested against the dense inverse of a numerically differentiated
// Fisher information.
//
// Which detections: the ones the reconstruction used (each track's inlier
// views), since the bound is of the estimate it is compared with. Where a
// point has no true position (the simulator records cut points, not every
// keypoint), the information is evaluated at the reconstructed position;
// the Fisher information depends on a point's position only through the
// projection Jacobians, which barely change over millimetres.

#include <cstdint>
#include <map>
#include <string>

#include <Eigen/Core>

#include "core/session.h"
#include "reconstruction/covariance.h"
#include "reconstruction/reconstruction_io.h"
#include "reconstruction/triangulation.h"

namespace seereach {

struct CramerRaoOptions {
  // Detection noise of the measurement model, per axis, every keypoint
  // (visible or occluded: the simulator draws the same noise for both).
  double sigma_px = 1.0;
  CovarianceOptions covariance;

  bool IsValid(std::string* error) const;
};

struct CramerRaoResult {
  bool success = false;
  std::string message;  // why not, when !success
  std::string method;   // CovarianceResult::method
  int num_points = 0;
  int num_points_at_truth = 0;  // evaluated at a true position (the rest at the estimate)
  int num_observations = 0;
  int num_free_poses = 0;
  // Per track with a finite bound: the 3x3 bound on its error covariance, m^2.
  std::map<TrackKey, Eigen::Matrix3d> point_bounds;
};

// Throws InputError naming the view when a view the reconstruction uses has
// no true pose or no camera.
CramerRaoResult ComputeCramerRaoBound(const Session& session, const Reconstruction& reconstruction,
                                      const std::map<int64_t, Pose>& true_world_from_cam,
                                      const std::map<TrackKey, Eigen::Vector3d>& true_points_world,
                                      const CramerRaoOptions& options);

}  // namespace seereach
