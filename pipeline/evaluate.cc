#include "pipeline/evaluate.h"

#include <cstdio>
#include <limits>
#include <map>
#include <set>
#include <tuple>

#include "core/json.h"
#include "core/pose_json.h"
#include "reconstruction/cramer_rao.h"

namespace seereach {
double MeasurementSigmaPx(const Session& session, double fallback_sigma_px) {
  const Json& p = session.provenance;
  if (p.is_object() && p.value("source", "") == "sim" && p.contains("noise") && p["noise"].is_object()) {
    const Json& sigma = p["noise"].value("keypoint_sigma_px", Json());
    if (sigma.is_number()) return sigma.get<double>();
  }
  return fallback_sigma_px;
}

std::map<int64_t, Eigen::Matrix3d> CutPointCramerRaoBounds(const Session& session, const Reconstruction& recon,
                                                           const ReconstructionTruth& truth, double sigma_px,
                                                           std::string* note) {
  std::map<int64_t, Eigen::Matrix3d> out;
  if (truth.world_from_cam.empty()) {
    *note = "the ground truth has no true poses";
    return out;
  }
  if (!(sigma_px > 0)) {
    *note = "noise-free detections (sigma_px 0): the bound is zero";
    return out;
  }
  std::map<TrackKey, Eigen::Vector3d> true_points;
  for (const TruthBunch& b : truth.bunches)
    true_points[TrackKey{ObjectCategory::kBunch, b.instance_id, "cut_point"}] = b.cut_point;
  CramerRaoOptions options;
  options.sigma_px = sigma_px;
  const CramerRaoResult bound = ComputeCramerRaoBound(session, recon, truth.world_from_cam, true_points, options);
  if (!bound.success) {
    *note = bound.message;
    return out;
  }
  for (const TruthBunch& b : truth.bunches) {
    const auto it = bound.point_bounds.find(TrackKey{ObjectCategory::kBunch, b.instance_id, "cut_point"});
    if (it != bound.point_bounds.end()) out[b.instance_id] = it->second;
  }
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "Fisher information at the true poses and cut points, sigma %.3g px, %d free poses marginalised, "
                "%d of %d points at the truth",
                sigma_px, bound.num_free_poses, bound.num_points_at_truth, bound.num_points);
  *note = buf;
  if (!bound.message.empty()) *note += "; " + bound.message;
  return out;
}

Json ColmapPointMapping::ToJson() const {
  return Json{{"num_points3d", num_points3d},
              {"num_points_mapped", num_points_mapped},
              {"num_points_duplicate", num_points_duplicate},
              {"num_points_unidentified", num_points_unidentified},
              {"mean_track_purity", mean_track_purity},
              {"num_cut_points", num_cut_points}};
}

Reconstruction ReconstructionFromColmapPoints(const std::vector<ColmapPoint3D>& points, const ColmapKeypointMap& map,
                                              const std::string& points_file, ColmapPointMapping* mapping) {
  using Identity = std::tuple<ObjectCategory, int64_t, std::string>;  // category, instance, keypoint
  std::map<int64_t, const ColmapKeypointMapImage*> images;
  for (const ColmapKeypointMapImage& image : map.images) images[image.image_id] = &image;

  ColmapPointMapping m;
  m.num_points3d = static_cast<int>(points.size());
  // Best point per identity: (votes, -error, -id) compared lexicographically.
  struct Candidate {
    int votes = 0;
    double error_px = 0;
    int64_t id = 0;
    Eigen::Vector3d xyz;
  };
  std::map<Identity, Candidate> best;
  double purity_sum = 0;
  std::vector<Issue> issues;
  for (const ColmapPoint3D& p : points) {
    std::map<Identity, int> votes;
    for (const auto& [image_id, idx] : p.track) {
      const auto it = images.find(image_id);
      if (it == images.end() || idx < 0 || static_cast<size_t>(idx) >= it->second->keypoints.size()) {
        issues.push_back(Issue{points_file,
                               p.line > 0 ? "line " + std::to_string(p.line) : "point " + std::to_string(p.id), "",
                               "track element (" + std::to_string(image_id) + ", " + std::to_string(idx) +
                                   ") is not in the keypoint map; was the model made from this export?"});
        continue;
      }
      const ColmapKeypointRef& ref = it->second->keypoints[idx];
      if (ref.category && ref.instance_id) ++votes[Identity{*ref.category, *ref.instance_id, ref.keypoint}];
    }
    if (votes.empty()) {
      ++m.num_points_unidentified;
      continue;
    }
    // std::map iterates identities in increasing order, so ties keep the smallest.
    auto majority = votes.begin();
    for (auto it = votes.begin(); it != votes.end(); ++it) {
      if (it->second > majority->second) majority = it;
    }
    ++m.num_points_mapped;
    purity_sum += static_cast<double>(majority->second) / p.track.size();
    const Candidate c{majority->second, p.error_px, p.id, p.xyz};
    auto [slot, inserted] = best.emplace(majority->first, c);
    if (!inserted) {
      ++m.num_points_duplicate;
      const Candidate& old = slot->second;
      if (std::tie(c.votes, old.error_px, old.id) > std::tie(old.votes, c.error_px, c.id)) slot->second = c;
    }
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  m.mean_track_purity = m.num_points_mapped > 0 ? purity_sum / m.num_points_mapped : 0.0;

  Reconstruction recon;
  recon.session_id = map.session_id;
  for (const auto& [identity, candidate] : best) {
    const auto& [category, instance, keypoint] = identity;
    if (category != ObjectCategory::kBunch || keypoint != "cut_point") continue;
    BunchGeometry bunch;
    bunch.instance_id = instance;
    bunch.cut_point = candidate.xyz;
    const auto centre = best.find(Identity{ObjectCategory::kBunch, instance, "centre"});
    if (centre != best.end()) bunch.centre = centre->second.xyz;
    recon.bunches.push_back(bunch);
    ++m.num_cut_points;
  }
  if (mapping != nullptr) *mapping = m;
  return recon;
}

Json EvaluationJson(const EvaluationReport& report) {
  Json j = report.ToJson();
  j["bunch_ids"] = report.bunch_ids;
  return j;
}

Json ColmapEvaluation::ToJson() const {
  Json j = EvaluationJson(report);
  j["source"] = "colmap";
  j["colmap_mapping"] = mapping.ToJson();
  return j;
}

std::string ColmapEvaluation::ToText() const {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "COLMAP points: %d, mapped to an annotation identity %d (mean track purity %.3f), "
                "duplicates %d, without identity %d\n"
                "bunches with a cut point %d/%d\n"
                "cut point error: median %.2f mm, p95 %.2f mm, RMSE %.2f mm\n",
                mapping.num_points3d, mapping.num_points_mapped, mapping.mean_track_purity,
                mapping.num_points_duplicate, mapping.num_points_unidentified, report.num_bunches_found,
                report.num_bunches_truth, 1e3 * report.cut_point_median_m, 1e3 * report.cut_point_p95_m,
                1e3 * report.cut_point_rmse_m);
  return buf;
}

ColmapEvaluation EvaluateColmapModel(const std::filesystem::path& model_dir, const ColmapKeypointMap& map,
                                     const ReconstructionTruth& truth) {
  const std::vector<ColmapPoint3D> points = ReadColmapPoints3D(model_dir);
  const std::filesystem::path text = model_dir / kColmapPoints3DFile;
  const std::string file =
      (std::filesystem::is_regular_file(text) ? text : model_dir / kColmapPoints3DBinaryFile).string();
  ColmapEvaluation evaluation;
  const Reconstruction recon = ReconstructionFromColmapPoints(points, map, file, &evaluation.mapping);
  evaluation.report = EvaluateReconstruction(recon, truth);
  return evaluation;
}

}  // namespace seereach
