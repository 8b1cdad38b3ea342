// criterion_check: prints how the approach-effect criterion compares with
// ray casting on random disk configurations, and how often the occluded
// area grows on a small approach step (the numbers in docs/criterion.md).
//
//   criterion_check --configs 100000 --seed 1

#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "tests/labeling/criterion_study.h"

int main(int argc, char** argv) {
  seereach::CriterionStudyOptions options;
  CLI::App app{"Compare the approach-effect criterion with ray casting on random disk scenes."};
  app.add_option("--configs", options.num_configs, "number of random configurations");
  app.add_option("--seed", options.seed, "random seed");
  app.add_option("--interior-samples", options.num_interior_samples, "equal-area target samples per ray cast");
  app.add_option("--rim-samples", options.num_rim_samples, "rim samples per ray cast");
  app.add_option("--band", options.band, "relative band around d* excluded from agreement");
  app.add_option("--step", options.approach_step, "approach step factor for the area statistic");
  CLI11_PARSE(app, argc, argv);
  std::string error;
  if (!options.IsValid(&error)) {
    std::fprintf(stderr, "criterion_check: %s\n", error.c_str());
    return 2;
  }
  const seereach::CriterionStudySummary summary = seereach::RunCriterionStudy(options);
  std::fputs(seereach::FormatCriterionStudy(options, summary).c_str(), stdout);
  return summary.mismatches_outside_band == 0 && summary.near_axis_clear == 0 ? 0 : 1;
}
