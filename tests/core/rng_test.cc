// Statistical and determinism checks of seereach::Rng. Seeds are fixed, so
// each test is deterministic; the tolerances are 5-sigma (or p = 0.001 for
// chi-square) bounds that a correct generator passes for almost every seed.

#include "core/rng.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <set>
#include <vector>

#include <gtest/gtest.h>

namespace seereach {
namespace {

constexpr int kDraws = 100000;

TEST(Rng, SameSeedAndStreamGiveTheSameSequence) {
  Rng a(42, 7), b(42, 7);
  for (int i = 0; i < 1000; ++i) {
    ASSERT_EQ(a.NextU64(), b.NextU64()) << "draw " << i;
  }
  Rng c(42, 7), d(42, 7);
  for (int i = 0; i < 1000; ++i) ASSERT_EQ(c.Normal(), d.Normal());
}

TEST(Rng, DifferentStreamsAndSeedsDiffer) {
  std::set<uint64_t> firsts;
  for (uint64_t stream = 0; stream < 100; ++stream) firsts.insert(Rng(1, stream).NextU64());
  for (uint64_t seed = 2; seed < 102; ++seed) firsts.insert(Rng(seed, 0).NextU64());
  EXPECT_EQ(firsts.size(), 200u);
  // Neighbouring streams are uncorrelated: the sample correlation of their
  // uniforms is within 5 / sqrt(n) of zero.
  Rng a(5, 0), b(5, 1);
  double sab = 0, sa = 0, sb = 0, saa = 0, sbb = 0;
  for (int i = 0; i < kDraws; ++i) {
    const double x = a.Uniform(), y = b.Uniform();
    sab += x * y;
    sa += x;
    sb += y;
    saa += x * x;
    sbb += y * y;
  }
  const double n = kDraws;
  const double corr =
      (sab / n - sa / n * sb / n) / std::sqrt((saa / n - sa / n * sa / n) * (sbb / n - sb / n * sb / n));
  EXPECT_LT(std::abs(corr), 5.0 / std::sqrt(n));
}

TEST(Rng, MixSeedSeparatesIds) {
  EXPECT_EQ(MixSeed(3, 4), MixSeed(3, 4));
  std::set<uint64_t> mixed;
  for (uint64_t id = 0; id < 1000; ++id) mixed.insert(MixSeed(3, id));
  EXPECT_EQ(mixed.size(), 1000u);
  EXPECT_NE(MixSeed(3, 4), MixSeed(4, 3));
}

TEST(Rng, UniformIsInUnitIntervalAndFlat) {
  Rng rng(11);
  constexpr int kBins = 20;
  std::vector<int> counts(kBins, 0);
  double sum = 0;
  for (int i = 0; i < kDraws; ++i) {
    const double u = rng.Uniform();
    ASSERT_GE(u, 0.0);
    ASSERT_LT(u, 1.0);
    sum += u;
    ++counts[static_cast<int>(u * kBins)];
  }
  // Mean of U(0,1) is 1/2 with sd 1/sqrt(12 n).
  EXPECT_NEAR(sum / kDraws, 0.5, 5.0 / std::sqrt(12.0 * kDraws));
  double chi2 = 0;
  const double expected = static_cast<double>(kDraws) / kBins;
  for (int c : counts) chi2 += (c - expected) * (c - expected) / expected;
  EXPECT_LT(chi2, 43.82);  // chi-square, 19 dof, p = 0.001
}

TEST(Rng, UniformRangeAndBernoulli) {
  Rng rng(12);
  int hits = 0;
  for (int i = 0; i < kDraws; ++i) {
    const double x = rng.Uniform(-2.0, 3.0);
    ASSERT_GE(x, -2.0);
    ASSERT_LT(x, 3.0);
    hits += rng.Bernoulli(0.3);
  }
  EXPECT_NEAR(static_cast<double>(hits) / kDraws, 0.3, 5.0 * std::sqrt(0.3 * 0.7 / kDraws));
}

TEST(Rng, NormalHasUnitMomentsAndGaussianMass) {
  Rng rng(13);
  double sum = 0, sum2 = 0, sum4 = 0;
  int within_one = 0;
  for (int i = 0; i < kDraws; ++i) {
    const double z = rng.Normal();
    ASSERT_TRUE(std::isfinite(z));
    sum += z;
    sum2 += z * z;
    sum4 += z * z * z * z;
    within_one += std::abs(z) < 1.0;
  }
  const double mean = sum / kDraws;
  const double var = sum2 / kDraws - mean * mean;
  EXPECT_NEAR(mean, 0.0, 5.0 / std::sqrt(kDraws));
  // The sample variance of N(0,1) has sd sqrt(2/n); kurtosis 3 has sd sqrt(96/n).
  EXPECT_NEAR(std::sqrt(var), 1.0, 5.0 * std::sqrt(0.5 / kDraws));
  EXPECT_NEAR(sum4 / kDraws, 3.0, 5.0 * std::sqrt(96.0 / kDraws));
  const double p1 = std::erf(1.0 / std::sqrt(2.0));  // 0.6827
  EXPECT_NEAR(static_cast<double>(within_one) / kDraws, p1, 5.0 * std::sqrt(p1 * (1 - p1) / kDraws));
}

TEST(Rng, NormalWithMeanAndSigma) {
  Rng rng(14);
  double sum = 0, sum2 = 0;
  for (int i = 0; i < kDraws; ++i) {
    const double x = rng.Normal(10.0, 0.5);
    sum += x;
    sum2 += x * x;
  }
  const double mean = sum / kDraws;
  EXPECT_NEAR(mean, 10.0, 5.0 * 0.5 / std::sqrt(kDraws));
  EXPECT_NEAR(std::sqrt(sum2 / kDraws - mean * mean), 0.5, 5.0 * 0.5 * std::sqrt(0.5 / kDraws));
}

// Normal()'s stream is fixed (the simulator's scenes and stored test
// expectations depend on it): the first draws of one seed, as hex literals.
TEST(Rng, NormalStreamIsUnchanged) {
  Rng rng(42, 7);
  const double expected[] = {0x1.9dd61fd4a5bbp-1, 0x1.69566ae435c51p-1, -0x1.7b6da4130399ap-4, -0x1.9c38291059093p+0,
                             0x1.8d511316849d9p+0};
  for (double e : expected) EXPECT_EQ(rng.Normal(), e);
}

double Phi(double z) { return 0.5 * std::erfc(-z / std::sqrt(2.0)); }

// Upper p = 0.001 point of chi-square with `dof` degrees of freedom
// (Wilson–Hilferty; within 0.1 % of the exact value for dof ≥ 30).
double ChiSquareLimit(double dof) {
  const double z = 3.0902;  // standard normal upper 0.001 point
  const double a = 2.0 / (9.0 * dof);
  return dof * std::pow(1.0 - a + z * std::sqrt(a), 3);
}

TEST(Rng, ZigguratIsDeterministicAndLeavesThePolarSpareAlone) {
  Rng a(42, 7), b(42, 7);
  for (int i = 0; i < 1000; ++i) ASSERT_EQ(a.ZigguratNormal(), b.ZigguratNormal()) << "draw " << i;
  // The bulk call gives exactly the single draws, tail and wedge draws included.
  Rng c(9), d(9);
  std::vector<double> bulk(100000);
  c.ZigguratNormals(bulk.data(), bulk.size());
  for (size_t i = 0; i < bulk.size(); ++i) ASSERT_EQ(bulk[i], d.ZigguratNormal()) << "draw " << i;
  EXPECT_EQ(c.NextU64(), d.NextU64());
  // Normal() keeps its second value of a pair across ziggurat draws.
  Rng e(3), f(3);
  e.Normal();
  e.ZigguratNormal();
  f.Normal();
  const double spare = f.Normal();
  EXPECT_EQ(e.Normal(), spare);
  EXPECT_NE(Rng(1).ZigguratNormal(), Rng(2).ZigguratNormal());
}

TEST(Rng, ZigguratHasGaussianMoments) {
  constexpr int n = 1000000;
  Rng rng(21);
  std::vector<double> z(n);
  rng.ZigguratNormals(z.data(), n);
  double s1 = 0, s2 = 0, s3 = 0, s4 = 0, lag = 0, lag_sq = 0;
  for (int i = 0; i < n; ++i) {
    ASSERT_TRUE(std::isfinite(z[i]));
    const double x2 = z[i] * z[i];
    s1 += z[i];
    s2 += x2;
    s3 += x2 * z[i];
    s4 += x2 * x2;
    if (i > 0) {
      lag += z[i] * z[i - 1];
      lag_sq += (x2 - 1.0) * (z[i - 1] * z[i - 1] - 1.0);
    }
  }
  // Sampling sds under N(0, 1): mean 1/√n, E z² √(2/n), E z³ √(15/n),
  // E z⁴ √(96/n); lag-1 products of z and of z² − 1: 1/√n and 2/√n.
  const double rn = std::sqrt(static_cast<double>(n));
  EXPECT_NEAR(s1 / n, 0.0, 5.0 / rn);
  EXPECT_NEAR(s2 / n, 1.0, 5.0 * std::sqrt(2.0) / rn);
  EXPECT_NEAR(s3 / n, 0.0, 5.0 * std::sqrt(15.0) / rn);
  EXPECT_NEAR(s4 / n, 3.0, 5.0 * std::sqrt(96.0) / rn);
  EXPECT_NEAR(lag / n, 0.0, 5.0 / rn);
  EXPECT_NEAR(lag_sq / n, 0.0, 5.0 * 2.0 / rn);
}

// Two-sided tail masses against erfc: |z| > 3 lies in the wedges of the
// bottom layers, |z| > 3.7 and > 4 only in the tail algorithm (beyond
// r ≈ 3.654), and the sign is fair out there too. 2·10⁷ draws give about
// 4300 beyond 3.7, enough to see the tail's shape.
TEST(Rng, ZigguratTailProbabilitiesMatchTheClosedForm) {
  constexpr int n = 20000000, chunk = 100000;
  const std::vector<double> thresholds = {1.0, 2.0, 3.0, 3.7, 4.0};
  std::vector<int> beyond(thresholds.size(), 0), positive(thresholds.size(), 0);
  std::vector<double> tail;  // |z| beyond 3.7
  Rng rng(22);
  std::vector<double> z(chunk);
  for (int done = 0; done < n; done += chunk) {
    rng.ZigguratNormals(z.data(), chunk);
    for (double x : z) {
      for (size_t t = 0; t < thresholds.size(); ++t) {
        if (std::abs(x) > thresholds[t]) {
          ++beyond[t];
          positive[t] += x > 0;
        }
      }
      if (std::abs(x) > 3.7) tail.push_back(std::abs(x));
    }
  }
  for (size_t t = 0; t < thresholds.size(); ++t) {
    const double p = std::erfc(thresholds[t] / std::sqrt(2.0));
    SCOPED_TRACE("t = " + std::to_string(thresholds[t]));
    EXPECT_NEAR(static_cast<double>(beyond[t]) / n, p, 5.0 * std::sqrt(p * (1 - p) / n));
    EXPECT_NEAR(positive[t], 0.5 * beyond[t], 5.0 * 0.5 * std::sqrt(static_cast<double>(beyond[t])));
  }
  // The shape beyond t = 3.7. Mean excess: E[|z| − t | |z| > t] = λ − t with
  // λ = φ(t)/Q(t) (inverse Mills ratio), variance 1 + t λ − λ².
  const double t = 3.7;
  const double q = 0.5 * std::erfc(t / std::sqrt(2.0));
  const double lambda = std::exp(-0.5 * t * t) / std::sqrt(2.0 * std::numbers::pi) / q;
  double excess = 0;
  for (double x : tail) excess += x - t;
  const double m = static_cast<double>(tail.size());
  EXPECT_NEAR(excess / m, lambda - t, 5.0 * std::sqrt((1.0 + t * lambda - lambda * lambda) / m));
  // Kolmogorov–Smirnov against P(|z| ≤ x | |z| > t) = 1 − erfc(x/√2) / erfc(t/√2).
  std::sort(tail.begin(), tail.end());
  double d = 0;
  for (size_t i = 0; i < tail.size(); ++i) {
    const double f = 1.0 - std::erfc(tail[i] / std::sqrt(2.0)) / (2.0 * q);
    d = std::max({d, std::abs(f - i / m), std::abs(f - (i + 1) / m)});
  }
  EXPECT_LT(d, 1.9495 / std::sqrt(m));  // KS, alpha = 0.001
}

// Against Φ over the whole line: chi-square over 1000 equiprobable bins
// (fine enough to see a wrong layer or wedge) and Kolmogorov–Smirnov.
TEST(Rng, ZigguratMatchesTheNormalCdf) {
  constexpr int n = 1000000, bins = 1000;
  Rng rng(23);
  std::vector<int> counts(bins, 0);
  std::vector<double> sample(100000);
  for (int i = 0; i < n; ++i) {
    const double z = rng.ZigguratNormal();
    if (i < static_cast<int>(sample.size())) sample[i] = z;
    ++counts[std::min(bins - 1, static_cast<int>(Phi(z) * bins))];
  }
  const double expected = static_cast<double>(n) / bins;
  double chi2 = 0;
  for (int c : counts) chi2 += (c - expected) * (c - expected) / expected;
  EXPECT_LT(chi2, ChiSquareLimit(bins - 1));
  std::sort(sample.begin(), sample.end());
  const double m = static_cast<double>(sample.size());
  double d = 0;
  for (size_t i = 0; i < sample.size(); ++i) {
    const double f = Phi(sample[i]);
    d = std::max({d, std::abs(f - i / m), std::abs(f - (i + 1) / m)});
  }
  EXPECT_LT(d, 1.9495 / std::sqrt(m));  // KS, alpha = 0.001
}

// Chi-square over n buckets; n = 3 and 10 do not divide 2^64, so a modulo
// without rejection would be biased (by a negligible amount here, but the
// test also catches off-by-one ranges and broken reductions).
void ExpectUniformInt(uint64_t n, double chi2_limit) {
  Rng rng(100 + n);
  std::vector<int> counts(n, 0);
  for (int i = 0; i < kDraws; ++i) {
    const uint64_t k = rng.UniformInt(n);
    ASSERT_LT(k, n);
    ++counts[k];
  }
  const double expected = static_cast<double>(kDraws) / static_cast<double>(n);
  double chi2 = 0;
  for (int c : counts) chi2 += (c - expected) * (c - expected) / expected;
  EXPECT_LT(chi2, chi2_limit) << "n = " << n;
  for (uint64_t k = 0; k < n; ++k) EXPECT_GT(counts[k], 0) << "value " << k << " never drawn";
}

TEST(Rng, UniformIntIsUnbiased) {
  ExpectUniformInt(3, 13.82);    // 2 dof, p = 0.001
  ExpectUniformInt(10, 27.88);   // 9 dof
  ExpectUniformInt(256, 330.5);  // 255 dof
  Rng rng(1);
  EXPECT_EQ(rng.UniformInt(1), 0u);
}

}  // namespace
}  // namespace seereach
