// `sign_source: reconstruction`: capture → triangulate → belief → label on
// the views a scene's episodes saw (dataset/reconstruction_targets.h).

#include "dataset/reconstruction_targets.h"

#include <map>
#include <utility>

#include <fmt/format.h>

#include "core/error.h"
#include "core/log.h"
#include "labeling/belief.h"
#include "labeling/soft_label.h"
#include "reconstruction/triangulate.h"
#include "sim/capture.h"

namespace fs = std::filesystem;

namespace seereach::dataset {

ReconstructionTargetStats ReplaceTargetsFromReconstruction(const DatasetConfig& config, const sim::Cultivar& cultivar,
                                                           const sim::SceneOptions& scene_options,
                                                           const sim::VineyardScene& scene, uint64_t seed,
                                                           const std::vector<std::vector<Pose>>& world_from_cam,
                                                           const fs::path& scratch, int num_threads,
                                                           std::vector<DemoRecord>* demos) {
  struct ScratchGuard {
    fs::path path;
    ~ScratchGuard() {
      std::error_code ec;
      fs::remove_all(path, ec);
    }
  } guard{scratch};

  // One view per slow tick, ids in demo order, each for its episode's bunch.
  sim::GivenViews given;
  given.session_id = fmt::format("dataset-{}-{}", cultivar.name, scene_options.seed);
  given.scene_digest = sim::SceneDigest(scene);
  given.file = "(dataset build)";
  given.views_pointer = "/episodes";
  given.plan_provenance =
      Json{{"source", "dataset episodes"}, {"cultivar", cultivar.name}, {"scene_seed", scene_options.seed}};
  std::vector<std::pair<size_t, int>> tick_of_view;  // view id - 1 -> (demo, slow tick)
  for (size_t i = 0; i < demos->size(); ++i) {
    for (size_t j = 0; j < world_from_cam[i].size(); ++j) {
      const int64_t view_id = static_cast<int64_t>(tick_of_view.size()) + 1;
      given.views.push_back(sim::GivenView{view_id, (*demos)[i].target_bunch_instance_id, world_from_cam[i][j]});
      tick_of_view.emplace_back(i, static_cast<int>(j));
    }
  }
  sim::CaptureOptions capture;
  capture.seed = seed;
  capture.num_threads = num_threads;
  capture.show_progress = false;
  fs::create_directories(scratch);
  const fs::path session_dir = scratch / "session";
  sim::SimulateGivenViews(cultivar, scene_options, capture, given, session_dir);
  const Session session = LoadSession(session_dir);

  std::map<std::pair<int64_t, int64_t>, SoftLabel> labels;
  TriangulateOptions triangulate;
  triangulate.seed = seed;
  triangulate.num_threads = num_threads;
  triangulate.show_progress = false;
  try {
    TriangulateSummary summary;
    const Reconstruction reconstruction = ReconstructSession(session, triangulate, &summary);
    BeliefOptions belief_options;
    // The lobed polygon, as docs/dataset-format.md measured these targets;
    // the depth outline (the belief stage's default) is not measured here.
    belief_options.occluder_model = OccluderModel::kLobedPolygon;
    belief_options.seed = seed;
    belief_options.num_threads = num_threads;
    const Belief belief = ComputeBelief(session, reconstruction, belief_options);
    for (SoftLabel& l : ComputeLabels(belief, config.band_eps)) {
      labels.emplace(std::make_pair(l.view_id, l.bunch_instance_id), std::move(l));
    }
  } catch (const InputError& e) {
    // Too few usable views for a reconstruction: every tick of the scene is unlabelled.
    SEEREACH_LOG_WARN("dataset: scene {} of {}: no reconstruction ({}); its targets are ambiguous", scene_options.seed,
                      cultivar.name, e.what());
  }

  ReconstructionTargetStats stats;
  for (size_t v = 0; v < tick_of_view.size(); ++v) {
    DemoRecord& d = (*demos)[tick_of_view[v].first];
    const size_t j = static_cast<size_t>(tick_of_view[v].second);
    const auto it = labels.find({static_cast<int64_t>(v) + 1, d.target_bunch_instance_id});
    float helps = 0.0f, hurts = 0.0f, ambiguous = 1.0f;
    if (it != labels.end()) {
      helps = static_cast<float>(it->second.helps);
      hurts = static_cast<float>(it->second.hurts);
      ambiguous = static_cast<float>(it->second.ambiguous);
      ++stats.labelled;
    } else {
      ++stats.missing;
    }
    d.sign_target[3 * j] = helps;
    d.sign_target[3 * j + 1] = hurts;
    d.sign_target[3 * j + 2] = ambiguous;
    d.gate_target[j] = helps - hurts;
  }
  return stats;
}

}  // namespace seereach::dataset
