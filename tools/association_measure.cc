// Association measured on any simulated session, for docs/association.md:
//
//   association_measure SESSION_DIR [--max-depth-m M] [--no-ablation]
//
// The session is loaded with its identity, the ids are stripped in memory
// (the `sim --no-identity` session of the same seed differs only by them),
// associated and scored against the stripped ids, with and without the bunch
// size evidence (--no-ablation: with it only); impure tracks, split
// instances and unassigned detections are listed. --max-depth-m sets
// AssociationOptions::max_depth_m ("inf": every pair of views). Exit 0 when precision and recall are >= 0.99 for every
// category (the target), 1 when not, 2 on bad usage or input.

#include <cstdio>
#include <cstdlib>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <utility>

#include <Eigen/Geometry>

#include "core/error.h"
#include "core/session.h"
#include "reconstruction/association.h"

namespace seereach {
namespace {

// Bunches, leaves, then every detection.
constexpr std::optional<ObjectCategory> kEachCategoryThenAll[] = {ObjectCategory::kBunch, ObjectCategory::kLeaf,
                                                                  std::nullopt};

int Measure(const std::string& dir, const AssociationOptions& options, bool ablation) {
  const Session with_identity = LoadSession(dir);
  const std::map<int64_t, int64_t> truth = TruthInstancesFromAnnotations(*with_identity.annotations);
  const Session session = StripInstanceIds(with_identity);
  if (ablation) {
    AssociationOptions no_scale = options;
    no_scale.max_bunch_scale_ratio = 0;
    const AssociationResult without = AssociateDetections(session, no_scale);
    for (const std::optional<ObjectCategory> category : kEachCategoryThenAll) {
      const AssociationMetrics m = EvaluateAssociation(without, truth, category);
      std::printf("without the bunch size evidence: %-5s %s\n", category ? ObjectCategoryName(*category) : "all",
                  m.ToText().c_str());
    }
  }
  const AssociationResult result = AssociateDetections(session, options);
  std::printf("%s\n", result.summary.ToText().c_str());
  std::map<int64_t, int64_t> view_of;
  for (const KeypointAnnotation& an : session.annotations->annotations) view_of[an.id] = an.view_id;
  std::map<std::pair<ObjectCategory, int64_t>, std::set<int64_t>> tracks_of_instance;
  for (const AssociationTrack& t : result.tracks) {
    std::map<int64_t, int> count;
    for (int64_t id : t.annotation_ids) {
      ++count[truth.at(id)];
      tracks_of_instance[{t.category, truth.at(id)}].insert(t.track_id);
    }
    if (count.size() == 1) continue;
    // The depth of the track's first point in each member view: a track of
    // nearly parallel rays puts it far behind the instances it joins.
    const Eigen::Vector3d point = t.points_world.begin()->second;
    std::printf("impure %s track %lld (max angle %.1f deg):", ObjectCategoryName(t.category),
                static_cast<long long>(t.track_id), t.max_triangulation_angle_deg);
    for (int64_t id : t.annotation_ids) {
      const double depth_m = (session.FindView(view_of[id])->world_from_cam.Inverse() * point).z();
      std::printf(" a%lld(view %lld, instance %lld, depth %.2f m)", static_cast<long long>(id),
                  static_cast<long long>(view_of[id]), static_cast<long long>(truth.at(id)), depth_m);
    }
    std::printf("\n");
  }
  for (const auto& [instance, ids] : tracks_of_instance) {
    if (ids.size() > 1) {
      std::printf("split %s instance %lld over %zu tracks\n", ObjectCategoryName(instance.first),
                  static_cast<long long>(instance.second), ids.size());
    }
  }
  for (const DetectionAssignment& d : result.detections) {
    if (d.status != AssociationStatus::kAssigned && d.status != AssociationStatus::kNoConsistentPartner) {
      std::printf("unassigned %s a%lld (view %lld, instance %lld): %s\n",
                  d.category ? ObjectCategoryName(*d.category) : "(other category)",
                  static_cast<long long>(d.annotation_id), static_cast<long long>(d.view_id),
                  static_cast<long long>(truth.at(d.annotation_id)), AssociationStatusName(d.status).c_str());
    }
  }
  bool met = true;
  for (const std::optional<ObjectCategory> category : kEachCategoryThenAll) {
    const AssociationMetrics m = EvaluateAssociation(result, truth, category);
    std::printf("%-5s %s\n", category ? ObjectCategoryName(*category) : "all", m.ToText().c_str());
    met = met && m.precision >= 0.99 && m.recall >= 0.99;
  }
  std::printf("target (precision and recall >= 0.99 per category): %s\n", met ? "met" : "missed");
  return met ? 0 : 1;
}

}  // namespace
}  // namespace seereach

int main(int argc, char** argv) {
  seereach::AssociationOptions options;
  options.num_threads = 2;
  bool ablation = true, bad_usage = false;
  std::string dir;
  for (int i = 1; i < argc && !bad_usage; ++i) {
    const std::string arg = argv[i];
    if (arg == "--no-ablation") {
      ablation = false;
    } else if (arg == "--max-depth-m" && i + 1 < argc) {
      char* end = nullptr;
      options.max_depth_m = std::strtod(argv[++i], &end);
      bad_usage = *end != '\0';
    } else if (dir.empty() && arg.rfind("--", 0) != 0) {
      dir = arg;
    } else {
      bad_usage = true;
    }
  }
  std::string error;
  if (bad_usage || dir.empty() || !options.IsValid(&error)) {
    std::fprintf(stderr, "usage: %s SESSION_DIR [--max-depth-m M] [--no-ablation]%s%s\n", argv[0],
                 error.empty() ? "" : "\n", error.c_str());
    return 2;
  }
  try {
    return seereach::Measure(dir, options, ablation);
  } catch (const seereach::InputError& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 2;
  }
}
