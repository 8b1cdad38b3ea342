#include "reconstruction/cramer_rao.h"

#include <cmath>
#include <vector>

#include "core/camera_model.h"
#include "core/error.h"
#include "reconstruction/bundle_adjustment.h"

namespace seereach {

bool CramerRaoOptions::IsValid(std::string* error) const {
  if (!(sigma_px > 0 && std::isfinite(sigma_px))) {
    *error = "sigma_px must be positive and finite";
    return false;
  }
  return covariance.IsValid(error);
}

CramerRaoResult ComputeCramerRaoBound(const Session& session, const Reconstruction& recon,
                                      const std::map<int64_t, Pose>& true_world_from_cam,
                                      const std::map<TrackKey, Eigen::Vector3d>& true_points_world,
                                      const CramerRaoOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("Cramér–Rao bound: " + error);
  const std::string truth_file =
      session.ground_truth ? (session.root / *session.ground_truth).string() : session.root.string();

  BAProblem problem;
  std::map<int64_t, int> view_index;
  for (const View& v : session.views) {
    const Camera* camera = session.FindCamera(v.camera_id);
    const auto pose = true_world_from_cam.find(v.id);
    if (camera == nullptr || pose == true_world_from_cam.end()) continue;
    view_index[v.id] = static_cast<int>(problem.views.size());
    problem.views.push_back(BAView{camera, pose->second, v.pose_covariance});
  }

  CramerRaoResult result;
  std::vector<TrackKey> keys;
  std::vector<Issue> issues;
  for (const TrackRecord& t : recon.tracks) {
    const auto truth = true_points_world.find(t.key);
    const Eigen::Vector3d point = truth != true_points_world.end() ? truth->second : t.point_world;
    result.num_points_at_truth += truth != true_points_world.end();
    const int p = static_cast<int>(problem.points.size());
    problem.points.push_back(point);
    keys.push_back(t.key);
    for (int64_t view_id : t.view_ids) {
      const auto v = view_index.find(view_id);
      if (v == view_index.end()) {
        issues.push_back(Issue{truth_file, "view " + std::to_string(view_id), "",
                               "track " + t.key.ToString() + " uses this view, which has no true pose or camera"});
        continue;
      }
      const BAView& view = problem.views[v->second];
      // The residual's value does not enter the information; the true
      // projection keeps the problem at the truth in every sense.
      const auto pixel = ProjectWorldPoint(*view.camera, view.world_from_cam, point);
      problem.observations.push_back(
          BAObservation{p, v->second, pixel.value_or(Eigen::Vector2d::Zero()), options.sigma_px});
    }
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  result.num_points = static_cast<int>(problem.points.size());
  result.num_observations = static_cast<int>(problem.observations.size());
  if (problem.points.empty()) {
    result.message = "the reconstruction has no triangulated tracks";
    return result;
  }

  BundleAdjustmentOptions model;
  model.loss = RobustLoss::kNone;  // Fisher information of the Gaussian model: J^T J
  BundleAdjuster adjuster(std::move(problem), model);
  for (size_t v = 0; v < adjuster.input().views.size(); ++v)
    result.num_free_poses += adjuster.PoseIsFree(static_cast<int>(v));
  const CovarianceResult inverse = ComputeCovariances(&adjuster, {}, options.covariance);
  result.method = inverse.method;
  if (!inverse.success) {
    result.message = "the Fisher information could not be inverted: " + inverse.message;
    return result;
  }
  for (size_t p = 0; p < keys.size(); ++p) {
    if (inverse.points[p] && inverse.points[p]->allFinite()) result.point_bounds[keys[p]] = *inverse.points[p];
  }
  result.success = true;
  if (inverse.rank_deficient) result.message = "rank deficient: pseudo-inverse (the bound is of the observable part)";
  return result;
}

}  // namespace seereach
