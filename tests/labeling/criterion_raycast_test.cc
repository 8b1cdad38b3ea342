// The criterion against ray casting on random disk scenes (docs/design.md §2,
// "What the criterion is exact about"): the ray cast decides occlusion
// without the d* formula, so any disagreement away from the onset is a bug
// in one of the two.

#include <cstdio>

#include <gtest/gtest.h>

#include "tests/labeling/criterion_study.h"

namespace seereach {
namespace {

TEST(CriterionVsRaycast, AgreesAwayFromOnsetAndNearAxisNeverClears) {
  CriterionStudyOptions options;
  options.num_configs = 10000;
  options.seed = 20261212;
  const CriterionStudySummary summary = RunCriterionStudy(options);
  std::fputs(FormatCriterionStudy(options, summary).c_str(), stdout);

  // Every regime is exercised, and the onset densely.
  EXPECT_GT(summary.near_axis.configs, 1500);
  EXPECT_GT(summary.lateral.configs, 2000);
  EXPECT_GT(summary.distant.configs, 1500);
  EXPECT_GT(summary.not_candidate.configs, 500);
  EXPECT_GT(summary.lateral.in_band, 100);
  EXPECT_EQ(summary.all.configs, options.num_configs);

  EXPECT_EQ(summary.mismatches_outside_band, 0);
  for (const std::string& mismatch : summary.mismatches) ADD_FAILURE() << mismatch;
  EXPECT_EQ(summary.all.outside_band_agree, summary.all.outside_band);

  // Near-axis leaves: hidden at every distance down to just above L, and the
  // hidden part never shrinks on an approach step.
  EXPECT_GT(summary.near_axis_distances_cast, 40 * summary.near_axis.configs);
  EXPECT_EQ(summary.near_axis_clear, 0);
  EXPECT_GT(summary.near_axis_steps_compared, 6 * summary.near_axis.configs);
  EXPECT_EQ(summary.near_axis_area_shrinks, 0);

  // The ray cast's area estimate matches the closed-form shadow overlap, so
  // the area statistic it reports measures the geometry, not the sampling.
  EXPECT_LT(summary.max_area_fraction_error, 0.01);
  EXPECT_GT(summary.growth_all.cases, 1000);
}

TEST(CriterionVsRaycast, SameSeedSameSummary) {
  CriterionStudyOptions options;
  options.num_configs = 300;
  options.seed = 3;
  const std::string a = FormatCriterionStudy(options, RunCriterionStudy(options));
  const std::string b = FormatCriterionStudy(options, RunCriterionStudy(options));
  EXPECT_EQ(a, b);
  options.seed = 4;
  EXPECT_NE(a, FormatCriterionStudy(options, RunCriterionStudy(options)));
}

}  // namespace
}  // namespace seereach
