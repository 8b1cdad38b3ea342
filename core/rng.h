#pragma once
// Seeded random numbers that give the same sequence on every platform and
// standard library. std::normal_distribution and friends are
// implementation-defined, so seereach draws through its own transforms.
//
// Streams: Rng(seed, stream) gives an independent sequence per item (view,
// bunch, sample block), so results do not depend on thread scheduling.
//
// Draw once per statement. C++ leaves the order of two draws inside one
// expression to the compiler (a constructor's or a function's arguments, the
// operands of + or *), and GCC and clang differ: Eigen::Vector3d(
// rng.Uniform(), rng.Uniform(), rng.Uniform()) fills z first under GCC and x
// first under clang. Where the simulator and the synthetic sessions had such
// expressions they now draw in GCC's order (right to left), so a seed keeps
// the scene of every figure made with it; the digest tests
// (*.ASeedGivesTheSame*OnEveryCompiler) hold the order on every compiler,
// and scripts/check-rng-order (rng_order_test) finds a statement that draws
// twice. A braced list, {rng.Uniform(), rng.Uniform()}, is evaluated left to
// right by the standard; such a statement says so in an "rng-order:" comment.

#include <cstddef>
#include <cstdint>

namespace seereach {

class Rng {
 public:
  explicit Rng(uint64_t seed, uint64_t stream = 0);

  uint64_t NextU64();
  // Uniform in [0, 1).
  double Uniform();
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Uniform integer in [0, n).
  uint64_t UniformInt(uint64_t n);
  // Standard normal (Marsaglia polar method, deterministic). Its stream is
  // fixed: the simulator's scenes and many tests depend on it.
  double Normal();
  double Normal(double mean, double sigma) { return mean + sigma * Normal(); }
  // Standard normal by the ziggurat method (Marsaglia & Tsang 2000, 256
  // layers): usually one NextU64, a multiply and a compare per draw, about
  // 3x faster than Normal(). A different stream from Normal(); it does not
  // touch Normal()'s spare, so the two may be mixed.
  double ZigguratNormal();
  // n successive ZigguratNormal() draws (the same values), without a call per draw.
  void ZigguratNormals(double* out, size_t n);
  bool Bernoulli(double p) { return Uniform() < p; }

 private:
  uint64_t state_[4];
  bool has_spare_ = false;
  double spare_ = 0.0;
};

// Mixes a seed and any number of ids into a new seed (SplitMix64 finaliser).
uint64_t MixSeed(uint64_t seed, uint64_t id);

}  // namespace seereach
