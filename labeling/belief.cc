#include "labeling/belief.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <set>

#include <Eigen/Eigenvalues>

#include "core/atomic_file.h"
#include "core/camera_model.h"
#include "core/error.h"
#include "core/log.h"
#include "core/parallel.h"
#include "core/progress.h"
#include "core/rng.h"
#include "core/sha256.h"

namespace seereach {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

using Matrix4d = Eigen::Matrix4d;
using Vector4d = Eigen::Vector4d;

// A factor A with A Aᵀ = M for a symmetric positive semidefinite M
// (eigenvalues below zero, from rounding or an inconsistent
// cross-covariance, are clipped). Returns how much negative mass was
// clipped, relative to the largest eigenvalue.
template <int N>
double PsdFactor(const Eigen::Matrix<double, N, N>& m, Eigen::Matrix<double, N, N>* factor) {
  const Eigen::Matrix<double, N, N> sym = 0.5 * (m + m.transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, N, N>> eig(sym);
  Eigen::Matrix<double, N, 1> values = eig.eigenvalues();
  const double largest = std::max(values.maxCoeff(), 0.0);
  const double smallest = values.minCoeff();
  values = values.cwiseMax(0.0).cwiseSqrt();
  *factor = eig.eigenvectors() * values.asDiagonal();
  return largest > 0 && smallest < 0 ? -smallest / largest : 0.0;
}

// Moore–Penrose pseudo-inverse of a symmetric 3x3 (a zero covariance, or a
// rank-deficient one, has no inverse; the conditional mean then only uses
// the directions B actually varies in).
Eigen::Matrix3d PseudoInverse(const Eigen::Matrix3d& m) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(0.5 * (m + m.transpose()));
  const Eigen::Vector3d values = eig.eigenvalues();
  const double largest = std::max(std::abs(values.maxCoeff()), std::abs(values.minCoeff()));
  Eigen::Vector3d inverse = Eigen::Vector3d::Zero();
  for (int i = 0; i < 3; ++i) {
    if (values(i) > 1e-12 * largest) inverse(i) = 1.0 / values(i);
  }
  return eig.eigenvectors() * inverse.asDiagonal() * eig.eigenvectors().transpose();
}

double LargestEigenvalue(const Eigen::Matrix3d& m) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(0.5 * (m + m.transpose()), Eigen::EigenvaluesOnly);
  return std::max(eig.eigenvalues().maxCoeff(), 0.0);
}

// Exact order statistics by bucket selection. The values are spread into
// about n/2 buckets by linear position between their min and max; that map
// is monotone (IEEE subtraction and multiplication round monotonically), so
// the k-th smallest lies in the bucket where the counts pass k, and only
// that bucket's few values are selected among. Buckets still large (a heavy
// tail, as d* has near the distant boundary, crowds the bulk into one) are
// bucketed again by their own range. This replaced three std::nth_element
// passes per quantity, which mispredict a branch per comparison.
struct SelectLevel {
  std::vector<uint32_t> bucket, start;
  std::vector<int32_t> slot;
  std::vector<double> gathered;
};
constexpr size_t kSelectDirect = 48;  // below this, nth_element is cheaper
constexpr int kSelectDepth = 4;

// out[i] = the ranks[i]-th smallest (0-based) of v[0, n), for up to 8
// ranks below n in any order; lo and hi are the smallest and largest
// value. v is reordered.
void SelectRanks(double* v, size_t n, const size_t* ranks, double* out, int count, int depth,
                 std::vector<SelectLevel>* levels, double lo, double hi) {
  if (n <= kSelectDirect) {
    std::sort(v, v + n);
    for (int i = 0; i < count; ++i) out[i] = v[ranks[i]];
    return;
  }
  if (depth >= kSelectDepth) {
    for (int i = 0; i < count; ++i) {
      std::nth_element(v, v + ranks[i], v + n);
      out[i] = v[ranks[i]];
    }
    return;
  }
  // Sized once, before any level is referenced: deeper calls must not
  // reallocate the levels above them.
  if (levels->size() < static_cast<size_t>(kSelectDepth)) levels->resize(kSelectDepth);
  if (lo == hi) {
    for (int i = 0; i < count; ++i) out[i] = lo;
    return;
  }
  const size_t num_buckets = n / 2;
  const double scale = static_cast<double>(num_buckets) / (hi - lo);
  if (!std::isfinite(scale)) {  // a range too small or too large to scale
    SelectRanks(v, n, ranks, out, count, kSelectDepth, levels, lo, hi);
    return;
  }
  SelectLevel& level = (*levels)[depth];
  level.bucket.resize(n);
  level.start.assign(num_buckets + 1, 0);
  for (size_t i = 0; i < n; ++i) {
    // Truncation of a non-negative value is a floor; the top value may land
    // on num_buckets by rounding.
    const uint32_t b = std::min(static_cast<uint32_t>((v[i] - lo) * scale), static_cast<uint32_t>(num_buckets - 1));
    level.bucket[i] = b;
    ++level.start[b + 1];
  }
  for (size_t b = 0; b < num_buckets; ++b) level.start[b + 1] += level.start[b];
  // The bucket of each rank, and the ranks' distinct buckets in order.
  level.slot.assign(num_buckets, -1);
  uint32_t needed[8];
  int num_needed = 0;
  uint32_t rank_bucket[8];
  for (int i = 0; i < count; ++i) {
    const uint32_t b = static_cast<uint32_t>(
        std::upper_bound(level.start.begin(), level.start.end(), static_cast<uint32_t>(ranks[i])) -
        level.start.begin() - 1);
    rank_bucket[i] = b;
    if (level.slot[b] < 0) {
      level.slot[b] = num_needed;
      needed[num_needed++] = b;
    }
  }
  // Gather the needed buckets' values, each contiguous.
  uint32_t offset[9] = {0};
  for (int s = 0; s < num_needed; ++s) offset[s + 1] = offset[s] + level.start[needed[s] + 1] - level.start[needed[s]];
  level.gathered.resize(offset[num_needed]);
  uint32_t fill[8];
  for (int s = 0; s < num_needed; ++s) fill[s] = offset[s];
  for (size_t i = 0; i < n; ++i) {
    const int32_t s = level.slot[level.bucket[i]];
    if (s >= 0) level.gathered[fill[s]++] = v[i];
  }
  // Recurse per bucket with the ranks inside it (the gathered values of a
  // deeper level live in that level's buffers, so this one's stay valid).
  for (int s = 0; s < num_needed; ++s) {
    size_t local[8];
    double local_out[8];
    int local_count = 0;
    for (int i = 0; i < count; ++i) {
      if (rank_bucket[i] == needed[s]) local[local_count++] = ranks[i] - level.start[needed[s]];
    }
    const double* first = level.gathered.data() + offset[s];
    const auto [bucket_lo, bucket_hi] = std::minmax_element(first, first + (offset[s + 1] - offset[s]));
    SelectRanks(level.gathered.data() + offset[s], offset[s + 1] - offset[s], local, local_out, local_count, depth + 1,
                levels, *bucket_lo, *bucket_hi);
    for (int i = 0, j = 0; i < count; ++i) {
      if (rank_bucket[i] == needed[s]) out[i] = local_out[j++];
    }
  }
}

// R type 7 quantiles (linear interpolation between order statistics) at
// p = 0.05, 0.5, 0.95: the six order statistics around them in one selection.
void Quantiles(double* v, size_t n, double lo, double hi, double* q05, double* q50, double* q95,
               std::vector<SelectLevel>* levels) {
  const double p[3] = {0.05, 0.5, 0.95};
  double h[3];
  size_t ranks[6];
  for (int i = 0; i < 3; ++i) {
    h[i] = (static_cast<double>(n) - 1.0) * p[i];
    ranks[2 * i] = static_cast<size_t>(std::floor(h[i]));
    ranks[2 * i + 1] = std::min(ranks[2 * i] + 1, n - 1);
  }
  double order[6];
  SelectRanks(v, n, ranks, order, 6, 0, levels, lo, hi);
  double* q[3] = {q05, q50, q95};
  for (int i = 0; i < 3; ++i) {
    *q[i] = order[2 * i] + (h[i] - static_cast<double>(ranks[2 * i])) * (order[2 * i + 1] - order[2 * i]);
  }
}

// Summary of v[0, n) (reordered in place). Requires n ≥ 1.
// Sums, minima and maxima run in four interleaved accumulators (a fixed
// order, so the result is still deterministic): one accumulator would wait
// on the previous addition's latency at every value.
SampleSummary Summarise(double* v, size_t n, std::vector<SelectLevel>* levels) {
  SampleSummary s;
  double sum[4] = {0, 0, 0, 0}, lo[4], hi[4];
  std::fill(lo, lo + 4, v[0]);
  std::fill(hi, hi + 4, v[0]);
  size_t i = 0;
  for (; i + 4 <= n; i += 4) {
    for (int a = 0; a < 4; ++a) {
      sum[a] += v[i + a];
      lo[a] = std::min(lo[a], v[i + a]);
      hi[a] = std::max(hi[a], v[i + a]);
    }
  }
  for (; i < n; ++i) {
    sum[0] += v[i];
    lo[0] = std::min(lo[0], v[i]);
    hi[0] = std::max(hi[0], v[i]);
  }
  s.mean = ((sum[0] + sum[1]) + (sum[2] + sum[3])) / static_cast<double>(n);
  double ss[4] = {0, 0, 0, 0};
  for (i = 0; i + 4 <= n; i += 4) {
    for (int a = 0; a < 4; ++a) ss[a] += (v[i + a] - s.mean) * (v[i + a] - s.mean);
  }
  for (; i < n; ++i) ss[0] += (v[i] - s.mean) * (v[i] - s.mean);
  s.sd = n > 1 ? std::sqrt(((ss[0] + ss[1]) + (ss[2] + ss[3])) / static_cast<double>(n - 1)) : 0.0;
  Quantiles(v, n, *std::min_element(lo, lo + 4), *std::max_element(hi, hi + 4), &s.q05, &s.q50, &s.q95, levels);
  return s;
}

// A leaf's polygon (labeling/leaf_shape.h): the lobed polygon of its mean
// keypoint tracks, or its outline measured from depth, as offsets from the
// leaf's mean centre; each sample places it at the sampled centre, scaled
// by the sampled radius over the mean one.
struct LeafPolygonModel {
  std::vector<Eigen::Vector3d> offsets_m;
  double reference_radius_m = 0;
};

// One candidate leaf, ready to sample: P | B = mean + gain (B - μ_B) +
// factor.topRows<3>() z, r_L = max(0, radius + factor.row(3) z).
struct LeafModel {
  const LeafDisk* leaf = nullptr;
  bool named = false;
  bool cross = false;
  bool has_covariance = false;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  double radius_m = 0;
  Eigen::Matrix3d gain = Eigen::Matrix3d::Zero();
  Matrix4d factor = Matrix4d::Zero();
  const LeafPolygonModel* polygon = nullptr;  // null: the disk criterion
};

// Per-sample arrays of one entry (K each; xyz arrays 3K, normals 4K).
struct EntryScratch {
  std::vector<double> normals, offset_b, b, u, d, r_b, d_star_min, axis_offset, l, delta_l, d_star, stop;
  std::vector<double> leaf_p, leaf_r;  // every candidate leaf's sampled centre (3K each) and radius (K each)
  // Every candidate leaf's sign and (polygon models) hidden fraction now, K each.
  std::vector<ApproachSign> leaf_sign;
  std::vector<double> leaf_hidden;
  std::vector<ApproachSign> combined;
  std::vector<SelectLevel> levels;

  void Resize(int num_samples) {
    const size_t k = static_cast<size_t>(num_samples);
    normals.resize(4 * k);
    for (auto* v : {&offset_b, &b, &u}) v->resize(3 * k);
    for (auto* v : {&d, &r_b, &d_star_min, &axis_offset, &l, &delta_l, &d_star, &stop}) v->resize(k);
    combined.resize(k);
  }
  void ResizeLeaves(int num_leaves, int num_samples) {
    const size_t nk = static_cast<size_t>(num_leaves) * static_cast<size_t>(num_samples);
    leaf_p.resize(3 * nk);
    leaf_r.resize(nk);
    leaf_sign.resize(nk);
    leaf_hidden.resize(nk);
  }
};

struct EntryTask {
  const View* view = nullptr;
  const Camera* camera = nullptr;
  const BunchGeometry* bunch = nullptr;
  Eigen::Vector3d camera_centre = Eigen::Vector3d::Zero();
};

// The (centre, radius) block of a leaf's 7x7 (centre, normal, radius) covariance.
Matrix4d LeafCentreRadiusCovariance(const Matrix7d& c) {
  const int idx[4] = {0, 1, 2, 6};
  Matrix4d out;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) out(i, j) = c(idx[i], idx[j]);
  return out;
}

const std::optional<Eigen::Matrix3d>& TargetCovariance(const BunchGeometry& bunch, BeliefTarget kind) {
  return kind == BeliefTarget::kCutZone ? bunch.cut_point_covariance : bunch.centre_covariance;
}

const Eigen::Vector3d& TargetMean(const BunchGeometry& bunch, BeliefTarget kind) {
  return kind == BeliefTarget::kCutZone ? bunch.cut_point : bunch.centre;
}

double TargetRadius(const BunchGeometry& bunch, const TargetSpec& target) {
  if (target.fixed_radius_m) return *target.fixed_radius_m;
  if (target.kind == BeliefTarget::kBunch) return bunch.radius_m;
  for (const auto& [id, r] : target.per_bunch) {
    if (id == bunch.instance_id) return r;
  }
  return kDefaultCutZoneRadius_m;
}

const TrackRecord* LeafTrack(const Reconstruction& recon, int64_t id, const char* keypoint) {
  return recon.FindTrack(TrackKey{ObjectCategory::kLeaf, id, keypoint});
}

// The largest distance from the centre to the side-lobe tips and the base
// that were triangulated (0 when none was).
double SideRimDistance(const Reconstruction& recon, int64_t id, const Eigen::Vector3d& centre) {
  double r = 0;
  for (const char* k : {"left", "right", "base"}) {
    if (const TrackRecord* t = LeafTrack(recon, id, k)) r = std::max(r, (t->point_world - centre).norm());
  }
  return r;
}

// Leaves the reconstruction rejected as objects (a keypoint track failed)
// but whose centre (or tip and base) and some rim points were triangulated.
// Centre: its track; else base + α (tip − base), α the median of the
// centre's position along base → tip over the fully reconstructed leaves,
// with the spread of that fit (1.4826 MAD, per axis) as centre variance.
// Radius: the reconstruction's own rule |tip − centre| when the tip is
// there, else the side-rim distance times the median ratio radius /
// side-rim distance of the full leaves, with that ratio's spread as extra
// radius variance. Without them the belief is blind to an occluder the
// reconstruction saw but could not fit.
std::vector<LeafDisk> PartialLeaves(const Reconstruction& recon) {
  std::vector<double> ratios;
  for (const LeafDisk& leaf : recon.leaves) {
    const double side = SideRimDistance(recon, leaf.instance_id, leaf.centre);
    if (side > 0 && leaf.radius_m > 0) ratios.push_back(leaf.radius_m / side);
  }
  double ratio = 0, ratio_sd = 0;
  if (!ratios.empty()) {
    ratio = SummariseSamples(ratios).q50;
    std::vector<double> deviations;
    for (double r : ratios) deviations.push_back(std::abs(r - ratio));
    ratio_sd = 1.4826 * SummariseSamples(deviations).q50;
  }
  // Centre from tip and base: c ≈ base + α (tip − base).
  std::vector<double> alphas, residuals;
  for (const LeafDisk& leaf : recon.leaves) {
    const TrackRecord* tip = LeafTrack(recon, leaf.instance_id, "tip");
    const TrackRecord* base = LeafTrack(recon, leaf.instance_id, "base");
    if (!tip || !base) continue;
    const Eigen::Vector3d axis = tip->point_world - base->point_world;
    if (!(axis.squaredNorm() > 0)) continue;
    alphas.push_back((leaf.centre - base->point_world).dot(axis) / axis.squaredNorm());
  }
  double alpha = 0, centre_sd = 0;
  if (!alphas.empty()) {
    alpha = SummariseSamples(alphas).q50;
    for (const LeafDisk& leaf : recon.leaves) {
      const TrackRecord* tip = LeafTrack(recon, leaf.instance_id, "tip");
      const TrackRecord* base = LeafTrack(recon, leaf.instance_id, "base");
      if (!tip || !base) continue;
      const Eigen::Vector3d fit = base->point_world + alpha * (tip->point_world - base->point_world);
      residuals.push_back((leaf.centre - fit).norm() / std::sqrt(3.0));
    }
    centre_sd = 1.4826 * SummariseSamples(residuals).q50;
  }
  std::set<int64_t> done;
  for (const LeafDisk& leaf : recon.leaves) done.insert(leaf.instance_id);
  std::vector<LeafDisk> out;
  for (const ObjectReject& reject : recon.object_rejects) {
    if (reject.category != ObjectCategory::kLeaf || !done.insert(reject.instance_id).second) continue;
    const TrackRecord* centre = LeafTrack(recon, reject.instance_id, "centre");
    const TrackRecord* tip_track = LeafTrack(recon, reject.instance_id, "tip");
    const TrackRecord* base_track = LeafTrack(recon, reject.instance_id, "base");
    LeafDisk leaf;
    leaf.instance_id = reject.instance_id;
    Eigen::Matrix3d centre_cov = Eigen::Matrix3d::Zero();
    if (centre) {
      leaf.centre = centre->point_world;
      centre_cov = centre->covariance.value_or(Eigen::Matrix3d::Zero());
    } else if (tip_track && base_track && !alphas.empty()) {
      leaf.centre = base_track->point_world + alpha * (tip_track->point_world - base_track->point_world);
      centre_cov = Eigen::Matrix3d::Identity() * centre_sd * centre_sd +
                   std::pow(1 - alpha, 2) * base_track->covariance.value_or(Eigen::Matrix3d::Zero()) +
                   alpha * alpha * tip_track->covariance.value_or(Eigen::Matrix3d::Zero());
    } else {
      continue;
    }
    double variance = 0;
    if (const TrackRecord* tip = LeafTrack(recon, reject.instance_id, "tip")) {
      const Eigen::Vector3d arm = tip->point_world - leaf.centre;
      leaf.radius_m = arm.norm();
      if (leaf.radius_m > 0) {
        const Eigen::Vector3d u = arm / leaf.radius_m;
        variance = u.dot((centre_cov + tip->covariance.value_or(Eigen::Matrix3d::Zero())) * u);
      }
    } else {
      const double side = SideRimDistance(recon, reject.instance_id, leaf.centre);
      if (side <= 0 || ratio <= 0) continue;
      leaf.radius_m = ratio * side;
      variance = std::pow(ratio_sd * side, 2);
    }
    Matrix7d cov = Matrix7d::Zero();
    cov.topLeftCorner<3, 3>() = centre_cov;
    cov(6, 6) = variance;
    leaf.covariance = cov;
    leaf.flags.push_back(kPartialLeafFlag);
    out.push_back(leaf);
  }
  return out;
}

// A leaf's polygon placed for one sample: at the sampled centre, scaled by
// the sampled radius over the mean one.
void PlacePolygon(const LeafPolygonModel& model, const Eigen::Vector3d& leaf_centre, double r_l,
                  std::span<Eigen::Vector3d> out) {
  const double scale = model.reference_radius_m > 0 ? r_l / model.reference_radius_m : 1.0;
  for (size_t i = 0; i < model.offsets_m.size(); ++i) out[i] = leaf_centre + scale * model.offsets_m[i];
}

// One sample through a polygon model, in the disk criterion's result type
// (regime near-axis = the polygon crosses the approach line), and the
// hidden fraction now in *hidden_fraction. `closest_m`: where the approach
// ends, the arm's reach or the stop in front of a leaf.
SignResult PolygonSample(const LeafPolygonModel& model, const Eigen::Vector3d& camera, const Eigen::Vector3d& target,
                         double r_b, const Eigen::Vector3d& leaf_centre, double r_l, double closest_m,
                         const BeliefOptions& options, double* hidden_fraction) {
  std::array<Eigen::Vector3d, kMaxFastPolygonVertices> buffer;
  std::vector<Eigen::Vector3d> large;
  std::span<Eigen::Vector3d> polygon;
  if (model.offsets_m.size() <= buffer.size()) {
    polygon = std::span<Eigen::Vector3d>(buffer.data(), model.offsets_m.size());
  } else {
    large.resize(model.offsets_m.size());
    polygon = large;
  }
  PlacePolygon(model, leaf_centre, r_l, polygon);
  PolygonModelOptions o;
  o.visible_fraction_min = options.visible_fraction_min;
  o.closest_reach_m = closest_m;
  const PolygonSignResult r = EvaluatePolygonLeaf(camera, target, r_b, polygon, o);
  *hidden_fraction = r.hidden_fraction;
  SignResult s;
  s.status = r.status;
  s.regime = r.regime;
  s.sign = r.sign;
  s.occluded = r.hidden;
  s.has_d_star = r.has_d_star;
  s.d_star_m = r.d_star_m;
  return s;
}

// The polygon models judge a sample's leaves together (CombinePolygonLeaves:
// the union of their shadows), where two or more polygon leaves cover part
// of its target now; a leaf judged by the disk (a fallback) keeps its own
// sign. Rewrites w->combined for those samples.
void CombineLeavesTogether(const EntryTask& task, const std::vector<LeafModel>& models, const BeliefOptions& options,
                           EntryScratch* w) {
  const int K = options.num_samples;
  const int n = static_cast<int>(models.size());
  thread_local std::vector<std::vector<Eigen::Vector3d>> placed;
  thread_local std::vector<std::span<const Eigen::Vector3d>> polygons;
  thread_local std::vector<PolygonSignResult> per_leaf;
  if (placed.size() < static_cast<size_t>(n)) placed.resize(n);
  for (int k = 0; k < K; ++k) {
    if (w->combined[k] == ApproachSign::kHurts) continue;
    int shading = 0;
    for (int i = 0; i < n; ++i) {
      shading += models[i].polygon && w->leaf_hidden[static_cast<size_t>(i) * K + k] > 0;
    }
    if (shading < 2) continue;
    const Eigen::Vector3d b(w->b[3 * k], w->b[3 * k + 1], w->b[3 * k + 2]);
    polygons.clear();
    per_leaf.clear();
    ApproachSign others = ApproachSign::kNone;
    for (int i = 0; i < n; ++i) {
      const size_t ik = static_cast<size_t>(i) * K + k;
      if (!models[i].polygon) {
        others = CombineSigns(others, w->leaf_sign[ik]);
        continue;
      }
      if (!(w->leaf_hidden[ik] > 0)) continue;
      std::vector<Eigen::Vector3d>& v = placed[polygons.size()];
      v.resize(models[i].polygon->offsets_m.size());
      PlacePolygon(*models[i].polygon, Eigen::Vector3d(w->leaf_p[3 * ik], w->leaf_p[3 * ik + 1], w->leaf_p[3 * ik + 2]),
                   w->leaf_r[ik], v);
      polygons.emplace_back(v);
      PolygonSignResult r;
      r.sign = w->leaf_sign[ik];
      r.hidden_fraction = w->leaf_hidden[ik];
      per_leaf.push_back(r);
    }
    PolygonModelOptions o;
    o.visible_fraction_min = options.visible_fraction_min;
    o.closest_reach_m = w->stop[k];
    o.compute_d_star = false;
    w->combined[k] =
        CombineSigns(others, CombinePolygonLeaves(task.camera_centre, b, w->r_b[k], polygons, per_leaf, o));
  }
}

BeliefEntry ComputeEntry(const EntryTask& task, const std::vector<const LeafDisk*>& leaves,
                         const std::map<int64_t, LeafPolygonModel>& polygons, const TargetSpec& target,
                         const BeliefOptions& options, BeliefEntrySamples* keep) {
  const BunchGeometry& bunch = *task.bunch;
  const double scale = std::sqrt(options.inflate_cov);
  const int K = options.num_samples;
  BeliefEntry entry;
  entry.view_id = task.view->id;
  entry.bunch_instance_id = bunch.instance_id;
  entry.camera_centre_m = task.camera_centre;
  const Eigen::Vector3d mu_b = TargetMean(bunch, target.kind);
  entry.target_centre_m = mu_b;
  const std::optional<Eigen::Matrix3d>& cov_b_opt = TargetCovariance(bunch, target.kind);
  entry.target_has_covariance = cov_b_opt.has_value();
  const Eigen::Matrix3d cov_b = cov_b_opt.value_or(Eigen::Matrix3d::Zero());
  Eigen::Matrix3d factor_b;
  PsdFactor<3>(cov_b, &factor_b);
  factor_b *= scale;
  const Eigen::Matrix3d cov_b_pinv = PseudoInverse(cov_b);
  const double r_b_mean = TargetRadius(bunch, target);
  const bool sample_r_b = target.kind == BeliefTarget::kBunch && !target.fixed_radius_m;
  const double r_b_sd = sample_r_b ? scale * std::sqrt(std::max(bunch.radius_variance_m2, 0.0)) : 0.0;
  entry.target_radius_m = r_b_mean;

  // Candidate leaves, in instance-id order (reconstruction order is by id).
  std::vector<LeafModel> models;
  for (const LeafDisk* leaf_ptr : leaves) {
    const LeafDisk& leaf = *leaf_ptr;
    const LeafOcclusion* occlusion = nullptr;
    for (const LeafOcclusion& o : leaf.may_occlude) {
      if (o.bunch_instance_id == bunch.instance_id) occlusion = &o;
    }
    Matrix4d cov_p = Matrix4d::Zero();
    if (leaf.covariance) cov_p = LeafCentreRadiusCovariance(*leaf.covariance);
    if (!occlusion) {
      const LeafGeometry g = ComputeLeafGeometry(task.camera_centre, mu_b, leaf.centre);
      if (g.status != CriterionStatus::kOk) continue;
      const double sigma_pos = std::sqrt(options.inflate_cov * LargestEigenvalue(cov_b + cov_p.topLeftCorner<3, 3>()));
      const double sigma_rad =
          std::sqrt(options.inflate_cov * (std::max(cov_p(3, 3), 0.0) + r_b_sd * r_b_sd / options.inflate_cov));
      const double k = options.candidate_sigma;
      const bool between = g.L_m > -k * sigma_pos && g.L_m < g.d_m + k * sigma_pos;
      const bool near = g.delta_L_m < r_b_mean + leaf.radius_m + k * (sigma_pos + sigma_rad);
      if (!between || !near) continue;
    }
    LeafModel m;
    m.leaf = &leaf;
    m.named = occlusion != nullptr;
    m.has_covariance = leaf.covariance.has_value();
    m.mean = leaf.centre;
    m.radius_m = leaf.radius_m;
    Matrix4d conditional = cov_p;
    const std::optional<Eigen::Matrix3d>* cross = nullptr;
    if (occlusion) {
      cross = target.kind == BeliefTarget::kCutZone ? &occlusion->cross_covariance_cut_point
                                                    : &occlusion->cross_covariance_centre;
    }
    if (cross && cross->has_value()) {
      // Cov(P, B) = C (rows leaf centre, cols target point): P | B has mean
      // μ_P + C Σ_B⁺ (B − μ_B) and covariance Σ_P − C Σ_B⁺ Cᵀ.
      const Eigen::Matrix3d& c = **cross;
      m.cross = true;
      m.gain = c * cov_b_pinv;
      conditional.topLeftCorner<3, 3>() -= c * cov_b_pinv * c.transpose();
    }
    const double clipped = PsdFactor<4>(conditional, &m.factor);
    if (clipped > 1e-9) {
      SEEREACH_LOG_DEBUG("belief: leaf {} and bunch {}: conditional covariance clipped ({:.2e})", leaf.instance_id,
                         bunch.instance_id, clipped);
    }
    m.factor *= scale;
    if (const auto it = polygons.find(leaf.instance_id); it != polygons.end()) m.polygon = &it->second;
    models.push_back(m);
  }
  const int n = static_cast<int>(models.size());

  // Buffers reused across the entries of a thread: nothing is allocated per
  // entry once they have grown to K.
  thread_local EntryScratch scratch;
  EntryScratch& w = scratch;
  w.Resize(K);
  const uint64_t entry_seed =
      MixSeed(MixSeed(options.seed, static_cast<uint64_t>(task.view->id)), static_cast<uint64_t>(bunch.instance_id));
  // B (and r_B): 3 (4) normals per sample from the entry's own stream.
  Rng target_rng(entry_seed);
  target_rng.ZigguratNormals(w.normals.data(), 3 * static_cast<size_t>(K));
  int d_star_min_count = 0, axis_offset_count = 0;
  for (int k = 0; k < K; ++k) {
    const Eigen::Vector3d z_b(w.normals[3 * k], w.normals[3 * k + 1], w.normals[3 * k + 2]);
    const Eigen::Vector3d offset_b = factor_b * z_b;
    const Eigen::Vector3d b = mu_b + offset_b;
    // The approach axis depends on B only, so it is computed once per sample
    // rather than once per leaf; L and ΔL then follow ComputeLeafGeometry's
    // arithmetic exactly (the tests compare the two).
    const Eigen::Vector3d camera_to_target = b - task.camera_centre;
    const double d_k = camera_to_target.norm();
    const Eigen::Vector3d u = camera_to_target / d_k;
    for (int a = 0; a < 3; ++a) {
      w.offset_b[3 * k + a] = offset_b(a);
      w.b[3 * k + a] = b(a);
      w.u[3 * k + a] = u(a);
    }
    w.d[k] = d_k;
    w.combined[k] = ApproachSign::kNone;
    w.d_star_min[k] = kInfinity;
    w.axis_offset[k] = kInfinity;
  }
  if (sample_r_b) {
    target_rng.ZigguratNormals(w.normals.data(), K);
    for (int k = 0; k < K; ++k) w.r_b[k] = std::max(0.0, r_b_mean + r_b_sd * w.normals[k]);
  } else {
    std::fill(w.r_b.begin(), w.r_b.end(), r_b_mean);
  }
  if (keep) {
    keep->weight.assign(K, 1.0);
    keep->target_xyz = w.b;
    keep->target_radius = w.r_b;
    keep->d = w.d;
    auto per_leaf = [&](auto* v, size_t size) { v->assign(n, typename std::decay_t<decltype(*v)>::value_type(size)); };
    per_leaf(&keep->leaf_xyz, 3 * K);
    per_leaf(&keep->leaf_radius, K);
    per_leaf(&keep->L, K);
    per_leaf(&keep->delta_L, K);
    per_leaf(&keep->d_star, K);
    per_leaf(&keep->regime, K);
    per_leaf(&keep->leaf_sign, K);
  }

  // Every leaf's draws first, each from its own stream (seeded by its
  // instance id, so a leaf's draws do not depend on which other leaves are
  // candidates): with a polygon model the approach of sample k ends at the
  // arm's reach or in front of the first leaf disk on its line, whichever
  // comes first, so every leaf's sign needs every leaf's draw.
  w.ResizeLeaves(n, K);
  std::fill(w.stop.begin(), w.stop.end(), options.closest_reach_m);
  const bool stops = options.occluder_model != OccluderModel::kDisk;
  for (int i = 0; i < n; ++i) {
    const LeafModel& m = models[i];
    Rng leaf_rng(MixSeed(entry_seed, static_cast<uint64_t>(m.leaf->instance_id)), 1);
    leaf_rng.ZigguratNormals(w.normals.data(), 4 * static_cast<size_t>(K));
    for (int k = 0; k < K; ++k) {
      const Vector4d z(w.normals[4 * k], w.normals[4 * k + 1], w.normals[4 * k + 2], w.normals[4 * k + 3]);
      const Vector4d x = m.factor * z;
      const Eigen::Vector3d offset_b(w.offset_b[3 * k], w.offset_b[3 * k + 1], w.offset_b[3 * k + 2]);
      const Eigen::Vector3d p = m.mean + m.gain * offset_b + x.head<3>();
      const double r_l = std::max(0.0, m.radius_m + x(3));
      const size_t ik = static_cast<size_t>(i) * K + k;
      for (int a = 0; a < 3; ++a) w.leaf_p[3 * ik + a] = p(a);
      w.leaf_r[ik] = r_l;
      if (stops) {
        const Eigen::Vector3d b(w.b[3 * k], w.b[3 * k + 1], w.b[3 * k + 2]);
        w.stop[k] = std::max(w.stop[k],
                             LeafStopDistance(task.camera_centre, b, p, m.leaf->normal, r_l, options.leaf_clearance_m));
      }
    }
  }

  // Then leaf by leaf, its summaries taken before the next leaf reuses the
  // buffers.
  for (int i = 0; i < n; ++i) {
    const LeafModel& m = models[i];
    std::array<int64_t, 5> regime_counts{};
    std::array<int64_t, 3> sign_counts{};
    size_t num_d_star = 0;
    for (int k = 0; k < K; ++k) {
      const size_t ik = static_cast<size_t>(i) * K + k;
      const Eigen::Vector3d b(w.b[3 * k], w.b[3 * k + 1], w.b[3 * k + 2]);
      const Eigen::Vector3d u(w.u[3 * k], w.u[3 * k + 1], w.u[3 * k + 2]);
      const Eigen::Vector3d p(w.leaf_p[3 * ik], w.leaf_p[3 * ik + 1], w.leaf_p[3 * ik + 2]);
      const double r_l = w.leaf_r[ik];
      const Eigen::Vector3d target_to_leaf = p - b;
      const double l_m = -target_to_leaf.dot(u);
      const double delta_l_m = (target_to_leaf + l_m * u).norm();
      double hidden = 0;
      const SignResult s =
          m.polygon ? PolygonSample(*m.polygon, task.camera_centre, b, w.r_b[k], p, r_l, w.stop[k], options, &hidden)
                    : EvaluateApproach(w.d[k], l_m, delta_l_m, w.r_b[k], r_l);
      w.combined[k] = CombineSigns(w.combined[k], s.sign);
      w.leaf_sign[ik] = s.sign;
      w.leaf_hidden[ik] = hidden;
      w.l[k] = l_m;
      w.delta_l[k] = delta_l_m;
      if (s.has_d_star) w.d_star[num_d_star++] = s.d_star_m;
      if (s.regime == LeafRegime::kLateral) w.d_star_min[k] = std::min(w.d_star_min[k], s.d_star_m);
      // The near-axis/lateral boundary ΔL = r_L, where the sign flips
      // between −1 and +1: the occluding leaf nearest to it, relative to r_L.
      if ((s.regime == LeafRegime::kNearAxis || s.regime == LeafRegime::kLateral) && r_l > 0) {
        const double offset = (delta_l_m - r_l) / r_l;
        if (std::abs(offset) < std::abs(w.axis_offset[k])) w.axis_offset[k] = offset;
      }
      ++regime_counts[static_cast<int>(s.regime)];
      ++sign_counts[ToInt(s.sign) + 1];
      if (keep) {
        for (int a = 0; a < 3; ++a) keep->leaf_xyz[i][3 * k + a] = p(a);
        keep->leaf_radius[i][k] = r_l;
        keep->L[i][k] = l_m;
        keep->delta_L[i][k] = delta_l_m;
        keep->d_star[i][k] = s.has_d_star ? s.d_star_m : kInfinity;
        keep->regime[i][k] = static_cast<uint8_t>(s.regime);
        keep->leaf_sign[i][k] = static_cast<int8_t>(ToInt(s.sign));
      }
    }
    LeafBelief lb;
    lb.leaf_instance_id = m.leaf->instance_id;
    lb.named_by_may_occlude = m.named;
    lb.partial = std::find(m.leaf->flags.begin(), m.leaf->flags.end(), kPartialLeafFlag) != m.leaf->flags.end();
    lb.cross_covariance = m.cross;
    lb.has_covariance = m.has_covariance;
    lb.delta_L_m = Summarise(w.delta_l.data(), K, &w.levels);
    lb.L_m = Summarise(w.l.data(), K, &w.levels);
    lb.d_star_fraction_defined = static_cast<double>(num_d_star) / K;
    if (num_d_star > 0) lb.d_star_m = Summarise(w.d_star.data(), num_d_star, &w.levels);
    lb.p_near_axis = static_cast<double>(regime_counts[static_cast<int>(LeafRegime::kNearAxis)]) / K;
    lb.p_lateral = static_cast<double>(regime_counts[static_cast<int>(LeafRegime::kLateral)]) / K;
    lb.p_distant = static_cast<double>(regime_counts[static_cast<int>(LeafRegime::kDistant)]) / K;
    lb.p_not_between = static_cast<double>(regime_counts[static_cast<int>(LeafRegime::kNotCandidate)] +
                                           regime_counts[static_cast<int>(LeafRegime::kInvalid)]) /
                       K;
    lb.p_minus = static_cast<double>(sign_counts[0]) / K;
    lb.p_zero = static_cast<double>(sign_counts[1]) / K;
    lb.p_plus = static_cast<double>(sign_counts[2]) / K;
    entry.leaves.push_back(lb);
  }

  if (stops) CombineLeavesTogether(task, models, options, &w);

  for (int k = 0; k < K; ++k) {
    entry.count_plus += w.combined[k] == ApproachSign::kHelps;
    entry.count_minus += w.combined[k] == ApproachSign::kHurts;
    entry.count_zero += w.combined[k] == ApproachSign::kNone;
    if (std::isfinite(w.d_star_min[k])) w.d_star_min[d_star_min_count++] = w.d_star_min[k];
    if (std::isfinite(w.axis_offset[k])) w.axis_offset[axis_offset_count++] = w.axis_offset[k];
  }
  if (keep) {
    keep->sign.resize(K);
    for (int k = 0; k < K; ++k) keep->sign[k] = static_cast<int8_t>(ToInt(w.combined[k]));
  }
  // Uniform weights: the draws come from the posterior itself.
  entry.count_total = K;
  entry.weight_sum = K;
  entry.ess = K;
  entry.p_plus = static_cast<double>(entry.count_plus) / K;
  entry.p_minus = static_cast<double>(entry.count_minus) / K;
  entry.p_zero = static_cast<double>(entry.count_zero) / K;
  entry.d_m = Summarise(w.d.data(), K, &w.levels);
  entry.d_star_min_fraction_defined = static_cast<double>(d_star_min_count) / K;
  if (d_star_min_count > 0) entry.d_star_min_m = Summarise(w.d_star_min.data(), d_star_min_count, &w.levels);
  entry.axis_offset_fraction_defined = static_cast<double>(axis_offset_count) / K;
  if (axis_offset_count > 0) entry.axis_offset_rel = Summarise(w.axis_offset.data(), axis_offset_count, &w.levels);
  return entry;
}

std::optional<BeliefTarget> TargetNamedBy(const Json& j) {
  if (j.is_string()) return BeliefTargetFromName(j.get<std::string>());
  if (j.is_object() && j.contains("kind") && j["kind"].is_string()) {
    return BeliefTargetFromName(j["kind"].get<std::string>());
  }
  return std::nullopt;
}

}  // namespace

SampleSummary SummariseSamples(std::vector<double> values) {
  std::vector<SelectLevel> levels;
  return Summarise(values.data(), values.size(), &levels);
}

bool BeliefOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& message) {
    if (error) *error = message;
    return false;
  };
  if (num_samples < 1) return fail("--samples must be at least 1");
  if (num_threads < 1) return fail("--threads must be at least 1");
  if (!(std::isfinite(inflate_cov) && inflate_cov > 0)) return fail("--inflate-cov must be a positive number");
  if (target_radius_m && !(std::isfinite(*target_radius_m) && *target_radius_m >= 0)) {
    return fail("--target-radius-m must be a non-negative number");
  }
  if (!(std::isfinite(candidate_sigma) && candidate_sigma > 0)) return fail("candidate_sigma must be positive");
  if (!(visible_fraction_min > 0 && visible_fraction_min <= 1)) return fail("--v-min must be in (0, 1]");
  if (!(std::isfinite(closest_reach_m) && closest_reach_m >= 0))
    return fail("--closest-reach-m must be a non-negative number");
  if (!(std::isfinite(leaf_clearance_m) && leaf_clearance_m >= 0)) {
    return fail("--leaf-clearance-m must be a non-negative number");
  }
  return true;
}

TargetSpec ResolveTarget(const Session& session, const BeliefOptions& options) {
  TargetSpec spec;
  std::optional<Json> ground_truth;
  if (session.ground_truth) {
    const std::filesystem::path file = session.root / *session.ground_truth;
    Json gt = ReadJsonFile(file);
    RequireJsonSchema(gt, "ground_truth.schema.json", file.string());
    ground_truth = std::move(gt);
  }
  std::optional<BeliefTarget> named;
  if (ground_truth) named = TargetNamedBy((*ground_truth)["target"]);
  if (!named && session.provenance.is_object() && session.provenance.contains("target")) {
    named = TargetNamedBy(session.provenance["target"]);
  }
  spec.kind = options.target.value_or(named.value_or(BeliefTarget::kCutZone));
  if (options.target_radius_m) {
    spec.fixed_radius_m = *options.target_radius_m;
    spec.radius_source = "option";
  } else if (spec.kind == BeliefTarget::kBunch) {
    spec.radius_source = "reconstruction";
  } else if (ground_truth) {
    spec.radius_source = "ground_truth";
    for (const Json& b : (*ground_truth)["bunches"]) {
      spec.per_bunch.emplace_back(b["instance_id"].get<int64_t>(), b["cut_zone_radius_m"].get<double>());
    }
    // One radius for all when the ground truth's bunches agree (a cultivar constant).
    if (!spec.per_bunch.empty() && std::all_of(spec.per_bunch.begin(), spec.per_bunch.end(), [&](const auto& p) {
          return p.second == spec.per_bunch.front().second;
        })) {
      spec.fixed_radius_m = spec.per_bunch.front().second;
      spec.per_bunch.clear();
    }
  } else {
    spec.radius_source = "default";
    spec.fixed_radius_m = kDefaultCutZoneRadius_m;
  }
  return spec;
}

void CheckReconstructionMatchesSession(const Session& session, const Reconstruction& recon,
                                       const std::filesystem::path& recon_dir) {
  const std::string file = (recon_dir / kReconstructionFileName).string();
  if (recon.session_id != session.session_id) {
    throw InputError(Issue{file, "", "/session_id",
                           "reconstruction is of session '" + recon.session_id + "' but " +
                               (session.root / kSessionFileName).string() + " has session_id '" + session.session_id +
                               "'"});
  }
  std::vector<Issue> issues;
  for (size_t i = 0; i < recon.poses.size(); ++i) {
    if (!session.FindView(recon.poses[i].view_id)) {
      issues.push_back(Issue{file, "view " + std::to_string(recon.poses[i].view_id),
                             "/poses/" + std::to_string(i) + "/view_id",
                             "view " + std::to_string(recon.poses[i].view_id) + " is not in " +
                                 (session.root / kSessionFileName).string()});
    }
  }
  for (size_t l = 0; l < recon.leaves.size(); ++l) {
    const LeafDisk& leaf = recon.leaves[l];
    for (size_t o = 0; o < leaf.may_occlude.size(); ++o) {
      for (size_t v = 0; v < leaf.may_occlude[o].view_ids.size(); ++v) {
        const int64_t id = leaf.may_occlude[o].view_ids[v];
        if (session.FindView(id)) continue;
        issues.push_back(Issue{
            file, "leaf " + std::to_string(leaf.instance_id),
            "/leaves/" + std::to_string(l) + "/may_occlude/" + std::to_string(o) + "/view_ids/" + std::to_string(v),
            "view " + std::to_string(id) + " is not in " + (session.root / kSessionFileName).string()});
      }
    }
  }
  if (!issues.empty()) throw InputError(std::move(issues));
}

namespace {

// The polygon of every candidate leaf: its outline from depth
// (kDepthOutline), or its lobed polygon from its keypoint tracks and fitted
// normal. A leaf that lacks what its model needs is an InputError naming
// the leaf and the field, or with options.occluder_fallback a warning: a
// leaf without a depth outline is then judged by its lobed polygon, one
// without keypoints by the disk criterion.
std::map<int64_t, LeafPolygonModel> LeafPolygons(const Reconstruction& recon,
                                                 const std::vector<const LeafDisk*>& leaves,
                                                 const BeliefOptions& options, std::vector<std::string>* warnings) {
  const std::string file = options.recon_dir.empty() ? std::string(kReconstructionFileName)
                                                     : (options.recon_dir / kReconstructionFileName).string();
  std::map<int64_t, LeafPolygonModel> out;
  std::vector<Issue> issues;
  std::map<int64_t, size_t> leaf_index;
  for (size_t i = 0; i < recon.leaves.size(); ++i) leaf_index[recon.leaves[i].instance_id] = i;
  // Depth outlines are the reconstruction's when any leaf has one; then a
  // leaf without (depth fusion could not fit it: too few points, occluded
  // in every view) has complete data but no outline, like a leaf whose
  // keypoints are not in a lobed layout, and always goes to its lobed
  // polygon with a warning. A reconstruction with none (no depth, or
  // triangulated without depth fusion) lacks the model's input.
  const bool outlines_exist = std::any_of(recon.leaves.begin(), recon.leaves.end(), [](const LeafDisk& l) {
    return l.depth && l.depth->outline && l.depth->normal;
  });
  if (options.occluder_model == OccluderModel::kDepthOutline && !outlines_exist && !options.occluder_fallback &&
      !leaves.empty()) {
    // One message for the reconstruction, naming its first candidate leaf.
    const LeafDisk* first = leaves.front();
    const auto index = leaf_index.find(first->instance_id);
    throw InputError(Issue{
        file, "leaf " + std::to_string(first->instance_id),
        index == leaf_index.end() ? "/leaves" : "/leaves/" + std::to_string(index->second) + "/depth/outline",
        "no depth outline, nor has any other of the reconstruction's " + std::to_string(recon.leaves.size()) +
            " leaves (a session without depth, or triangulated with --no-depth-fusion or --leaf-outline-rays 0): the "
            "depth-outline occluder "
            "model needs them (--occluder-model lobed_polygon or disk, or --occluder-fallback to use the lobed "
            "polygon for such leaves)"});
  }
  for (const LeafDisk* leaf : leaves) {
    const std::string item = "leaf " + std::to_string(leaf->instance_id);
    // A leaf that left the depth outline because that was undefined for it
    // goes on down the chain to the disk the same way.
    bool undefined_upstream = false;
    if (options.occluder_model == OccluderModel::kDepthOutline) {
      std::string problem;
      if (!outlines_exist) {
        problem = "no depth outline, nor has any other leaf of the reconstruction";
      } else if (!leaf->depth) {
        problem = "no depth estimate (depth fusion could not fit this leaf)";
      } else if (!leaf->depth->outline || !leaf->depth->normal) {
        problem = "no outline in its depth estimate";
      }
      if (problem.empty()) {
        // The outline about the depth disk's centre, as offsets from the
        // leaf's (fused) centre that the samples move.
        LeafPolygonModel model;
        for (const Eigen::Vector3d& v :
             leaf->depth->outline->VerticesWorld(leaf->depth->centre, *leaf->depth->normal)) {
          model.offsets_m.push_back(v - leaf->centre);
        }
        model.reference_radius_m = leaf->radius_m;
        out.emplace(leaf->instance_id, std::move(model));
        continue;
      }
      warnings->push_back(item + ": " + problem + "; judged by the lobed polygon");
      undefined_upstream = outlines_exist;
    }
    if (std::find(leaf->flags.begin(), leaf->flags.end(), kPartialLeafFlag) != leaf->flags.end()) {
      // --partial-leaves asked for leaves built from incomplete tracks: the
      // polygon is not defined for them by construction, so the disk.
      warnings->push_back(item + ": a partial leaf (--partial-leaves) lacks keypoints; judged by the disk criterion");
      continue;
    }
    std::string problem, field = "/leaves";
    LeafKeypoints k;
    Eigen::Vector3d* slots[5] = {&k.centre, &k.tip, &k.base, &k.left, &k.right};
    const char* names[5] = {"centre", "tip", "base", "left", "right"};
    for (int i = 0; i < 5 && problem.empty(); ++i) {
      if (const TrackRecord* t = LeafTrack(recon, leaf->instance_id, names[i])) {
        *slots[i] = t->point_world;
      } else {
        problem = std::string("no '") + names[i] + "' keypoint track: the lobed-polygon occluder model needs all five";
        field = "/tracks";
      }
    }
    const bool degenerate = std::find(leaf->flags.begin(), leaf->flags.end(), "degenerate_rim") != leaf->flags.end();
    if (problem.empty() && degenerate)
      problem = "normal: the rim keypoints are collinear (flag degenerate_rim), no leaf plane";
    LeafPolygonModel model;
    if (problem.empty()) {
      k.normal = leaf->normal.normalized();
      std::string error;
      LeafShape shape;
      if (BuildLeafShape(k, &shape, &error)) {
        for (const Eigen::Vector3d& v : PlaceLeafShape(shape, Eigen::Vector3d::Zero(), k.normal, k.tip - k.centre)) {
          model.offsets_m.push_back(v);
        }
        model.reference_radius_m = leaf->radius_m;
        out.emplace(leaf->instance_id, std::move(model));
      } else {
        // Every keypoint is there but they are not in a palmate layout
        // (noise on a small or edge-on leaf, a folded leaf): the data are
        // complete, the polygon is not defined, so the disk judges this
        // leaf — always recorded, never silent.
        warnings->push_back(item + ": keypoints not in a lobed layout (" + error + "); judged by the disk criterion");
      }
      continue;
    }
    if (options.occluder_fallback || undefined_upstream) {
      warnings->push_back(item + ": " + problem + "; judged by the disk criterion");
    } else {
      issues.push_back(
          Issue{file, item, field,
                problem + " (--occluder-model disk, or --occluder-fallback to use the disk for such leaves)"});
    }
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  for (const std::string& w : *warnings) SEEREACH_LOG_WARN("belief: {}", w);
  return out;
}

}  // namespace

Belief ComputeBelief(const Session& session, const Reconstruction& recon, const TargetSpec& target,
                     const BeliefOptions& options, std::vector<BeliefEntrySamples>* samples) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError(error);
  Belief belief;
  belief.session_id = session.session_id;
  belief.num_samples = options.num_samples;
  belief.seed = options.seed;
  belief.target = target.kind;
  belief.target_radius_source = target.radius_source;
  belief.target_radius_m = target.fixed_radius_m;
  belief.inflate_cov = options.inflate_cov;
  belief.candidate_sigma = options.candidate_sigma;
  belief.partial_leaves = options.partial_leaves;
  belief.occluder_model = options.occluder_model;
  belief.occluder_fallback = options.occluder_fallback;
  belief.visible_fraction_min = options.visible_fraction_min;
  belief.closest_reach_m = options.closest_reach_m;
  if (options.occluder_model != OccluderModel::kDisk) belief.leaf_clearance_m = options.leaf_clearance_m;

  std::map<int64_t, const PoseRecord*> refined;
  for (const PoseRecord& p : recon.poses) refined[p.view_id] = &p;
  std::vector<const View*> views;
  for (const View& v : session.views) views.push_back(&v);
  std::sort(views.begin(), views.end(), [](const View* a, const View* b) { return a->id < b->id; });
  std::vector<const BunchGeometry*> bunches;
  for (const BunchGeometry& b : recon.bunches) bunches.push_back(&b);
  std::sort(bunches.begin(), bunches.end(),
            [](const BunchGeometry* a, const BunchGeometry* b) { return a->instance_id < b->instance_id; });

  // A view × bunch is labelled when the target's mean projects into the image.
  std::vector<EntryTask> tasks;
  for (const View* view : views) {
    const Camera* camera = session.FindCamera(view->camera_id);
    if (!camera) continue;
    const auto it = refined.find(view->id);
    const Pose pose = it != refined.end() ? it->second->world_from_cam : view->world_from_cam;
    for (const BunchGeometry* bunch : bunches) {
      const auto px = ProjectWorldPoint(*camera, pose, TargetMean(*bunch, target.kind));
      if (!px || !IsInsideImage(*camera, *px)) continue;
      tasks.push_back(EntryTask{view, camera, bunch, pose.translation});
    }
  }
  // The candidate pool: the reconstruction's leaves and, unless disabled,
  // the partially triangulated ones, in instance-id order.
  std::vector<LeafDisk> partial;
  if (options.partial_leaves) partial = PartialLeaves(recon);
  std::vector<const LeafDisk*> leaves;
  for (const LeafDisk& l : recon.leaves) leaves.push_back(&l);
  for (const LeafDisk& l : partial) leaves.push_back(&l);
  std::sort(leaves.begin(), leaves.end(),
            [](const LeafDisk* a, const LeafDisk* b) { return a->instance_id < b->instance_id; });
  std::map<int64_t, LeafPolygonModel> polygons;
  if (options.occluder_model != OccluderModel::kDisk) {
    polygons = LeafPolygons(recon, leaves, options, &belief.occluder_warnings);
  }
  belief.entries.resize(tasks.size());
  if (samples) samples->assign(tasks.size(), BeliefEntrySamples{});
  std::optional<Progress> progress;
  if (options.show_progress) progress.emplace("belief", tasks.size());
  ParallelFor(static_cast<int>(tasks.size()), options.num_threads, [&](int i) {
    belief.entries[i] = ComputeEntry(tasks[i], leaves, polygons, target, options, samples ? &(*samples)[i] : nullptr);
    if (progress) progress->Advance();
  });
  if (progress) progress->Finish();
  return belief;
}

Belief ComputeBelief(const Session& session, const Reconstruction& recon, const BeliefOptions& options) {
  return ComputeBelief(session, recon, ResolveTarget(session, options), options);
}

std::string BeliefSummary::ToText() const {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "belief %s: %d view x bunch entries (%d views, %d bunches), %d leaf evaluations, %lld samples "
                "evaluated, target %s; most probable sign +1: %d, -1: %d, 0: %d; %.3f s",
                session_id.c_str(), num_entries, num_views, num_bunches, num_leaf_evaluations,
                static_cast<long long>(num_samples_evaluated), target.c_str(), plus, minus, zero, time_s);
  return buf;
}

BeliefSummary RunBelief(const BeliefOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  std::string error;
  if (!options.IsValid(&error)) throw UsageError(error);
  const Session session = LoadSession(options.session_dir, LoadOptions{.load_annotations = false});
  const Reconstruction recon = ReadReconstruction(options.recon_dir);
  CheckReconstructionMatchesSession(session, recon, options.recon_dir);
  const TargetSpec target = ResolveTarget(session, options);
  std::vector<BeliefEntrySamples> samples;
  Belief belief = ComputeBelief(session, recon, target, options, options.keep_samples ? &samples : nullptr);
  belief.reconstruction_sha256 = Sha256OfFile(options.recon_dir / kReconstructionFileName);
  belief.reconstruction_dir = std::filesystem::weakly_canonical(options.recon_dir)
                                  .lexically_relative(std::filesystem::weakly_canonical(options.output_dir))
                                  .generic_string();
  const Json json = BeliefToJson(belief);
  const std::vector<std::string> non_finite = FindNonFiniteNumbers(json);
  SEEREACH_CHECK(non_finite.empty(), "belief.json would hold a non-finite number at " +
                                         (non_finite.empty() ? std::string() : non_finite.front()));
  RequireJsonSchema(json, "belief.schema.json", (options.output_dir / kBeliefFileName).string());

  BeliefSummary summary;
  summary.session_id = belief.session_id;
  summary.target = BeliefTargetName(belief.target);
  summary.num_entries = static_cast<int>(belief.entries.size());
  std::set<int64_t> views, bunches;
  for (const BeliefEntry& e : belief.entries) {
    views.insert(e.view_id);
    bunches.insert(e.bunch_instance_id);
    summary.num_leaf_evaluations += static_cast<int>(e.leaves.size());
    summary.num_samples_evaluated += static_cast<int64_t>(e.leaves.size()) * e.count_total;
    const double top = std::max({e.p_plus, e.p_minus, e.p_zero});
    if (top == e.p_zero) {
      ++summary.zero;
    } else if (top == e.p_minus) {
      ++summary.minus;
    } else {
      ++summary.plus;
    }
  }
  summary.num_views = static_cast<int>(views.size());
  summary.num_bunches = static_cast<int>(bunches.size());

  // samples.bin first, so belief.json never names draws that are not there.
  const std::filesystem::path samples_file = options.output_dir / kBeliefSamplesFileName;
  if (options.keep_samples) {
    AtomicWriteFile(samples_file, BeliefSamplesToBytes(belief, samples));
    summary.samples_file = samples_file;
  } else {
    // A samples.bin of an earlier run would not match this belief.json.
    std::error_code ec;
    std::filesystem::remove(samples_file, ec);
  }
  WriteJsonFile(options.output_dir / kBeliefFileName, json);
  summary.belief_file = options.output_dir / kBeliefFileName;
  summary.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  SEEREACH_LOG_INFO("{}", summary.ToText());
  return summary;
}

}  // namespace seereach
