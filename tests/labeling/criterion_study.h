#pragma once
// The criterion-versus-ray-casting study shared by the agreement test and
// the criterion_check report tool, so that the numbers in docs/criterion.md
// come from the code the test asserts on.
//
// Each configuration is a random disk target and disk leaf in general 3D
// position (random centre, random approach axis, random lateral direction),
// drawn from Rng(seed, config index):
//
//   90 %  candidates: r_B ~ U[0.02, 0.15] m, r_L ~ U[0.03, 0.12] m,
//         ΔL ~ U[0, 1.5 (r_B + r_L)] (≈ 30 % near-axis, 37 % lateral,
//         33 % distant), L ~ U[0.02, 0.6] m, and d either ~ U(L, 2] m or,
//         for half of the lateral leaves whose d* < 2 m, d ~ d*·U[0.9, 1.1]
//         clipped to (L, 2], so the onset is exercised densely;
//    5 %  leaf behind the target: L ~ U[-0.3, 0], d ~ U[0.05, 2];
//    5 %  leaf behind the camera: d ~ U[0.02, 0.6], L ~ U[d, d + 0.3].
//
// For every configuration the criterion (from C, B, P as the pipeline sees
// them) and the ray cast each say whether the target is clear; near-axis
// leaves are also cast on a grid of distances down to just above L, and
// occluded lateral leaves are cast again after a small approach step to see
// whether the occluded area grows.

#include <cstdint>
#include <string>
#include <vector>

namespace seereach {

struct CriterionStudyOptions {
  int num_configs = 10000;
  uint64_t seed = 1;
  int num_interior_samples = 4096;
  int num_rim_samples = 256;
  // Cases with |d - d*| ≤ band·d* are counted, not required to agree.
  double band = 0.01;
  // Approach step for the area statistic: d → approach_step·d.
  double approach_step = 0.98;
  // Near-axis grid: d_k = L + (d - L)·near_axis_ratio^k, k = 0..steps.
  int near_axis_steps = 40;
  double near_axis_ratio = 0.75;
  // Grid steps k = 0..near_axis_full_casts are cast in full, to check that
  // the blocked area never shrinks from one to the next.
  int near_axis_full_casts = 6;

  bool IsValid(std::string* error) const;
};

struct RegimeCounts {
  int configs = 0;
  int agree = 0;         // criterion and ray cast say the same
  int outside_band = 0;  // configs with no d* or |d - d*| > band·d*
  int outside_band_agree = 0;
  int in_band = 0;
  int in_band_agree = 0;
};

struct AreaGrowthStats {
  int cases = 0;                        // lateral, occluded at d
  int grows_closed_form = 0;            // exact shadow overlap larger after the step
  int grows_raycast = 0;                // more interior samples blocked after the step
  double max_growth_closed_form = 0.0;  // largest increase, fraction of target area
  double max_growth_raycast = 0.0;
  // Largest growth's configuration, to explain it.
  double max_growth_r_B_m = 0.0, max_growth_r_L_m = 0.0, max_growth_delta_L_m = 0.0;
  double max_growth_L_m = 0.0, max_growth_d_m = 0.0, max_growth_d_star_m = 0.0;
  // Growth cases whose leaf shadow at d lies wholly inside the target.
  int grows_shadow_inside_target = 0;
};

struct CriterionStudySummary {
  RegimeCounts near_axis, lateral, distant, not_candidate, all;
  // Descriptions of configurations outside the band where criterion and
  // ray cast disagree (at most 20 kept).
  std::vector<std::string> mismatches;
  int mismatches_outside_band = 0;

  // Near-axis: distances cast, and how many of them the ray cast found clear
  // (the design says none), plus the grid steps compared in full and those
  // on which the blocked interior set shrank (the design says none: the
  // shadow grows about a point inside itself).
  int near_axis_distances_cast = 0;
  int near_axis_clear = 0;
  int near_axis_steps_compared = 0;
  int near_axis_area_shrinks = 0;

  // Lateral leaves occluded at d: all of them, and those whose d was drawn
  // uniformly over (L, 2] (not concentrated near d*).
  AreaGrowthStats growth_all;
  AreaGrowthStats growth_uniform_d;

  // Ray-cast area fraction against the closed-form shadow overlap.
  double max_area_fraction_error = 0.0;
};

CriterionStudySummary RunCriterionStudy(const CriterionStudyOptions& options);

// Human-readable report of a summary (what criterion_check prints).
std::string FormatCriterionStudy(const CriterionStudyOptions& options, const CriterionStudySummary& summary);

}  // namespace seereach
