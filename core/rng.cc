#include "core/rng.h"

#include <bit>
#include <cmath>
#include <numbers>

namespace seereach {
namespace {

uint64_t SplitMix64(uint64_t* x) {
  uint64_t z = (*x += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

uint64_t Rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

// Ziggurat for the half-normal f(x) = exp(-x²/2), x ≥ 0 (Marsaglia & Tsang,
// "The Ziggurat Method for Generating Random Variables", J. Stat. Softw.
// 5(8), 2000). The region under f is covered by kZigguratLayers pieces of
// equal area v: layer 0 is the rectangle [0, r] × [0, f(r)] plus the tail
// x > r; layer i ≥ 1 is the rectangle [0, x_i] × [f(x_i), f(x_{i+1})], with
// x_1 = r > x_2 > … > x_{N-1} and x_N = 0 (f = 1). A draw picks a layer
// uniformly and a point uniformly in it; most points are under f for any
// height (x < x_{i+1}), so most draws cost one NextU64.
constexpr int kZigguratLayers = 256;

struct ZigguratTables {
  double r = 0;
  // The x range of layer i: x_i, and for layer 0 v / f(r), the width of a
  // rectangle of height f(r) and area v (its part beyond r maps to the tail).
  double width[kZigguratLayers];
  // x_{i+1} / width[i] (r / width[0]): points at a smaller fraction of the
  // width are under f whatever their height.
  double inner[kZigguratLayers];
  // f at the bottom and the top of layer i ≥ 1.
  double f_low[kZigguratLayers], f_high[kZigguratLayers];
};

double HalfGauss(double x) { return std::exp(-0.5 * x * x); }

// Climbs the layers for a given r (x[1..N-1], area v each) and returns the
// area left above the last one minus v: positive when r is too large (thin
// layers never reach f = 1), negative when too small (they overshoot).
double ZigguratResidual(double r, double* v, double* x) {
  *v = r * HalfGauss(r) + std::sqrt(std::numbers::pi / 2.0) * std::erfc(r / std::sqrt(2.0));
  x[1] = r;
  for (int i = 1; i < kZigguratLayers - 1; ++i) {
    const double f_next = HalfGauss(x[i]) + *v / x[i];
    if (f_next >= 1.0) return -1.0;
    x[i + 1] = std::sqrt(-2.0 * std::log(f_next));
  }
  return x[kZigguratLayers - 1] * (1.0 - HalfGauss(x[kZigguratLayers - 1])) - *v;
}

ZigguratTables BuildZigguratTables() {
  double x[kZigguratLayers + 1];
  double v = 0;
  // Bisection on r: the residual is negative at 2 and positive at 6.
  double lo = 2.0, hi = 6.0;
  for (int it = 0; it < 200 && lo < hi; ++it) {
    const double mid = 0.5 * (lo + hi);
    if (mid <= lo || mid >= hi) break;
    (ZigguratResidual(mid, &v, x) > 0 ? hi : lo) = mid;
  }
  // hi leaves the top layer at least v, so the layers reach f = 1; the
  // excess is at the level of the last bit of r.
  ZigguratResidual(hi, &v, x);
  x[kZigguratLayers] = 0.0;
  ZigguratTables t;
  t.r = hi;
  t.width[0] = v / HalfGauss(hi);
  t.inner[0] = hi / t.width[0];
  t.f_low[0] = t.f_high[0] = 0.0;  // layer 0 never uses them
  for (int i = 1; i < kZigguratLayers; ++i) {
    t.width[i] = x[i];
    t.inner[i] = x[i + 1] / x[i];
    t.f_low[i] = HalfGauss(x[i]);
    t.f_high[i] = i + 1 < kZigguratLayers ? HalfGauss(x[i + 1]) : 1.0;
  }
  return t;
}

const ZigguratTables& Ziggurat() {
  static const ZigguratTables tables = BuildZigguratTables();
  return tables;
}

// x with its sign bit set from bit 8 of `bits`: branch-free, since the sign
// is a coin flip that a branch would mispredict half the time.
inline double WithSign(double x, uint64_t bits) {
  return std::bit_cast<double>(std::bit_cast<uint64_t>(x) ^ ((bits & 0x100) << 55));
}

// One draw: 8 bits pick the layer, 1 the sign, the top 52 the position.
inline double DrawZiggurat(Rng& rng, const ZigguratTables& t) {
  for (;;) {
    const uint64_t bits = rng.NextU64();
    const int layer = static_cast<int>(bits & 0xFF);
    // Through int64: the conversion of a uint64 that may use the top bit costs a branch.
    const double u = static_cast<double>(static_cast<int64_t>(bits >> 12)) * 0x1.0p-52;
    const double x = u * t.width[layer];
    if (u < t.inner[layer]) [[likely]]
      return WithSign(x, bits);
    if (layer == 0) {
      // The tail x > r (Marsaglia 1964): r + e with e ~ Exp(r) accepted
      // with probability exp(-e²/2). 1 - Uniform() is in (0, 1].
      double e, y;
      do {
        e = -std::log(1.0 - rng.Uniform()) / t.r;
        y = -std::log(1.0 - rng.Uniform());
      } while (2.0 * y <= e * e);
      return WithSign(t.r + e, bits);
    }
    // The wedge between x_{i+1} and x_i: a uniform height in the layer, kept
    // when under f; otherwise start again with a new layer.
    const double y = t.f_low[layer] + rng.Uniform() * (t.f_high[layer] - t.f_low[layer]);
    if (y < HalfGauss(x)) return WithSign(x, bits);
  }
}

}  // namespace

uint64_t MixSeed(uint64_t seed, uint64_t id) {
  uint64_t x = seed ^ Rotl(id * 0xD1B54A32D192ED03ull + 0x8CB92BA72F3D8DD7ull, 17);
  return SplitMix64(&x);
}

Rng::Rng(uint64_t seed, uint64_t stream) {
  uint64_t x = MixSeed(seed, stream);
  for (uint64_t& s : state_) s = SplitMix64(&x);
}

// xoshiro256** (Blackman & Vigna): fast, 256-bit state, well tested.
uint64_t Rng::NextU64() {
  const uint64_t result = Rotl(state_[1] * 5, 7) * 9;
  const uint64_t t = state_[1] << 17;
  state_[2] ^= state_[0];
  state_[3] ^= state_[1];
  state_[1] ^= state_[2];
  state_[0] ^= state_[3];
  state_[2] ^= t;
  state_[3] = Rotl(state_[3], 45);
  return result;
}

double Rng::Uniform() { return static_cast<double>(NextU64() >> 11) * 0x1.0p-53; }

uint64_t Rng::UniformInt(uint64_t n) {
  if (n == 0) return 0;
  // Rejection sampling removes modulo bias.
  const uint64_t limit = UINT64_MAX - UINT64_MAX % n;
  uint64_t x;
  do {
    x = NextU64();
  } while (x >= limit);
  return x % n;
}

double Rng::Normal() {
  if (has_spare_) {
    has_spare_ = false;
    return spare_;
  }
  double u, v, s;
  do {
    u = 2.0 * Uniform() - 1.0;
    v = 2.0 * Uniform() - 1.0;
    s = u * u + v * v;
  } while (s >= 1.0 || s == 0.0);
  const double m = std::sqrt(-2.0 * std::log(s) / s);
  spare_ = v * m;
  has_spare_ = true;
  return u * m;
}

double Rng::ZigguratNormal() { return DrawZiggurat(*this, Ziggurat()); }

void Rng::ZigguratNormals(double* out, size_t n) {
  const ZigguratTables& t = Ziggurat();
  for (size_t i = 0; i < n; ++i) out[i] = DrawZiggurat(*this, t);
}

}  // namespace seereach
