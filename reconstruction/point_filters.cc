#include "reconstruction/point_filters.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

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

}  // namespace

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
    const Eigen::Vector3d rel = p - origin;
    const float px = static_cast<float>(rel.x()), py = static_cast<float>(rel.y()), pz = static_cast<float>(rel.z());
    // Through Eigen's packet code: GCC's -O2 cost model leaves this loop
    // scalar. The same operations in the same order, so the same bits.
    using Floats = Eigen::Map<const Eigen::ArrayXf>;
    const Eigen::Index size = static_cast<Eigen::Index>(n);
    Eigen::Map<Eigen::ArrayXf>(d2.data(), size) = (Floats(bx.data(), size) - px).square() +
                                                  (Floats(by.data(), size) - py).square() +
                                                  (Floats(bz.data(), size) - pz).square();
    const float* out = d2.data();
    if (self >= 0) d2[self] = std::numeric_limits<float>::infinity();
    near.resize(n);
    size_t num_near = 0;
    const float hint_f = static_cast<float>(hint);
    for (size_t j = 0; j < n; ++j) {
      near[num_near] = static_cast<int>(j);
      num_near += out[j] <= hint_f ? 1 : 0;
    }
    const bool use_near = num_near >= static_cast<size_t>(k);
    const size_t count = use_near ? num_near : n;
    int filled = 0;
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
