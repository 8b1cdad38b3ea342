#include "reconstruction/reconstruction_io.h"

#include <cmath>
#include <map>
#include <set>

#include <Eigen/Eigenvalues>

#include "core/atomic_file.h"
#include "core/pose_json.h"

namespace fs = std::filesystem;

namespace seereach {

const TrackRecord* Reconstruction::FindTrack(const TrackKey& key) const {
  for (const auto& t : tracks)
    if (t.key == key) return &t;
  return nullptr;
}
const BunchGeometry* Reconstruction::FindBunch(int64_t instance_id) const {
  for (const auto& b : bunches)
    if (b.instance_id == instance_id) return &b;
  return nullptr;
}
const LeafDisk* Reconstruction::FindLeaf(int64_t instance_id) const {
  for (const auto& l : leaves)
    if (l.instance_id == instance_id) return &l;
  return nullptr;
}

const PixelNoiseCategory* PixelNoise::Find(const std::string& category) const {
  for (const auto& c : categories)
    if (c.category == category) return &c;
  return nullptr;
}

namespace {

Json PixelNoiseToJson(const PixelNoise& p) {
  Json categories = Json::object();
  for (const PixelNoiseCategory& c : p.categories) {
    categories[c.category] = Json{{"sigma_px", c.sigma_px},
                                  {"estimate_px", c.estimate_px ? Json(*c.estimate_px) : Json(nullptr)},
                                  {"num_observations", c.num_observations},
                                  {"reliable", c.reliable},
                                  {"source", c.source}};
  }
  return Json{{"method", p.method}, {"num_passes", p.num_passes}, {"categories", categories}};
}

PixelNoise PixelNoiseFromJson(const Json& j) {
  PixelNoise p;
  p.method = j.at("method").get<std::string>();
  p.num_passes = j.at("num_passes").get<int>();
  for (const char* name : {"bunch", "leaf", "occluded"}) {
    const auto it = j.at("categories").find(name);
    if (it == j.at("categories").end()) continue;
    PixelNoiseCategory c;
    c.category = name;
    c.sigma_px = it->at("sigma_px").get<double>();
    if (!it->at("estimate_px").is_null()) c.estimate_px = it->at("estimate_px").get<double>();
    c.num_observations = it->at("num_observations").get<int>();
    c.reliable = it->at("reliable").get<bool>();
    c.source = it->at("source").get<std::string>();
    p.categories.push_back(c);
  }
  return p;
}

template <typename Derived>
Json MatrixToJson(const Eigen::MatrixBase<Derived>& m) {
  Json out = Json::array();
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) out.push_back(m(r, c));
  return out;
}

template <typename Matrix>
Json OptionalMatrixToJson(const std::optional<Matrix>& m) {
  return m ? MatrixToJson(*m) : Json(nullptr);
}

template <int R, int C>
Eigen::Matrix<double, R, C> MatrixFromJson(const Json& j) {
  Eigen::Matrix<double, R, C> m;
  for (int r = 0; r < R; ++r)
    for (int c = 0; c < C; ++c) m(r, c) = j.at(r * C + c).get<double>();
  return m;
}

template <int R, int C>
std::optional<Eigen::Matrix<double, R, C>> OptionalMatrixFromJson(const Json& j) {
  if (j.is_null()) return std::nullopt;
  return MatrixFromJson<R, C>(j);
}

Json SummaryToJson(const BundleAdjustmentSummary& s) {
  return Json{{"initial_cost", s.initial_cost},
              {"final_cost", s.final_cost},
              {"num_iterations", s.num_iterations},
              {"termination", s.termination},
              {"message", s.message},
              {"usable", s.usable},
              {"num_points", s.num_points},
              {"num_free_poses", s.num_free_poses},
              {"num_fixed_poses", s.num_fixed_poses},
              {"num_observations", s.num_observations},
              {"num_problems", s.num_problems},
              {"linear_solver", s.linear_solver}};
}

BundleAdjustmentSummary SummaryFromJson(const Json& j) {
  BundleAdjustmentSummary s;
  s.initial_cost = j.at("initial_cost").get<double>();
  s.final_cost = j.at("final_cost").get<double>();
  s.num_iterations = j.at("num_iterations").get<int>();
  s.termination = j.at("termination").get<std::string>();
  s.message = j.at("message").get<std::string>();
  s.usable = j.at("usable").get<bool>();
  s.num_points = j.at("num_points").get<int>();
  s.num_free_poses = j.at("num_free_poses").get<int>();
  s.num_fixed_poses = j.at("num_fixed_poses").get<int>();
  s.num_observations = j.at("num_observations").get<int>();
  s.num_problems = j.at("num_problems").get<int>();
  s.linear_solver = j.at("linear_solver").get<std::string>();
  return s;
}

Json KeyToJson(const TrackKey& key) {
  return Json{{"category", key.category}, {"instance_id", key.instance_id}, {"keypoint", key.keypoint}};
}

TrackKey KeyFromJson(const Json& j) {
  return TrackKey{j.at("category").get<ObjectCategory>(), j.at("instance_id").get<int64_t>(),
                  j.at("keypoint").get<std::string>()};
}

Json DepthToJson(const std::optional<DepthEstimate>& d) {
  if (!d) return nullptr;
  Json j{{"centre_m", MatrixToJson(d->centre)},
         {"centre_covariance", MatrixToJson(d->centre_covariance)},
         {"radius_m", d->radius_m},
         {"radius_variance_m2", d->radius_variance_m2},
         {"num_points", d->num_points}};
  if (d->normal) j["normal"] = MatrixToJson(*d->normal);
  if (d->outline) {
    j["outline"] = Json{{"num_rays", d->outline->num_rays},
                        {"frame_x", MatrixToJson(d->outline->frame_x_world)},
                        {"angles_rad", d->outline->angle_rad},
                        {"radii_m", d->outline->radius_m}};
  }
  return j;
}

std::optional<DepthEstimate> DepthFromJson(const Json& j) {
  if (j.is_null()) return std::nullopt;
  DepthEstimate d;
  d.centre = MatrixFromJson<3, 1>(j.at("centre_m"));
  d.centre_covariance = MatrixFromJson<3, 3>(j.at("centre_covariance"));
  if (j.contains("normal")) d.normal = MatrixFromJson<3, 1>(j.at("normal"));
  d.radius_m = j.at("radius_m").get<double>();
  d.radius_variance_m2 = j.at("radius_variance_m2").get<double>();
  d.num_points = j.at("num_points").get<int>();
  if (j.contains("outline")) {
    const Json& o = j.at("outline");
    LeafOutline outline;
    outline.num_rays = o.at("num_rays").get<int>();
    outline.frame_x_world = MatrixFromJson<3, 1>(o.at("frame_x"));
    outline.angle_rad = o.at("angles_rad").get<std::vector<double>>();
    outline.radius_m = o.at("radii_m").get<std::vector<double>>();
    d.outline = std::move(outline);
  }
  return d;
}

}  // namespace

Json ReconstructionToJson(const Reconstruction& r) {
  Json bunches = Json::array();
  for (const BunchGeometry& b : r.bunches) {
    bunches.push_back(Json{{"instance_id", b.instance_id},
                           {"cut_point_m", MatrixToJson(b.cut_point)},
                           {"cut_point_covariance", OptionalMatrixToJson(b.cut_point_covariance)},
                           {"centre_m", MatrixToJson(b.centre)},
                           {"centre_covariance", OptionalMatrixToJson(b.centre_covariance)},
                           {"radius_m", b.radius_m},
                           {"radius_variance_m2", b.radius_variance_m2},
                           {"radius_num_views", b.radius_num_views},
                           {"flags", b.flags},
                           {"depth", DepthToJson(b.depth)}});
  }
  Json leaves = Json::array();
  for (const LeafDisk& l : r.leaves) {
    Json occlusions = Json::array();
    for (const LeafOcclusion& o : l.may_occlude) {
      Json occlusion{{"bunch_instance_id", o.bunch_instance_id}, {"view_ids", o.view_ids}};
      Json cross = Json::object();
      if (o.cross_covariance_cut_point) cross["leaf_centre_cut_point"] = MatrixToJson(*o.cross_covariance_cut_point);
      if (o.cross_covariance_centre) cross["leaf_centre_bunch_centre"] = MatrixToJson(*o.cross_covariance_centre);
      if (!cross.empty()) occlusion["cross_covariance"] = cross;
      occlusions.push_back(occlusion);
    }
    Json leaf{{"instance_id", l.instance_id},
              {"centre_m", MatrixToJson(l.centre)},
              {"normal", MatrixToJson(l.normal)},
              {"radius_m", l.radius_m},
              {"covariance", OptionalMatrixToJson(l.covariance)},
              {"may_occlude", occlusions},
              {"flags", l.flags},
              {"depth", DepthToJson(l.depth)}};
    if (l.covariance) {
      leaf["centre_covariance"] = MatrixToJson(l.covariance->block<3, 3>(0, 0));
      leaf["normal_covariance"] = MatrixToJson(l.covariance->block<3, 3>(3, 3));
      leaf["radius_variance_m2"] = (*l.covariance)(6, 6);
    } else {
      leaf["centre_covariance"] = nullptr;
      leaf["normal_covariance"] = nullptr;
      leaf["radius_variance_m2"] = nullptr;
    }
    leaves.push_back(leaf);
  }
  Json tracks = Json::array();
  for (const TrackRecord& t : r.tracks) {
    Json j = KeyToJson(t.key);
    j["point_m"] = MatrixToJson(t.point_world);
    j["covariance"] = OptionalMatrixToJson(t.covariance);
    j["view_ids"] = t.view_ids;
    j["residuals_px"] = t.residuals_px;
    j["outlier_view_ids"] = t.outlier_view_ids;
    j["triangulation_angle_deg"] = t.triangulation_angle_deg;
    j["rms_residual_px"] = t.rms_residual_px;
    j["flags"] = t.flags;
    tracks.push_back(j);
  }
  Json poses = Json::array();
  for (const PoseRecord& p : r.poses) {
    poses.push_back(Json{{"view_id", p.view_id},
                         {"world_from_cam", PoseToJson(p.world_from_cam)},
                         {"refined", p.refined},
                         {"covariance", OptionalMatrixToJson(p.covariance)}});
  }
  return Json{{"format", "seereach-reconstruction"},
              {"format_version", kReconstructionFormatVersion},
              {"session_id", r.session_id},
              {"sigma_px", r.sigma_px},
              {"pixel_noise", PixelNoiseToJson(r.pixel_noise)},
              {"bundle_adjustment", SummaryToJson(r.bundle_adjustment)},
              {"covariance", {{"method", r.covariance_method}, {"rank_deficient", r.covariance_rank_deficient}}},
              {"bunches", bunches},
              {"leaves", leaves},
              {"tracks", tracks},
              {"poses", poses}};
}

Json RejectsToJson(const Reconstruction& r) {
  Json tracks = Json::array();
  for (const TrackReject& t : r.track_rejects) {
    Json j = KeyToJson(t.key);
    j["reason"] = t.reason;
    j["message"] = t.message;
    j["view_ids"] = t.view_ids;
    tracks.push_back(j);
  }
  Json objects = Json::array();
  for (const ObjectReject& o : r.object_rejects) {
    objects.push_back(
        Json{{"category", o.category}, {"instance_id", o.instance_id}, {"reason", o.reason}, {"message", o.message}});
  }
  return Json{{"format", "seereach-reconstruction-rejects"},
              {"format_version", kReconstructionFormatVersion},
              {"session_id", r.session_id},
              {"tracks", tracks},
              {"objects", objects}};
}

std::string CheckCovarianceMatrix(const Eigen::MatrixXd& c) {
  if (!c.allFinite()) return "covariance has NaN or infinite entries";
  for (int i = 0; i < c.rows(); ++i) {
    if (c(i, i) < 0) {
      return "covariance has a negative variance (diagonal entry " + std::to_string(i) + " is " + Json(c(i, i)).dump() +
             ")";
    }
    if (c(i, i) > kMaxReconstructionVariance) {
      return "covariance has an absurd variance (diagonal entry " + std::to_string(i) + " is " + Json(c(i, i)).dump() +
             ", above " + Json(kMaxReconstructionVariance).dump() + ")";
    }
  }
  const double scale = c.cwiseAbs().maxCoeff();
  if (scale == 0) return "";
  if ((c - c.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale) return "covariance is not symmetric";
  const Eigen::MatrixXd sym = 0.5 * (c + c.transpose());
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(sym, Eigen::EigenvaluesOnly);
  const double min_eig = eig.eigenvalues().minCoeff();
  // Relative tolerance: covariances propagated through Jacobians (the leaf
  // normal's rank-2 block) carry rounding of that order.
  if (min_eig < -1e-9 * eig.eigenvalues().cwiseAbs().maxCoeff()) {
    return "covariance is not positive semi-definite (smallest eigenvalue " + Json(min_eig).dump() + ")";
  }
  return "";
}

std::vector<Issue> CheckReconstruction(const Reconstruction& r, const std::string& file) {
  std::vector<Issue> issues;
  auto add = [&](const std::string& item, const std::string& field, const std::string& message) {
    issues.push_back(Issue{file, item, field, message});
  };
  auto check_cov = [&](const std::string& item, const std::string& field, const Eigen::MatrixXd& c) {
    const std::string problem = CheckCovarianceMatrix(c);
    if (!problem.empty()) add(item, field, problem);
  };
  auto check_variance = [&](const std::string& item, const std::string& field, double v) {
    if (!(v >= 0 && v <= kMaxReconstructionVariance)) {
      add(item, field,
          "variance " + Json(v).dump() + " is outside [0, " + Json(kMaxReconstructionVariance).dump() + "]");
    }
  };
  auto check_depth = [&](const std::string& item, const std::string& field, const std::optional<DepthEstimate>& d) {
    if (!d) return;
    check_cov(item, field + "/centre_covariance", d->centre_covariance);
    check_variance(item, field + "/radius_variance_m2", d->radius_variance_m2);
    if (d->outline) {
      if (!d->normal) {
        add(item, field + "/outline", "an outline needs the depth estimate's normal");
      } else if (const std::string problem = CheckLeafOutline(*d->outline, *d->normal); !problem.empty()) {
        add(item, field + "/outline", problem);
      }
    }
  };
  std::set<int64_t> bunch_ids;
  std::map<int64_t, const BunchGeometry*> bunch_by_id;
  for (size_t i = 0; i < r.bunches.size(); ++i) {
    const BunchGeometry& b = r.bunches[i];
    const std::string item = "bunch " + std::to_string(b.instance_id);
    const std::string at = "/bunches/" + std::to_string(i);
    if (!bunch_ids.insert(b.instance_id).second) add(item, at + "/instance_id", "duplicate bunch instance id");
    bunch_by_id[b.instance_id] = &b;
    if (b.cut_point_covariance) check_cov(item, at + "/cut_point_covariance", *b.cut_point_covariance);
    if (b.centre_covariance) check_cov(item, at + "/centre_covariance", *b.centre_covariance);
    if (!(b.radius_m >= 0)) add(item, at + "/radius_m", "negative radius");
    check_variance(item, at + "/radius_variance_m2", b.radius_variance_m2);
    check_depth(item, at + "/depth", b.depth);
  }
  std::set<int64_t> leaf_ids;
  for (size_t i = 0; i < r.leaves.size(); ++i) {
    const LeafDisk& l = r.leaves[i];
    const std::string item = "leaf " + std::to_string(l.instance_id);
    const std::string at = "/leaves/" + std::to_string(i);
    if (!leaf_ids.insert(l.instance_id).second) add(item, at + "/instance_id", "duplicate leaf instance id");
    if (std::abs(l.normal.norm() - 1) > 1e-6) {
      add(item, at + "/normal", "normal is not a unit vector (length " + Json(l.normal.norm()).dump() + ")");
    }
    if (!(l.radius_m >= 0)) add(item, at + "/radius_m", "negative radius");
    if (l.covariance) check_cov(item, at + "/covariance", *l.covariance);
    check_depth(item, at + "/depth", l.depth);
    for (size_t k = 0; k < l.may_occlude.size(); ++k) {
      const LeafOcclusion& o = l.may_occlude[k];
      const std::string oat = at + "/may_occlude/" + std::to_string(k);
      const auto bunch = bunch_by_id.find(o.bunch_instance_id);
      if (bunch == bunch_by_id.end()) {
        add(item, oat + "/bunch_instance_id",
            "names bunch " + std::to_string(o.bunch_instance_id) + ", which is not in the reconstruction");
        continue;
      }
      // |Cov(p_i, b_j)| ≤ sqrt(Var p_i · Var b_j): a cross-covariance beyond
      // it cannot belong to these marginals.
      auto check_cross = [&](const std::optional<Eigen::Matrix3d>& cross, const std::optional<Eigen::Matrix3d>& point,
                             const char* name) {
        if (!cross) return;
        const std::string field = oat + "/cross_covariance/" + name;
        if (!l.covariance || !point) {
          add(item, field, "a cross-covariance without both marginal covariances");
          return;
        }
        // A negative marginal variance is reported on its own.
        if ((l.covariance->diagonal().head<3>().array() < 0).any() || (point->diagonal().array() < 0).any()) return;
        for (int a = 0; a < 3; ++a) {
          for (int b = 0; b < 3; ++b) {
            const double bound = std::sqrt((*l.covariance)(a, a) * (*point)(b, b));
            if (!(std::abs((*cross)(a, b)) <= bound * (1 + 1e-6) + 1e-300)) {
              add(item, field,
                  "entry (" + std::to_string(a) + ", " + std::to_string(b) + ") = " + Json((*cross)(a, b)).dump() +
                      " exceeds the bound sqrt(var leaf centre * var bunch point) = " + Json(bound).dump());
              return;
            }
          }
        }
      };
      check_cross(o.cross_covariance_cut_point, bunch->second->cut_point_covariance, "leaf_centre_cut_point");
      check_cross(o.cross_covariance_centre, bunch->second->centre_covariance, "leaf_centre_bunch_centre");
    }
  }
  for (size_t i = 0; i < r.tracks.size(); ++i) {
    const TrackRecord& t = r.tracks[i];
    const std::string item = "track " + t.key.ToString();
    const std::string at = "/tracks/" + std::to_string(i);
    if (t.covariance) check_cov(item, at + "/covariance", *t.covariance);
    if (t.residuals_px.size() != t.view_ids.size()) {
      add(item, at + "/residuals_px",
          std::to_string(t.residuals_px.size()) + " residuals for " + std::to_string(t.view_ids.size()) +
              " inlier views (one per view)");
    }
    if (!(t.rms_residual_px >= 0)) add(item, at + "/rms_residual_px", "negative RMS residual");
  }
  std::set<int64_t> pose_ids;
  for (size_t i = 0; i < r.poses.size(); ++i) {
    const PoseRecord& p = r.poses[i];
    const std::string item = "view " + std::to_string(p.view_id);
    const std::string at = "/poses/" + std::to_string(i);
    if (!pose_ids.insert(p.view_id).second) add(item, at + "/view_id", "duplicate pose view id");
    if (p.covariance) check_cov(item, at + "/covariance", *p.covariance);
  }
  if (!(r.sigma_px > 0)) add("", "/sigma_px", "sigma_px must be positive");
  for (const PixelNoiseCategory& c : r.pixel_noise.categories) {
    const std::string at = "/pixel_noise/categories/" + c.category;
    if (!(c.sigma_px > 0 && c.sigma_px < 1e4))
      add("", at + "/sigma_px", "not a pixel noise: " + Json(c.sigma_px).dump());
    if (c.estimate_px && !(*c.estimate_px >= 0 && *c.estimate_px < 1e4)) {
      add("", at + "/estimate_px", "not a pixel noise: " + Json(*c.estimate_px).dump());
    }
  }
  return issues;
}

Reconstruction ReconstructionFromJson(const Json& j, const Json& rejects, const std::string& file) {
  Reconstruction r;
  std::vector<Issue> parse_issues;
  try {
    r.session_id = j.at("session_id").get<std::string>();
    r.sigma_px = j.at("sigma_px").get<double>();
    r.pixel_noise = PixelNoiseFromJson(j.at("pixel_noise"));
    r.bundle_adjustment = SummaryFromJson(j.at("bundle_adjustment"));
    r.covariance_method = j.at("covariance").at("method").get<std::string>();
    r.covariance_rank_deficient = j.at("covariance").at("rank_deficient").get<bool>();
    for (const Json& b : j.at("bunches")) {
      BunchGeometry g;
      g.instance_id = b.at("instance_id").get<int64_t>();
      g.cut_point = MatrixFromJson<3, 1>(b.at("cut_point_m"));
      g.cut_point_covariance = OptionalMatrixFromJson<3, 3>(b.at("cut_point_covariance"));
      g.centre = MatrixFromJson<3, 1>(b.at("centre_m"));
      g.centre_covariance = OptionalMatrixFromJson<3, 3>(b.at("centre_covariance"));
      g.radius_m = b.at("radius_m").get<double>();
      g.radius_variance_m2 = b.at("radius_variance_m2").get<double>();
      g.radius_num_views = b.at("radius_num_views").get<int>();
      g.flags = b.at("flags").get<std::vector<std::string>>();
      g.depth = DepthFromJson(b.at("depth"));
      r.bunches.push_back(g);
    }
    for (const Json& l : j.at("leaves")) {
      LeafDisk g;
      g.instance_id = l.at("instance_id").get<int64_t>();
      g.centre = MatrixFromJson<3, 1>(l.at("centre_m"));
      g.normal = MatrixFromJson<3, 1>(l.at("normal"));
      g.radius_m = l.at("radius_m").get<double>();
      g.covariance = OptionalMatrixFromJson<7, 7>(l.at("covariance"));
      for (const Json& o : l.at("may_occlude")) {
        LeafOcclusion occlusion{o.at("bunch_instance_id").get<int64_t>(), o.at("view_ids").get<std::vector<int64_t>>(),
                                std::nullopt, std::nullopt};
        if (const auto cross = o.find("cross_covariance"); cross != o.end()) {
          if (cross->contains("leaf_centre_cut_point")) {
            occlusion.cross_covariance_cut_point = MatrixFromJson<3, 3>(cross->at("leaf_centre_cut_point"));
          }
          if (cross->contains("leaf_centre_bunch_centre")) {
            occlusion.cross_covariance_centre = MatrixFromJson<3, 3>(cross->at("leaf_centre_bunch_centre"));
          }
        }
        g.may_occlude.push_back(occlusion);
      }
      g.flags = l.at("flags").get<std::vector<std::string>>();
      g.depth = DepthFromJson(l.at("depth"));
      r.leaves.push_back(g);
    }
    for (const Json& t : j.at("tracks")) {
      TrackRecord rec;
      rec.key = KeyFromJson(t);
      rec.point_world = MatrixFromJson<3, 1>(t.at("point_m"));
      rec.covariance = OptionalMatrixFromJson<3, 3>(t.at("covariance"));
      rec.view_ids = t.at("view_ids").get<std::vector<int64_t>>();
      rec.residuals_px = t.at("residuals_px").get<std::vector<double>>();
      rec.outlier_view_ids = t.at("outlier_view_ids").get<std::vector<int64_t>>();
      rec.triangulation_angle_deg = t.at("triangulation_angle_deg").get<double>();
      rec.rms_residual_px = t.at("rms_residual_px").get<double>();
      rec.flags = t.at("flags").get<std::vector<std::string>>();
      r.tracks.push_back(rec);
    }
    for (const Json& p : j.at("poses")) {
      const Json& q = p.at("world_from_cam").at("rotation_wxyz");
      double norm2 = 0;
      for (const Json& v : q) norm2 += v.get<double>() * v.get<double>();
      if (std::abs(std::sqrt(norm2) - 1) > 1e-6) {
        parse_issues.push_back(Issue{file, "view " + std::to_string(p.at("view_id").get<int64_t>()),
                                     "/poses/" + std::to_string(r.poses.size()) + "/world_from_cam/rotation_wxyz",
                                     "not a unit quaternion (norm " + Json(std::sqrt(norm2)).dump() + ")"});
      }
      r.poses.push_back(PoseRecord{p.at("view_id").get<int64_t>(), PoseFromJson(p.at("world_from_cam")),
                                   p.at("refined").get<bool>(), OptionalMatrixFromJson<6, 6>(p.at("covariance"))});
    }
    for (const Json& t : rejects.at("tracks")) {
      r.track_rejects.push_back(TrackReject{KeyFromJson(t), t.at("reason").get<std::string>(),
                                            t.at("message").get<std::string>(),
                                            t.at("view_ids").get<std::vector<int64_t>>()});
    }
    for (const Json& o : rejects.at("objects")) {
      r.object_rejects.push_back(ObjectReject{o.at("category").get<ObjectCategory>(),
                                              o.at("instance_id").get<int64_t>(), o.at("reason").get<std::string>(),
                                              o.at("message").get<std::string>()});
    }
  } catch (const Json::exception& e) {
    throw InputError(Issue{file, "", "", std::string("malformed reconstruction: ") + e.what()});
  }
  if (r.session_id != rejects.value("session_id", std::string())) {
    throw InputError(Issue{file, "", "/session_id", "reconstruction and rejects belong to different sessions"});
  }
  std::vector<Issue> issues = CheckReconstruction(r, file);
  issues.insert(issues.begin(), parse_issues.begin(), parse_issues.end());
  if (!issues.empty()) throw InputError(std::move(issues));
  return r;
}

void WriteReconstruction(const Reconstruction& reconstruction, const fs::path& dir) {
  const Json recon = ReconstructionToJson(reconstruction);
  const Json rejects = RejectsToJson(reconstruction);
  for (const Json* j : {&recon, &rejects}) {
    const auto bad = FindNonFiniteNumbers(*j);
    SEEREACH_CHECK(bad.empty(), "non-finite number in the reconstruction at " + (bad.empty() ? "" : bad.front()));
  }
  fs::create_directories(dir);
  WriteJsonFile(dir / kRejectsFileName, rejects);
  WriteJsonFile(dir / kReconstructionFileName, recon);
}

Reconstruction ReadReconstruction(const fs::path& dir) {
  const fs::path recon_file = dir / kReconstructionFileName;
  const fs::path rejects_file = dir / kRejectsFileName;
  const Json recon = ReadJsonFile(recon_file);
  RequireJsonSchema(recon, "reconstruction.schema.json", recon_file.string());
  const Json rejects = ReadJsonFile(rejects_file);
  RequireJsonSchema(rejects, "reconstruction_rejects.schema.json", rejects_file.string());
  return ReconstructionFromJson(recon, rejects, recon_file.string());
}

}  // namespace seereach
