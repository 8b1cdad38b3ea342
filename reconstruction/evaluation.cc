#include "reconstruction/evaluation.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <set>

#include <Eigen/Dense>

#include "core/json.h"
#include "core/pose_json.h"

namespace seereach {

double Nees(const Eigen::Vector3d& error, const Eigen::Matrix3d& covariance) {
  Eigen::LLT<Eigen::Matrix3d> llt(0.5 * (covariance + covariance.transpose()));
  if (llt.info() != Eigen::Success) return -1.0;
  return error.dot(llt.solve(error));
}

double Percentile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const double pos = q * (values.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(lo + 1, values.size() - 1);
  return values[lo] + (pos - lo) * (values[hi] - values[lo]);
}

namespace {

Eigen::Vector3d Vec(const Json& j) {
  return Eigen::Vector3d(j[0].get<double>(), j[1].get<double>(), j[2].get<double>());
}

// Offsets relabelled ids that match no truth far above any simulator id, so
// they cannot collide with a true instance.
constexpr int64_t kUnmatchedIdBase = 1'000'000'000;

double Mean(const std::vector<double>& v) {
  if (v.empty()) return 0.0;
  double s = 0;
  for (double x : v) s += x;
  return s / v.size();
}

}  // namespace

EvaluationReport EvaluateReconstruction(const Reconstruction& recon, const ReconstructionTruth& truth) {
  EvaluationReport r;
  r.num_bunches_truth = static_cast<int>(truth.bunches.size());
  r.num_leaves_truth = static_cast<int>(truth.leaves.size());
  double ss = 0;
  int inside = 0;
  for (const TruthBunch& t : truth.bunches) {
    const BunchGeometry* b = recon.FindBunch(t.instance_id);
    if (b == nullptr) continue;
    ++r.num_bunches_found;
    r.bunch_ids.push_back(t.instance_id);
    const Eigen::Vector3d e = b->cut_point - t.cut_point;
    r.cut_point_errors_m.push_back(e.norm());
    ss += e.squaredNorm();
    if (t.radius_m > 0) r.bunch_radius_relative_errors.push_back(std::abs(b->radius_m - t.radius_m) / t.radius_m);
    if (b->cut_point_covariance) {
      const double nees = Nees(e, *b->cut_point_covariance);
      if (nees >= 0) {
        r.cut_point_nees.push_back(nees);
        if (nees <= kChiSquare3Quantile95) ++inside;
      }
    }
  }
  for (const TruthLeaf& t : truth.leaves) {
    const LeafDisk* l = recon.FindLeaf(t.instance_id);
    if (l == nullptr) continue;
    ++r.num_leaves_found;
    const Eigen::Vector3d e = l->centre - t.centre;
    r.leaf_centre_errors_m.push_back(e.norm());
    const double c = std::min(1.0, std::abs(l->normal.normalized().dot(t.normal.normalized())));
    r.leaf_normal_errors_deg.push_back(std::acos(c) * 180.0 / std::numbers::pi);
    if (t.radius_m > 0) r.leaf_radius_relative_errors.push_back(std::abs(l->radius_m - t.radius_m) / t.radius_m);
    if (l->covariance) {
      const double nees = Nees(e, l->covariance->block<3, 3>(0, 0));
      if (nees >= 0) r.leaf_centre_nees.push_back(nees);
    }
  }
  r.cut_point_median_m = Percentile(r.cut_point_errors_m, 0.5);
  r.cut_point_p95_m = Percentile(r.cut_point_errors_m, 0.95);
  r.cut_point_rmse_m = r.cut_point_errors_m.empty() ? 0.0 : std::sqrt(ss / r.cut_point_errors_m.size());
  r.cut_point_mean_nees = Mean(r.cut_point_nees);
  r.cut_point_inside_95 = r.cut_point_nees.empty() ? 0.0 : static_cast<double>(inside) / r.cut_point_nees.size();
  r.leaf_centre_median_m = Percentile(r.leaf_centre_errors_m, 0.5);
  r.leaf_radius_median_relative = Percentile(r.leaf_radius_relative_errors, 0.5);
  r.leaf_normal_median_deg = Percentile(r.leaf_normal_errors_deg, 0.5);
  return r;
}

void AddCutPointBounds(const std::map<int64_t, Eigen::Matrix3d>& bounds, const std::string& note, EvaluationReport* r) {
  double error_ss = 0, bound_trace = 0;
  int n = 0;
  for (size_t i = 0; i < r->bunch_ids.size(); ++i) {
    const auto bound = bounds.find(r->bunch_ids[i]);
    if (bound == bounds.end()) continue;
    error_ss += r->cut_point_errors_m[i] * r->cut_point_errors_m[i];
    bound_trace += bound->second.trace();
    ++n;
  }
  r->crlb_note = note;
  r->num_cut_points_with_crlb = n;
  r->crlb_computed = n > 0 && bound_trace > 0;
  r->cut_point_crlb_rmse_m = n > 0 ? std::sqrt(bound_trace / n) : 0.0;
  r->cut_point_rmse_over_crlb = r->crlb_computed ? std::sqrt(error_ss / bound_trace) : 0.0;
}

Json EvaluationReport::ToJson() const {
  return Json{{"num_bunches_truth", num_bunches_truth},
              {"num_bunches_found", num_bunches_found},
              {"num_leaves_truth", num_leaves_truth},
              {"num_leaves_found", num_leaves_found},
              {"cut_point_error_median_m", cut_point_median_m},
              {"cut_point_error_p95_m", cut_point_p95_m},
              {"cut_point_rmse_m", cut_point_rmse_m},
              {"cut_point_mean_nees", cut_point_mean_nees},
              {"cut_point_inside_95", cut_point_inside_95},
              {"leaf_centre_error_median_m", leaf_centre_median_m},
              {"leaf_radius_relative_error_median", leaf_radius_median_relative},
              {"leaf_normal_error_median_deg", leaf_normal_median_deg},
              {"cut_point_errors_m", cut_point_errors_m},
              {"cut_point_nees", cut_point_nees},
              {"crlb_computed", crlb_computed},
              {"crlb_note", crlb_note},
              {"num_cut_points_with_crlb", num_cut_points_with_crlb},
              {"cut_point_crlb_rmse_m", cut_point_crlb_rmse_m},
              {"cut_point_rmse_over_crlb", cut_point_rmse_over_crlb}};
}

std::string EvaluationReport::ToText() const {
  char buf[768];
  std::snprintf(buf, sizeof buf,
                "bunches %d/%d, leaves %d/%d\n"
                "cut point error: median %.2f mm, p95 %.2f mm, RMSE %.2f mm\n"
                "cut point NEES: mean %.2f (3 is ideal), %.1f %% inside the 95 %% ellipsoid\n"
                "leaf: centre median %.2f mm, radius median %.1f %%, normal median %.2f deg\n",
                num_bunches_found, num_bunches_truth, num_leaves_found, num_leaves_truth, 1e3 * cut_point_median_m,
                1e3 * cut_point_p95_m, 1e3 * cut_point_rmse_m, cut_point_mean_nees, 100 * cut_point_inside_95,
                1e3 * leaf_centre_median_m, 100 * leaf_radius_median_relative, leaf_normal_median_deg);
  std::string text = buf;
  if (crlb_computed) {
    std::snprintf(buf, sizeof buf, "cut point RMSE / CRLB-RMSE: %.3f (bound %.2f mm RMSE over %d bunches; %s)\n",
                  cut_point_rmse_over_crlb, 1e3 * cut_point_crlb_rmse_m, num_cut_points_with_crlb, crlb_note.c_str());
    text += buf;
  } else if (!crlb_note.empty()) {
    text += "cut point CRLB: not computed (" + crlb_note + ")\n";
  }
  return text;
}

ReconstructionTruth LoadReconstructionTruth(const std::filesystem::path& file) {
  const Json gt = ReadJsonFile(file);
  RequireJsonSchema(gt, "ground_truth.schema.json", file.string());
  ReconstructionTruth truth;
  for (const Json& b : gt["bunches"]) {
    TruthBunch t;
    t.instance_id = b["instance_id"].get<int64_t>();
    t.cut_point = Vec(b["cut_point_m"]);
    t.centre = Vec(b["centre_m"]);
    t.radius_m = b["radius_m"].get<double>();
    truth.bunches.push_back(t);
  }
  for (const Json& v : gt["views"]) {
    truth.world_from_cam[v["view_id"].get<int64_t>()] = PoseFromJson(v["true_world_from_cam"]);
  }
  for (const Json& l : gt["leaves"]) {
    TruthLeaf t;
    t.instance_id = l["instance_id"].get<int64_t>();
    t.centre = Vec(l["centre_m"]);
    t.normal = Vec(l["normal"]).normalized();
    t.radius_m = l["radius_m"].get<double>();
    truth.leaves.push_back(t);
  }
  return truth;
}

int MatchInstancesToTruth(const ReconstructionTruth& truth, double max_distance_m, Reconstruction* recon) {
  int relabelled = 0;
  int64_t unmatched = kUnmatchedIdBase;
  auto nearest = [&](const auto& candidates, const Eigen::Vector3d& p, auto point_of, std::set<int64_t>* used) {
    int64_t best_id = -1;
    double best = std::numeric_limits<double>::infinity();
    for (const auto& c : candidates) {
      const double dist = (point_of(c) - p).norm();
      if (dist < best && !used->count(c.instance_id)) {
        best = dist;
        best_id = c.instance_id;
      }
    }
    return best <= max_distance_m ? best_id : int64_t{-1};
  };
  std::set<int64_t> used_bunches, used_leaves;
  for (auto& b : recon->bunches) {
    const int64_t id = nearest(
        truth.bunches, b.cut_point, [](const TruthBunch& t) { return t.cut_point; }, &used_bunches);
    if (id >= 0) used_bunches.insert(id);
    const int64_t new_id = id >= 0 ? id : unmatched++;
    relabelled += new_id != b.instance_id;
    b.instance_id = new_id;
  }
  for (auto& l : recon->leaves) {
    const int64_t id = nearest(
        truth.leaves, l.centre, [](const TruthLeaf& t) { return t.centre; }, &used_leaves);
    if (id >= 0) used_leaves.insert(id);
    const int64_t new_id = id >= 0 ? id : unmatched++;
    relabelled += new_id != l.instance_id;
    l.instance_id = new_id;
  }
  return relabelled;
}

}  // namespace seereach
