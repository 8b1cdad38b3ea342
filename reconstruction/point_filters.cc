#include "reconstruction/point_filters.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>

#if defined(__x86_64__)
#include <immintrin.h>
#endif

#include "core/error.h"
#include "core/flat_index.h"

namespace seereach {
namespace {

// 21 bits per axis: +-2 km at 2 mm cells.
constexpr int64_t kCellBias = int64_t{1} << 20;

struct CellIndex {
  int64_t x, y, z;
};

CellIndex CellOf(const Eigen::Vector3d& p, double inv) {
  return {static_cast<int64_t>(std::floor(p.x() * inv)), static_cast<int64_t>(std::floor(p.y() * inv)),
          static_cast<int64_t>(std::floor(p.z() * inv))};
}

uint64_t Key(const CellIndex& c) {
  auto part = [](int64_t v) { return static_cast<uint64_t>(v + kCellBias) & 0x1fffff; };
  return part(c.x) | part(c.y) << 21 | part(c.z) << 42;
}

// The distance pass of the k-nearest search: d2[j] = the squared distance
// of candidate j (bx, by, bz) to p, computed as (dx dx + dy dy) + dz dz in
// float with no FMA, so every path gives the same bits; d2[self] =
// infinity (self < 0: none); near = the j with d2[j] <= hint, ascending.
// Returns the size of near.
size_t DistancesPortable(const float* bx, const float* by, const float* bz, size_t n, const float p[3], int self,
                         float hint, float* d2, int* near) {
  // Through Eigen's packet code: GCC's -O2 cost model leaves this loop
  // scalar. The same operations in the same order, so the same bits.
  using Floats = Eigen::Map<const Eigen::ArrayXf>;
  const Eigen::Index size = static_cast<Eigen::Index>(n);
  Eigen::Map<Eigen::ArrayXf>(d2, size) =
      (Floats(bx, size) - p[0]).square() + (Floats(by, size) - p[1]).square() + (Floats(bz, size) - p[2]).square();
  if (self >= 0) d2[self] = std::numeric_limits<float>::infinity();
  size_t num_near = 0;
  for (size_t j = 0; j < n; ++j) {
    near[num_near] = static_cast<int>(j);
    num_near += d2[j] <= hint ? 1 : 0;
  }
  return num_near;
}

std::atomic<bool> g_avx512_allowed{true};

#if defined(__x86_64__)
// GCC 12's AVX-512 headers pass an undefined vector as the unused merge
// source of unmasked operations, which -Wmaybe-uninitialized reports.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
// The same with 16 lanes and AVX-512's compress store for near.
__attribute__((target("avx512f,popcnt"))) size_t DistancesAvx512(const float* bx, const float* by, const float* bz,
                                                                 size_t n, const float p[3], int self, float hint,
                                                                 float* d2, int* near) {
  const __m512 px = _mm512_set1_ps(p[0]), py = _mm512_set1_ps(p[1]), pz = _mm512_set1_ps(p[2]);
  auto lanes = [n](size_t j) { return static_cast<__mmask16>(n - j >= 16 ? 0xffffu : (1u << (n - j)) - 1u); };
  for (size_t j = 0; j < n; j += 16) {
    const __mmask16 m = lanes(j);
    const __m512 dx = _mm512_sub_ps(_mm512_maskz_loadu_ps(m, bx + j), px);
    const __m512 dy = _mm512_sub_ps(_mm512_maskz_loadu_ps(m, by + j), py);
    const __m512 dz = _mm512_sub_ps(_mm512_maskz_loadu_ps(m, bz + j), pz);
    // GCC contracts a plain multiply and add into an FMA here (C++'s
    // default -ffp-contract=fast), which would change the bits: the
    // explicitly rounded forms are never contracted.
    constexpr int kNearest = _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC;
    const __m512 d = _mm512_add_round_ps(
        _mm512_add_round_ps(_mm512_mul_round_ps(dx, dx, kNearest), _mm512_mul_round_ps(dy, dy, kNearest), kNearest),
        _mm512_mul_round_ps(dz, dz, kNearest), kNearest);
    _mm512_mask_storeu_ps(d2 + j, m, d);
  }
  if (self >= 0) d2[self] = std::numeric_limits<float>::infinity();
  const __m512 h = _mm512_set1_ps(hint);
  const __m512i iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  size_t num_near = 0;
  for (size_t j = 0; j < n; j += 16) {
    const __mmask16 m = lanes(j);
    const __mmask16 le = _mm512_mask_cmp_ps_mask(m, _mm512_maskz_loadu_ps(m, d2 + j), h, _CMP_LE_OQ);
    _mm512_mask_compressstoreu_epi32(near + num_near, le,
                                     _mm512_add_epi32(_mm512_set1_epi32(static_cast<int>(j)), iota));
    num_near += static_cast<size_t>(__builtin_popcount(le));
  }
  return num_near;
}

// The 16 smallest finite values of d2[idx[jj]] (idx null: d2[jj]) for jj <
// count, ascending, into best (+infinity past the number of finite ones):
// one sorted register, each candidate inserted without a branch (the lanes
// above it shift up one). A value equal to one already held goes after it,
// so the multiset, and the sorted sequence, is the insertion sort's.
__attribute__((target("avx512f"))) void SixteenSmallestAvx512(const float* d2, const int* idx, size_t count,
                                                              float best[16]) {
  __m512 b = _mm512_set1_ps(std::numeric_limits<float>::infinity());
  const __m512i up = _mm512_setr_epi32(0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14);
  for (size_t jj = 0; jj < count; ++jj) {
    const float d = d2[idx ? static_cast<size_t>(idx[jj]) : jj];
    const __m512 v = _mm512_set1_ps(d);
    // Lanes holding a larger value: a suffix, from d's place on (none for a
    // value not below the 16th, or a NaN).
    const __mmask16 above = _mm512_cmp_ps_mask(b, v, _CMP_GT_OQ);
    const __mmask16 at = static_cast<__mmask16>(above & ~(above << 1));
    b = _mm512_mask_blend_ps(above, b, _mm512_permutexvar_ps(up, b));
    b = _mm512_mask_mov_ps(b, at, v);
  }
  _mm512_storeu_ps(best, b);
}
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

bool CpuHasAvx512() {
  static const bool has = __builtin_cpu_supports("avx512f");
  return has && g_avx512_allowed.load(std::memory_order_relaxed);
}
#else
void SixteenSmallestAvx512(const float*, const int*, size_t, float*) {}
size_t DistancesAvx512(const float*, const float*, const float*, size_t, const float*, int, float, float*, int*) {
  return 0;
}
bool CpuHasAvx512() { return false; }
#endif

}  // namespace

void AllowAvx512NeighbourSearch(bool allowed) { g_avx512_allowed.store(allowed, std::memory_order_relaxed); }

std::vector<Eigen::Vector3d> VoxelCentroids(const std::vector<Eigen::Vector3d>& points, double voxel_size_m,
                                            std::vector<int>* voxel_of) {
  SEEREACH_CHECK(voxel_size_m > 0, "voxel size must be positive");
  FlatIndex index(points.size() / 4);
  const double inv = 1.0 / voxel_size_m;
  std::vector<Eigen::Vector3d> sum;
  std::vector<int> count;
  if (voxel_of) voxel_of->resize(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    bool inserted = false;
    const int v = index.Insert(Key(CellOf(points[i], inv)), &inserted);
    if (inserted) {
      sum.push_back(Eigen::Vector3d::Zero());
      count.push_back(0);
    }
    if (voxel_of) (*voxel_of)[i] = v;
    sum[v] += points[i];
    ++count[v];
  }
  for (size_t v = 0; v < sum.size(); ++v) sum[v] /= count[v];
  return sum;
}

std::vector<double> MeanNeighbourDistances(const std::vector<Eigen::Vector3d>& points, int k, double cell_size_m) {
  SEEREACH_CHECK(k >= 1 && static_cast<int>(points.size()) > k, "k-nearest search needs more than k points");
  SEEREACH_CHECK(cell_size_m > 0, "cell size must be positive");
  const double inv = 1.0 / cell_size_m;
  // Points bucketed by cell (counting sort over the cells in first-met order).
  FlatIndex cell_id(points.size() / 4);
  std::vector<CellIndex> cells;
  std::vector<int> cell_of(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const CellIndex c = CellOf(points[i], inv);
    bool inserted = false;
    cell_of[i] = cell_id.Insert(Key(c), &inserted);
    if (inserted) cells.push_back(c);
  }
  std::vector<int> start(cells.size() + 1, 0), members(points.size());
  for (int c : cell_of) ++start[c + 1];
  for (size_t c = 0; c < cells.size(); ++c) start[c + 1] += start[c];
  {
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (size_t i = 0; i < points.size(); ++i) members[fill[cell_of[i]]++] = static_cast<int>(i);
  }
  auto cell_members = [&](const CellIndex& c, std::vector<int>* out) {
    const int id = cell_id.Find(Key(c));
    if (id < 0) return;
    out->insert(out->end(), members.begin() + start[id], members.begin() + start[id + 1]);
  };

  std::vector<double> mean(points.size(), 0.0);
  std::vector<int> block, wide;
  // Coordinates relative to the cell's first point, in float: the distance
  // pass vectorises over 8 lanes (the neighbour distances are a few mm, so
  // float's 1e-7 relative rounding is far below anything the cut sees).
  std::vector<float> bx, by, bz, d2;
  std::vector<int> near;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  std::vector<double> best(k);  // the k smallest squared distances, ascending
  const bool avx512 = CpuHasAvx512();
  // The k nearest of `candidates` to p (their coordinates in bx/by/bz;
  // `self` = p's own position among them, or -1): the squared distances in
  // one vectorisable pass, then a sorted insertion of the few that beat the
  // current k-th. Returns the k-th squared distance (infinity with fewer than
  // k candidates) and the sum of the k distances. `hint` (squared) is a
  // guess of the k-th distance: when at least k candidates lie within it,
  // the k nearest are among them and only those are inserted (the same k,
  // so the same sum).
  auto gather = [&](const std::vector<int>& candidates) {
    bx.resize(candidates.size());
    by.resize(candidates.size());
    bz.resize(candidates.size());
    for (size_t n = 0; n < candidates.size(); ++n) {
      const Eigen::Vector3d q = points[candidates[n]] - origin;
      bx[n] = static_cast<float>(q.x());
      by[n] = static_cast<float>(q.y());
      bz[n] = static_cast<float>(q.z());
    }
  };
  auto k_nearest = [&](const Eigen::Vector3d& p, int self, double hint, double* sum) {
    const size_t n = bx.size();
    d2.resize(n);
    near.resize(n);
    const Eigen::Vector3d rel = p - origin;
    const float pf[3] = {static_cast<float>(rel.x()), static_cast<float>(rel.y()), static_cast<float>(rel.z())};
    const size_t num_near = (avx512 ? DistancesAvx512 : DistancesPortable)(
        bx.data(), by.data(), bz.data(), n, pf, self, static_cast<float>(hint), d2.data(), near.data());
    const bool use_near = num_near >= static_cast<size_t>(k);
    const size_t count = use_near ? num_near : n;
    int filled = 0;
    if (avx512 && k <= 16) {
      float smallest[16];
      SixteenSmallestAvx512(d2.data(), use_near ? near.data() : nullptr, count, smallest);
      while (filled < k && std::isfinite(smallest[filled])) {
        best[filled] = smallest[filled];
        ++filled;
      }
    } else {
      for (size_t jj = 0; jj < count; ++jj) {
        const double d = d2[use_near ? static_cast<size_t>(near[jj]) : jj];
        if (filled == k && !(d < best[k - 1])) continue;
        if (!std::isfinite(d)) continue;
        int pos = filled < k ? filled++ : k - 1;
        while (pos > 0 && best[pos - 1] > d) {
          best[pos] = best[pos - 1];
          --pos;
        }
        best[pos] = d;
      }
    }
    if (filled < k) return std::numeric_limits<double>::infinity();
    double s = 0;
    for (int m = 0; m < k; ++m) s += std::sqrt(best[m]);
    *sum = s;
    return best[k - 1];
  };
  std::vector<CellIndex> neighbours;
  for (int64_t dz = -1; dz <= 1; ++dz) {
    for (int64_t dy = -1; dy <= 1; ++dy) {
      for (int64_t dx = -1; dx <= 1; ++dx) {
        if (dx != 0 || dy != 0 || dz != 0) neighbours.push_back({dx, dy, dz});
      }
    }
  }
  std::stable_sort(neighbours.begin(), neighbours.end(), [](const CellIndex& a, const CellIndex& b) {
    return std::abs(a.x) + std::abs(a.y) + std::abs(a.z) < std::abs(b.x) + std::abs(b.y) + std::abs(b.z);
  });
  double hint = std::numeric_limits<double>::infinity();
  for (size_t c = 0; c < cells.size(); ++c) {
    const CellIndex& cell = cells[c];
    // The cell's own points first (so a point's own position is known),
    // then the faces, edges and corners: near candidates first make the
    // running k-th distance small early, so the far ones fail one compare.
    block.assign(members.begin() + start[c], members.begin() + start[c + 1]);
    for (const CellIndex& d : neighbours) cell_members({cell.x + d.x, cell.y + d.y, cell.z + d.z}, &block);
    origin = points[members[start[c]]];
    gather(block);
    for (int m = start[c]; m < start[c + 1]; ++m) {
      const int i = members[m];
      const Eigen::Vector3d& p = points[i];
      // Distance from p to the border of the searched block of cells
      // [cell - r, cell + r]: no unsearched point is closer than that.
      auto clearance = [&](int64_t r) {
        const Eigen::Vector3d lo(static_cast<double>(cell.x - r), static_cast<double>(cell.y - r),
                                 static_cast<double>(cell.z - r));
        const Eigen::Vector3d q = p * inv;
        const double to_lo = (q - lo).minCoeff();
        const double to_hi = (lo.array() + static_cast<double>(2 * r + 1) - q.array()).minCoeff();
        return std::min(to_lo, to_hi) * cell_size_m;
      };
      double sum = 0;
      double kth = k_nearest(p, m - start[c], hint, &sum);
      // Neighbouring points have similar k-th distances: the last one, 1.2x
      // wider, is the next point's guess (measured: 1.1-1.2x is fastest).
      if (std::isfinite(kth)) hint = 1.44 * kth;
      if (kth <= clearance(1) * clearance(1)) {
        mean[i] = sum / k;
        continue;
      }
      // Rare: widen this point's search shell by shell.
      for (int64_t r = 2;; ++r) {
        wide.clear();
        const bool all_points = std::pow(2.0 * static_cast<double>(r) + 1, 3) > static_cast<double>(cells.size());
        if (all_points) {
          wide.resize(points.size());
          for (size_t j = 0; j < points.size(); ++j) wide[j] = static_cast<int>(j);
        } else {
          for (int64_t dz = -r; dz <= r; ++dz) {
            for (int64_t dy = -r; dy <= r; ++dy) {
              for (int64_t dx = -r; dx <= r; ++dx) cell_members({cell.x + dx, cell.y + dy, cell.z + dz}, &wide);
            }
          }
        }
        const auto self = std::find(wide.begin(), wide.end(), i);
        gather(wide);
        kth = k_nearest(p, self == wide.end() ? -1 : static_cast<int>(self - wide.begin()), hint, &sum);
        if (all_points || kth <= clearance(r) * clearance(r)) break;
      }
      gather(block);
      mean[i] = sum / k;
    }
  }
  return mean;
}

std::vector<char> StatisticalInliers(const std::vector<Eigen::Vector3d>& points, int k, double stddev_mult,
                                     double cell_size_m) {
  const std::vector<double> distances = MeanNeighbourDistances(points, k, cell_size_m);
  double sum = 0, sq_sum = 0;
  for (double d : distances) {
    sum += d;
    sq_sum += d * d;
  }
  const double n = static_cast<double>(distances.size());
  const double mean = sum / n;
  const double variance = std::max(0.0, (sq_sum - sum * sum / n) / (n - 1));
  const double threshold = mean + stddev_mult * std::sqrt(variance);
  std::vector<char> keep(points.size());
  for (size_t i = 0; i < points.size(); ++i) keep[i] = distances[i] <= threshold ? 1 : 0;
  return keep;
}

}  // namespace seereach
