#include "pipeline/evaluate.h"

#include <limits>
#include <set>

#include "core/json.h"

namespace seereach {
namespace {

Eigen::Vector3d Vec(const Json& j) {
  return Eigen::Vector3d(j[0].get<double>(), j[1].get<double>(), j[2].get<double>());
}

// Offsets relabelled ids that match no truth far above any simulator id, so
// they cannot collide with a true instance.
constexpr int64_t kUnmatchedIdBase = 1'000'000'000;

}  // namespace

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
    const int64_t id = nearest(truth.bunches, b.cut_point, [](const TruthBunch& t) { return t.cut_point; }, &used_bunches);
    if (id >= 0) used_bunches.insert(id);
    const int64_t new_id = id >= 0 ? id : unmatched++;
    relabelled += new_id != b.instance_id;
    b.instance_id = new_id;
  }
  for (auto& l : recon->leaves) {
    const int64_t id = nearest(truth.leaves, l.centre, [](const TruthLeaf& t) { return t.centre; }, &used_leaves);
    if (id >= 0) used_leaves.insert(id);
    const int64_t new_id = id >= 0 ? id : unmatched++;
    relabelled += new_id != l.instance_id;
    l.instance_id = new_id;
  }
  return relabelled;
}

}  // namespace seereach
