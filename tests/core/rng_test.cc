// Statistical and determinism checks of seereach::Rng. Seeds are fixed, so
// each test is deterministic; the tolerances are 5-sigma (or p = 0.001 for
// chi-square) bounds that a correct generator passes for almost every seed.

#include "core/rng.h"

#include <cmath>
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
    sab += x * y; sa += x; sb += y; saa += x * x; sbb += y * y;
  }
  const double n = kDraws;
  const double corr = (sab / n - sa / n * sb / n) /
                      std::sqrt((saa / n - sa / n * sa / n) * (sbb / n - sb / n * sb / n));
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
