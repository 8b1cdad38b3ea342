#pragma once
// The experiment report: statistics per cell, the sections E1-E10 with
// their tables and plots, the verdicts of the pre-registered rules and the
// Pareto front, as DIR/results.json (schemas/experiment_results.schema.json),
// DIR/report.html (self-contained, inline SVG, per-episode drill-down
// linking the trajectory pictures) and DIR/report.md (the section pasted
// into docs/EXPERIMENTS.md).

#include <filesystem>
#include <vector>

#include "core/json.h"
#include "experiment/config.h"
#include "experiment/results.h"

namespace seereach::experiment {

struct ReportFiles {
  std::filesystem::path html, json, md;
};

// Computes everything from the stage results and writes the three files
// atomically; results.json is validated against its schema first.
Json BuildResults(const ExperimentConfig& config, const std::vector<DatasetResult>& datasets,
                  const std::vector<ModelResult>& models, const std::vector<CellResult>& cells, const RunFacts& facts);
ReportFiles WriteReport(const std::filesystem::path& out_dir, const ExperimentConfig& config,
                        const std::vector<DatasetResult>& datasets, const std::vector<ModelResult>& models,
                        const std::vector<CellResult>& cells, const RunFacts& facts);

}  // namespace seereach::experiment
