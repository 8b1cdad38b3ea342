// The report's statistics against independent expectations: the bootstrap
// interval of a Bernoulli mean covers the true p about 95 % of the time and
// is about as wide as the normal approximation's; a paired bootstrap
// removes the shared per-episode variation an unpaired one keeps; the
// two-level (seeds and episodes) interval carries the seed-to-seed spread;
// ratios;
// the rule decisions at their edges; Pareto non-dominance on a hand case.

#include <cmath>
#include <cstdio>
#include <vector>

#include <gtest/gtest.h>

#include "core/rng.h"
#include "experiment/stats.h"

namespace seereach::experiment {
namespace {

BootstrapOptions Options(uint64_t seed, int resamples = 1000) {
  BootstrapOptions o;
  o.resamples = resamples;
  o.seed = seed;
  o.confidence = 0.95;
  return o;
}

TEST(Bootstrap, BernoulliMeanIntervalCoversTheTrueRate) {
  const double p = 0.3;
  const int n = 200, datasets = 300;
  Rng rng(42);
  int covered = 0;
  double width_ratio = 0.0;
  for (int k = 0; k < datasets; ++k) {
    std::vector<double> x(n);
    for (double& v : x) v = rng.Bernoulli(p) ? 1.0 : 0.0;
    const Interval i = BootstrapMean(x, Options(static_cast<uint64_t>(k) + 1, 500));
    covered += i.lo <= p && p <= i.hi;
    // Normal approximation (Wald) at the sample's own rate.
    const double half = 1.959964 * std::sqrt(i.estimate * (1.0 - i.estimate) / n);
    width_ratio += (i.hi - i.lo) / (2.0 * half) / datasets;
  }
  const double coverage = static_cast<double>(covered) / datasets;
  // 300 replicates: the binomial standard error of a 0.95 coverage is 0.013.
  EXPECT_GT(coverage, 0.90);
  EXPECT_LT(coverage, 0.99);
  EXPECT_NEAR(width_ratio, 1.0, 0.08);
}

TEST(Bootstrap, ConstantSampleHasADegenerateInterval) {
  const Interval i = BootstrapMean(std::vector<double>(50, 1.0), Options(3));
  EXPECT_EQ(i.n, 50);
  EXPECT_DOUBLE_EQ(i.estimate, 1.0);
  EXPECT_DOUBLE_EQ(i.lo, 1.0);
  EXPECT_DOUBLE_EQ(i.hi, 1.0);
  EXPECT_FALSE(BootstrapMean({}, Options(3)).valid());
}

TEST(Bootstrap, SameSeedSameIntervalOtherSeedOther) {
  std::vector<double> x;
  for (int i = 0; i < 40; ++i) x.push_back(i % 3 == 0 ? 1.0 : 0.0);
  const Interval a = BootstrapMean(x, Options(7)), b = BootstrapMean(x, Options(7)), c = BootstrapMean(x, Options(8));
  EXPECT_EQ(a.lo, b.lo);
  EXPECT_EQ(a.hi, b.hi);
  EXPECT_TRUE(a.lo != c.lo || a.hi != c.hi);
}

TEST(Bootstrap, PairedDifferenceRemovesTheSharedEpisodeVariation) {
  // Each episode has a large shared difficulty; policy a is 0.2 better on
  // every episode up to a small noise.
  Rng rng(5);
  const int n = 100;
  std::vector<double> a(n), b(n);
  for (int i = 0; i < n; ++i) {
    const double difficulty = rng.Normal(0.0, 1.0);
    b[i] = difficulty;
    a[i] = difficulty + 0.2 + rng.Normal(0.0, 0.05);
  }
  const Interval paired = PairedBootstrapDifference(a, b, Options(1));
  const Interval unpaired = UnpairedBootstrapDifference(a, b, Options(1));
  EXPECT_NEAR(paired.estimate, 0.2, 0.02);
  EXPECT_NEAR(unpaired.estimate, paired.estimate, 1e-12);
  EXPECT_GT(paired.lo, 0.15);
  EXPECT_LT(paired.hi, 0.25);
  // Unpaired: the 1.0 spread of each sample swamps the 0.2 difference
  // (standard error about sqrt(2/100) = 0.14).
  EXPECT_LT(unpaired.lo, 0.0);
  EXPECT_GT(unpaired.hi - unpaired.lo, 5.0 * (paired.hi - paired.lo));
  EXPECT_THROW(PairedBootstrapDifference({1.0}, {1.0, 2.0}, Options(1)), std::invalid_argument);
}

// Five training seeds whose success rates differ (drawn from U(0.3, 0.9),
// mean 0.6), 100 episodes each: the two-level interval covers the recipe's
// mean rate about 95 % of the time; the bootstrap over episodes of the
// seed-averaged episodes, which ignores the seed-to-seed spread, rarely does.
TEST(Bootstrap, TwoLevelIntervalCarriesTheSeedToSeedSpread) {
  const int seeds = 5, n = 100, datasets = 300;
  Rng rng(11);
  int two_level = 0, episodes_only = 0;
  for (int k = 0; k < datasets; ++k) {
    std::vector<std::vector<double>> x(seeds, std::vector<double>(n));
    std::vector<double> averaged(n, 0.0);
    for (auto& row : x) {
      const double p = rng.Uniform(0.3, 0.9);
      for (int e = 0; e < n; ++e) {
        row[e] = rng.Bernoulli(p) ? 1.0 : 0.0;
        averaged[e] += row[e] / seeds;
      }
    }
    const Interval t = TwoLevelBootstrapMean(x, Options(static_cast<uint64_t>(k) + 1, 500));
    const Interval e = BootstrapMean(averaged, Options(static_cast<uint64_t>(k) + 1, 500));
    EXPECT_NEAR(t.estimate, e.estimate, 1e-12);
    EXPECT_EQ(t.n, n);
    two_level += t.lo <= 0.6 && 0.6 <= t.hi;
    episodes_only += e.lo <= 0.6 && 0.6 <= e.hi;
  }
  std::printf("coverage of the recipe's mean: two-level %d / %d, episodes only %d / %d\n", two_level, datasets,
              episodes_only, datasets);
  // A percentile bootstrap over 5 seeds is a little narrow ((n-1)/n of the
  // variance); the episode-only interval is about 3.5x too narrow.
  EXPECT_GT(two_level, 0.85 * datasets);
  EXPECT_LT(episodes_only, 0.6 * datasets);
}

TEST(Bootstrap, TwoLevelWithOneSeedIsTheBootstrapOverEpisodes) {
  Rng rng(3);
  std::vector<double> x(400);
  for (double& v : x) v = rng.Bernoulli(0.4) ? 1.0 : 0.0;
  const Interval one = TwoLevelBootstrapMean({x}, Options(9, 2000)), plain = BootstrapMean(x, Options(9, 2000));
  EXPECT_DOUBLE_EQ(one.estimate, plain.estimate);
  EXPECT_NEAR(one.hi - one.lo, plain.hi - plain.lo, 0.1 * (plain.hi - plain.lo));
  // Missing values are left out of the mean, not counted as 0.
  std::vector<double> y = {1.0, NAN, 0.0, 1.0};
  EXPECT_DOUBLE_EQ(TwoLevelBootstrapMean({y}, Options(1)).estimate, 2.0 / 3.0);
  EXPECT_THROW(TwoLevelBootstrapMean({{1.0, 0.0}, {1.0}}, Options(1)), std::invalid_argument);
  EXPECT_FALSE(TwoLevelBootstrapMean({}, Options(1)).valid());
}

// Two policies, three seeds each, on episodes of shared difficulty: the
// paired two-level difference removes the episodes' shared variation, the
// unpaired one keeps it; both are centred on the true 0.2.
TEST(Bootstrap, TwoLevelPairedDifferenceRemovesTheSharedEpisodeVariation) {
  Rng rng(8);
  const int n = 200;
  std::vector<double> difficulty(n);
  for (double& d : difficulty) d = rng.Uniform(0.0, 1.0);
  std::vector<std::vector<double>> a(3, std::vector<double>(n)), b(3, std::vector<double>(n));
  for (int s = 0; s < 3; ++s) {
    for (int e = 0; e < n; ++e) {
      a[s][e] = difficulty[e] + 0.2 + rng.Normal(0.0, 0.02);
      b[s][e] = difficulty[e] + rng.Normal(0.0, 0.02);
    }
  }
  const Interval paired = TwoLevelBootstrapDifference(a, b, true, Options(4));
  const Interval unpaired = TwoLevelBootstrapDifference(a, b, false, Options(4));
  EXPECT_NEAR(paired.estimate, 0.2, 0.01);
  EXPECT_DOUBLE_EQ(paired.estimate, unpaired.estimate);
  EXPECT_LT(5.0 * (paired.hi - paired.lo), unpaired.hi - unpaired.lo);
  EXPECT_LT(paired.lo, 0.2);
  EXPECT_GT(paired.hi, 0.2);
  EXPECT_THROW(TwoLevelBootstrapDifference(a, {{1.0}}, true, Options(4)), std::invalid_argument);
}

TEST(Bootstrap, RatioIsTheRatioOfSumsAndResamplesPairsTogether) {
  // Demos with 1..10 frames, every frame correct half the time exactly.
  std::vector<double> num, den;
  for (int k = 1; k <= 10; ++k) {
    den.push_back(2.0 * k);
    num.push_back(static_cast<double>(k));
  }
  const Interval r = BootstrapRatio(num, den, Options(2));
  EXPECT_DOUBLE_EQ(r.estimate, 0.5);
  EXPECT_DOUBLE_EQ(r.lo, 0.5);
  EXPECT_DOUBLE_EQ(r.hi, 0.5);
  // Unequal demos: the estimate is sum/sum, not the mean of the ratios.
  const Interval u = BootstrapRatio({1.0, 0.0}, {1.0, 3.0}, Options(2));
  EXPECT_DOUBLE_EQ(u.estimate, 0.25);
  EXPECT_FALSE(BootstrapRatio({0.0}, {0.0}, Options(2)).valid());
}

Interval At(double lo, double hi) {
  Interval i;
  i.estimate = (lo + hi) / 2;
  i.lo = lo;
  i.hi = hi;
  i.n = 10;
  return i;
}

TEST(Decide, ThresholdAndComparisonRules) {
  EXPECT_EQ(Decide("at_least", At(0.71, 0.9), 0.7), Outcome::kSupported);
  EXPECT_EQ(Decide("at_least", At(0.6, 0.69), 0.7), Outcome::kRefuted);
  EXPECT_EQ(Decide("at_least", At(0.6, 0.8), 0.7), Outcome::kInconclusive);
  EXPECT_EQ(Decide("at_most", At(10, 90), 100), Outcome::kSupported);
  EXPECT_EQ(Decide("at_most", At(101, 130), 100), Outcome::kRefuted);
  // greater by a margin: the difference's whole interval above it.
  EXPECT_EQ(Decide("greater", At(0.01, 0.2), 0.0), Outcome::kSupported);
  EXPECT_EQ(Decide("greater", At(-0.2, 0.0), 0.0), Outcome::kRefuted);
  EXPECT_EQ(Decide("greater", At(-0.1, 0.1), 0.0), Outcome::kInconclusive);
  EXPECT_EQ(Decide("less", At(-0.3, -0.01), 0.0), Outcome::kSupported);
  EXPECT_EQ(Decide("less", At(0.0, 0.2), 0.0), Outcome::kRefuted);
  // not worse by more than 0.1.
  EXPECT_EQ(Decide("not_worse", At(-0.05, 0.1), 0.1), Outcome::kSupported);
  EXPECT_EQ(Decide("not_worse", At(-0.4, -0.15), 0.1), Outcome::kRefuted);
  EXPECT_EQ(Decide("not_worse", At(-0.2, 0.0), 0.1), Outcome::kInconclusive);
  EXPECT_EQ(Decide("at_least", Interval{}, 0.5), Outcome::kNoData);
  EXPECT_THROW(Decide("bigger", At(0, 1), 0), std::invalid_argument);
}

TEST(Decide, HypothesisCombinesItsRules) {
  using O = Outcome;
  EXPECT_EQ(Combine({O::kSupported, O::kSupported}), O::kSupported);
  EXPECT_EQ(Combine({O::kSupported, O::kRefuted, O::kNoData}), O::kRefuted);
  EXPECT_EQ(Combine({O::kSupported, O::kInconclusive}), O::kInconclusive);
  EXPECT_EQ(Combine({O::kSupported, O::kNoData}), O::kNoData);
}

TEST(Pareto, NonDominatedPointsOfAHandCase) {
  // (latency, success)
  const std::vector<double> cost = {1.0, 2.0, 2.0, 3.0, 0.5, 1.0, 4.0};
  const std::vector<double> benefit = {0.5, 0.7, 0.6, 0.7, 0.2, 0.5, 0.9};
  const std::vector<bool> front = NonDominated(cost, benefit);
  // 0 and 5 are equal (neither dominates the other); 2 is dominated by 1;
  // 3 by 1 (as successful, slower); 4, 1, 6 trade latency for success.
  EXPECT_EQ(front, (std::vector<bool>{true, true, false, false, true, true, true}));
  EXPECT_THROW(NonDominated({1.0}, {}), std::invalid_argument);
}

}  // namespace
}  // namespace seereach::experiment
