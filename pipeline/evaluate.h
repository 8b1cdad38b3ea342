#pragma once
// `seereach evaluate`: accuracy of a reconstruction against the simulator's
// ground truth (ground_truth.json), with the figures of issue 4.

#include <filesystem>

#include "reconstruction/evaluation.h"

namespace seereach {

// Reads SESSION/ground_truth.json (schema-checked) into plain truth structs.
ReconstructionTruth LoadReconstructionTruth(const std::filesystem::path& ground_truth_file);

// When the reconstruction's instance ids are association track ids rather
// than the simulator's, relabels each reconstructed bunch and leaf with the
// id of the nearest true one (cut point / leaf centre), provided it lies
// within `max_distance_m`; unmatched objects keep an id no truth has.
// Returns the number of objects relabelled.
int MatchInstancesToTruth(const ReconstructionTruth& truth, double max_distance_m,
                          Reconstruction* reconstruction);

}  // namespace seereach
