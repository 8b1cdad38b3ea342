#include "tests/labeling/criterion_study.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <Eigen/Geometry>

#include "core/error.h"
#include "core/rng.h"
#include "labeling/criterion.h"
#include "labeling/disk_raycast.h"

namespace seereach {
namespace {

struct Config {
  double r_B_m = 0.0, r_L_m = 0.0, delta_L_m = 0.0, L_m = 0.0, d_m = 0.0;
  bool d_uniform = true;
  DiskScene scene;
  Eigen::Vector3d camera_world = Eigen::Vector3d::Zero();
};

Eigen::Vector3d RandomUnit(Rng* rng) {
  while (true) {
    // One draw per statement, in GCC's order (core/rng.h).
    Eigen::Vector3d v;
    for (int i = 2; i >= 0; --i) v[i] = rng->Normal();
    const double norm = v.norm();
    if (norm > 1e-6) return v / norm;
  }
}

Config DrawConfig(uint64_t seed, int index) {
  Rng rng(seed, static_cast<uint64_t>(index));
  Config config;
  config.r_B_m = rng.Uniform(0.02, 0.15);
  config.r_L_m = rng.Uniform(0.03, 0.12);
  config.delta_L_m = rng.Uniform(0.0, 1.5 * (config.r_B_m + config.r_L_m));
  const double kind = rng.Uniform();
  if (kind < 0.90) {
    config.L_m = rng.Uniform(0.02, 0.6);
    // 1 - U lies in (0, 1], so d is in (L, 2] and never equals L.
    config.d_m = config.L_m + (1.0 - rng.Uniform()) * (2.0 - config.L_m);
    const bool lateral = config.delta_L_m > config.r_L_m && config.delta_L_m < config.r_B_m + config.r_L_m;
    const bool near_onset = rng.Bernoulli(0.5);
    if (lateral && near_onset) {
      const double d_star = config.r_B_m * config.L_m / (config.r_B_m + config.r_L_m - config.delta_L_m);
      if (d_star < 2.0) {
        const double d = d_star * rng.Uniform(0.9, 1.1);
        config.d_m = std::clamp(d, std::nextafter(config.L_m, 3.0), 2.0);
        config.d_uniform = false;
      }
    }
  } else if (kind < 0.95) {
    config.L_m = rng.Uniform(-0.3, 0.0);
    config.d_m = rng.Uniform(0.05, 2.0);
  } else {
    config.d_m = rng.Uniform(0.02, 0.6);
    config.L_m = rng.Uniform(config.d_m, config.d_m + 0.3);
  }

  // One draw per statement, in GCC's order (core/rng.h).
  Eigen::Vector3d target_world;
  for (int i = 2; i >= 0; --i) target_world[i] = rng.Uniform(-1, 1);
  const Eigen::Vector3d u = RandomUnit(&rng);
  Eigen::Vector3d lateral;
  do {
    const Eigen::Vector3d v = RandomUnit(&rng);
    lateral = v - v.dot(u) * u;
  } while (lateral.norm() < 1e-3);
  lateral.normalize();

  config.scene.target_center_world = target_world;
  config.scene.normal_world = u;
  config.scene.target_radius_m = config.r_B_m;
  config.scene.leaf_center_world = target_world - config.L_m * u + config.delta_L_m * lateral;
  config.scene.leaf_radius_m = config.r_L_m;
  config.camera_world = CameraOnAxis(config.scene, config.d_m);
  return config;
}

RegimeCounts* CountsFor(CriterionStudySummary* summary, LeafRegime regime) {
  switch (regime) {
    case LeafRegime::kNearAxis: return &summary->near_axis;
    case LeafRegime::kLateral: return &summary->lateral;
    case LeafRegime::kDistant: return &summary->distant;
    default: return &summary->not_candidate;
  }
}

void Count(RegimeCounts* counts, bool agree, bool in_band) {
  ++counts->configs;
  counts->agree += agree;
  if (in_band) {
    ++counts->in_band;
    counts->in_band_agree += agree;
  } else {
    ++counts->outside_band;
    counts->outside_band_agree += agree;
  }
}

void AddGrowth(AreaGrowthStats* stats, const Config& config, double d_star_m, double growth_exact,
               double growth_raycast, bool shadow_inside) {
  ++stats->cases;
  // The closed form is exact to rounding; a change below 1e-12 of the
  // target's area is rounding, not growth.
  if (growth_exact > 1e-12) {
    ++stats->grows_closed_form;
    stats->grows_shadow_inside_target += shadow_inside;
  }
  if (growth_raycast > 0.0) ++stats->grows_raycast;
  stats->max_growth_raycast = std::max(stats->max_growth_raycast, growth_raycast);
  if (growth_exact > stats->max_growth_closed_form) {
    stats->max_growth_closed_form = growth_exact;
    stats->max_growth_r_B_m = config.r_B_m;
    stats->max_growth_r_L_m = config.r_L_m;
    stats->max_growth_delta_L_m = config.delta_L_m;
    stats->max_growth_L_m = config.L_m;
    stats->max_growth_d_m = config.d_m;
    stats->max_growth_d_star_m = d_star_m;
  }
}

std::string FormatCounts(const char* name, const RegimeCounts& c) {
  return fmt::format(
      "  {:<16} configs {:>7}  agree {:>7}  outside band {:>7} (agree {:>7})  "
      "within band {:>6} (agree {:>6})\n",
      name, c.configs, c.agree, c.outside_band, c.outside_band_agree, c.in_band, c.in_band_agree);
}

std::string FormatGrowth(const char* name, const AreaGrowthStats& g, double step) {
  const auto percent = [](int part, int whole) { return whole > 0 ? 100.0 * part / whole : 0.0; };
  std::string text = fmt::format(
      "  {}: {} lateral cases occluded at d; step d -> {:.4g} d\n"
      "    occluded area grows (closed form): {} ({:.2f} %, 1 in {:.1f}), max growth {:.4f} % "
      "of target area\n"
      "    occluded area grows (ray cast):    {} ({:.2f} %), max growth {:.4f} % of target area\n"
      "    growth cases whose shadow lies wholly inside the target: {}\n",
      name, g.cases, step, g.grows_closed_form, percent(g.grows_closed_form, g.cases),
      g.grows_closed_form > 0 ? static_cast<double>(g.cases) / g.grows_closed_form : 0.0,
      100.0 * g.max_growth_closed_form, g.grows_raycast, percent(g.grows_raycast, g.cases),
      100.0 * g.max_growth_raycast, g.grows_shadow_inside_target);
  if (g.grows_closed_form > 0) {
    text += fmt::format(
        "    largest growth at r_B {:.4f} m, r_L {:.4f} m, dL {:.4f} m, L {:.4f} m, d {:.4f} m, "
        "d* {:.4f} m\n",
        g.max_growth_r_B_m, g.max_growth_r_L_m, g.max_growth_delta_L_m, g.max_growth_L_m, g.max_growth_d_m,
        g.max_growth_d_star_m);
  }
  return text;
}

}  // namespace

bool CriterionStudyOptions::IsValid(std::string* error) const {
  if (num_configs < 1) {
    *error = "num_configs must be >= 1";
    return false;
  }
  if (!(band >= 0.0 && band < 1.0)) {
    *error = "band must be in [0, 1)";
    return false;
  }
  if (!(approach_step > 0.0 && approach_step < 1.0)) {
    *error = "approach_step must be in (0, 1)";
    return false;
  }
  if (near_axis_steps < 0 || near_axis_full_casts < 0 || !(near_axis_ratio > 0.0 && near_axis_ratio < 1.0)) {
    *error = "near_axis_steps and near_axis_full_casts must be >= 0, near_axis_ratio in (0, 1)";
    return false;
  }
  DiskRaycastOptions raycast;
  raycast.num_interior_samples = num_interior_samples;
  raycast.num_rim_samples = num_rim_samples;
  return raycast.IsValid(error);
}

CriterionStudySummary RunCriterionStudy(const CriterionStudyOptions& options) {
  std::string error;
  SEEREACH_CHECK(options.IsValid(&error), error);
  DiskRaycastOptions raycast_options;
  raycast_options.num_interior_samples = options.num_interior_samples;
  raycast_options.num_rim_samples = options.num_rim_samples;
  const DiskTargetSamples samples(raycast_options);

  CriterionStudySummary summary;
  for (int i = 0; i < options.num_configs; ++i) {
    const Config config = DrawConfig(options.seed, i);
    const LeafGeometry geometry =
        ComputeLeafGeometry(config.camera_world, config.scene.target_center_world, config.scene.leaf_center_world);
    const SignResult result = EvaluateLeaf(geometry, config.r_B_m, config.r_L_m);
    SEEREACH_CHECK(result.status == CriterionStatus::kOk, CriterionStatusName(result.status));

    const DiskRaycastResult cast = RaycastDiskTarget(config.scene, config.camera_world, samples);
    const bool criterion_clear = !result.occluded;
    const bool agree = criterion_clear == cast.clear();
    const bool in_band = result.has_d_star && std::abs(config.d_m - result.d_star_m) <= options.band * result.d_star_m;
    Count(CountsFor(&summary, result.regime), agree, in_band);
    Count(&summary.all, agree, in_band);
    if (!agree && !in_band) {
      ++summary.mismatches_outside_band;
      if (summary.mismatches.size() < 20) {
        summary.mismatches.push_back(
            fmt::format("config {} ({}): r_B {} r_L {} dL {} L {} d {} d* {}: criterion {}, ray cast {} "
                        "({} of {} rays blocked)",
                        i, LeafRegimeName(result.regime), config.r_B_m, config.r_L_m, config.delta_L_m, config.L_m,
                        config.d_m, result.d_star_m, criterion_clear ? "clear" : "occluded",
                        cast.clear() ? "clear" : "occluded", cast.num_blocked, cast.num_rays));
      }
    }
    summary.max_area_fraction_error =
        std::max(summary.max_area_fraction_error,
                 std::abs(cast.occluded_area_fraction - ShadowOverlapFraction(config.scene, config.d_m)));

    if (result.regime == LeafRegime::kNearAxis) {
      // The first grid distances are cast in full to compare blocked
      // interior sets between consecutive steps (every d_k > L, so the
      // camera never passes the leaf); the rest only ask "is anything hidden".
      int previous_blocked = cast.num_interior_blocked;
      for (int k = 0; k <= options.near_axis_steps; ++k) {
        const double d_k = config.L_m + (config.d_m - config.L_m) * std::pow(options.near_axis_ratio, k);
        const bool full = k <= options.near_axis_full_casts;
        ++summary.near_axis_distances_cast;
        const DiskRaycastResult near = RaycastDiskTarget(config.scene, CameraOnAxis(config.scene, d_k), samples,
                                                         /*stop_at_first_block=*/!full);
        summary.near_axis_clear += near.clear();
        if (full) {
          ++summary.near_axis_steps_compared;
          summary.near_axis_area_shrinks += near.num_interior_blocked < previous_blocked;
          previous_blocked = near.num_interior_blocked;
        }
      }
    }

    if (result.regime == LeafRegime::kLateral && result.occluded) {
      const double d_step = options.approach_step * config.d_m;
      const DiskRaycastResult stepped = RaycastDiskTarget(config.scene, CameraOnAxis(config.scene, d_step), samples);
      const double growth_exact =
          ShadowOverlapFraction(config.scene, d_step) - ShadowOverlapFraction(config.scene, config.d_m);
      const double growth_raycast = stepped.occluded_area_fraction - cast.occluded_area_fraction;
      const double scale = config.d_m / (config.d_m - config.L_m);
      const bool shadow_inside = scale * (config.delta_L_m + config.r_L_m) <= config.r_B_m;
      AddGrowth(&summary.growth_all, config, result.d_star_m, growth_exact, growth_raycast, shadow_inside);
      if (config.d_uniform) {
        AddGrowth(&summary.growth_uniform_d, config, result.d_star_m, growth_exact, growth_raycast, shadow_inside);
      }
    }
  }
  return summary;
}

std::string FormatCriterionStudy(const CriterionStudyOptions& options, const CriterionStudySummary& summary) {
  std::string text = fmt::format(
      "criterion vs ray cast: {} configs, seed {}, {} interior + {} rim + centre + extremal rim "
      "samples per cast, band |d - d*| <= {} d*\n",
      options.num_configs, options.seed, options.num_interior_samples, options.num_rim_samples, options.band);
  text += FormatCounts("near-axis", summary.near_axis);
  text += FormatCounts("lateral", summary.lateral);
  text += FormatCounts("distant", summary.distant);
  text += FormatCounts("not candidate", summary.not_candidate);
  text += FormatCounts("all", summary.all);
  text += fmt::format("  disagreements outside the band: {}\n", summary.mismatches_outside_band);
  for (const std::string& mismatch : summary.mismatches) text += "    " + mismatch + "\n";
  text += fmt::format(
      "near-axis never clears: {} distances cast down to L + {:.1e} (d - L), {} clear; "
      "blocked area shrank on {} of {} approach steps\n",
      summary.near_axis_distances_cast, std::pow(options.near_axis_ratio, options.near_axis_steps),
      summary.near_axis_clear, summary.near_axis_area_shrinks, summary.near_axis_steps_compared);
  text += "area growth on an approach step (lateral regime, d > d*):\n";
  text += FormatGrowth("all lateral occluded", summary.growth_all, options.approach_step);
  text += FormatGrowth("d uniform over (L, 2 m]", summary.growth_uniform_d, options.approach_step);
  text += fmt::format("ray-cast area fraction vs closed-form shadow overlap: max |error| {:.5f}\n",
                      summary.max_area_fraction_error);
  return text;
}

}  // namespace seereach
