#pragma once
// The statistics of the experiment report: percentile-bootstrap intervals
// of means and ratios over episodes (paired when two policies ran the same
// episodes), the decision of a pre-registered rule from an interval, and
// the Pareto front of success against latency. Seeded: the same inputs and
// seed give the same intervals.

#include <cstdint>
#include <string>
#include <vector>

#include "core/json.h"

namespace seereach::experiment {

struct Interval {
  double estimate = 0.0;  // the statistic on the sample itself
  double lo = 0.0, hi = 0.0;
  int n = 0;  // sample size (episodes, demos); 0 = no data
  bool valid() const { return n > 0; }
  Json ToJson() const;
};

struct BootstrapOptions {
  int resamples = 2000;
  uint64_t seed = 1;
  double confidence = 0.95;
};

// Mean of x with a percentile-bootstrap interval over its elements.
Interval BootstrapMean(const std::vector<double>& x, const BootstrapOptions& options);
// sum(num) / sum(den), resampling (num_i, den_i) pairs together (a cluster
// bootstrap: demos with several frames each).
Interval BootstrapRatio(const std::vector<double>& num, const std::vector<double>& den,
                        const BootstrapOptions& options);
// mean(a - b) over paired elements (the same episodes), resampling pairs.
Interval PairedBootstrapDifference(const std::vector<double>& a, const std::vector<double>& b,
                                   const BootstrapOptions& options);
// mean(a) - mean(b) for independent samples (different episodes), each
// resampled on its own.
Interval UnpairedBootstrapDifference(const std::vector<double>& a, const std::vector<double>& b,
                                     const BootstrapOptions& options);

// Training seeds x episodes: x[s][e] is episode e's value under seed s,
// NaN where it has none. The estimate is the mean of every present value;
// the interval resamples seeds and, within the resample, episodes (a
// two-level bootstrap), so it carries the seed-to-seed spread as well as
// the episode-to-episode one. Rows must have equal length. With one seed it
// is the bootstrap over episodes.
Interval TwoLevelBootstrapMean(const std::vector<std::vector<double>>& x, const BootstrapOptions& options);
// mean(a) - mean(b). paired: the columns are the same episodes, resampled
// together for both sides (each side's seeds resampled on their own, since
// two policies' seeds are unrelated); unpaired: each side resampled alone.
Interval TwoLevelBootstrapDifference(const std::vector<std::vector<double>>& a,
                                     const std::vector<std::vector<double>>& b, bool paired,
                                     const BootstrapOptions& options);

// Outcome of a rule: an interval for the metric (at_least / at_most against
// `value`) or for the difference cell - baseline (greater / less / not_worse
// by the margin `value`).
enum class Outcome { kSupported, kRefuted, kInconclusive, kNoData };
const char* OutcomeName(Outcome outcome);
Outcome Decide(const std::string& test, const Interval& interval, double value);
// All rules of a hypothesis: supported when every rule is, refuted when any
// is, no data when any has none, else inconclusive.
Outcome Combine(const std::vector<Outcome>& outcomes);

// Points (cost x, benefit y): true where no other point has x' <= x and
// y' >= y with one of them strict.
std::vector<bool> NonDominated(const std::vector<double>& cost, const std::vector<double>& benefit);

}  // namespace seereach::experiment
