#pragma once
// Sign targets from the label pipeline instead of the simulator's truth
// (`sign_source: reconstruction`, docs/dataset-format.md): the wrist views
// of a scene's episodes are rendered as a capture session at the capture's
// resolution and sensor noise, triangulated, turned into a belief and into
// soft labels, and each slow tick's target is the label of its view for its
// episode's bunch.

#include <cstdint>
#include <filesystem>
#include <vector>

#include "core/session.h"
#include "dataset/dataset.h"
#include "sim/cultivar.h"
#include "sim/scene.h"

namespace seereach::dataset {

struct ReconstructionTargetStats {
  int64_t labelled = 0;  // slow ticks with a label of their view and bunch
  int64_t missing = 0;   // no label (the bunch was not reconstructed): target ambiguous
};

// Replaces sign/target and sign/gate_target of `demos` (one scene's, with
// `world_from_cam[i][j]` the camera of demo i's slow tick j). `scratch` is a
// directory that must not exist; it is removed before returning.
ReconstructionTargetStats ReplaceTargetsFromReconstruction(const DatasetConfig& config, const sim::Cultivar& cultivar,
                                                           const sim::SceneOptions& scene_options,
                                                           const sim::VineyardScene& scene, uint64_t seed,
                                                           const std::vector<std::vector<Pose>>& world_from_cam,
                                                           const std::filesystem::path& scratch, int num_threads,
                                                           std::vector<DemoRecord>* demos);

}  // namespace seereach::dataset
