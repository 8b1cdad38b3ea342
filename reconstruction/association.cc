#include "reconstruction/association.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <limits>
#include <mutex>
#include <queue>
#include <set>
#include <span>
#include <thread>
#include <tuple>
#include <unordered_map>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "core/camera_model.h"
#include "core/error.h"
#include "core/keypoints.h"
#include "core/math.h"
#include "core/parallel.h"
#include "reconstruction/triangulation.h"

namespace seereach {
namespace {

using Clock = std::chrono::steady_clock;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kNumCategories = 2;

double Seconds(Clock::time_point since) { return std::chrono::duration<double>(Clock::now() - since).count(); }

// Index of the median in a sorted list of n errors: the upper median, so
// that a strict majority of the keypoints must be within the gate
// (n = 2: both; n = 3: two; n = 5: three).
int MedianIndex(int n) { return n / 2; }

// The apparent radius over focal length of a bunch detection (normalised
// units): the median of the two rim half-widths (rim_top..rim_bottom,
// rim_left..rim_right) and the four rim distances from the detection's own
// centre, as far as they are labelled. The median of up to six keeps one
// outlier rim keypoint harmless. 0 when no rim keypoint is usable.
constexpr int kNumRim = 4;
const char* const kRimNames[kNumRim] = {"rim_top", "rim_bottom", "rim_left", "rim_right"};

// The bunch rim keypoints in normalised coordinates (nullopt: not labelled).
std::array<std::optional<Eigen::Vector2d>, kNumRim> RimPoints(const KeypointAnnotation& an,
                                                              const KeypointCategory& category, const Camera& camera,
                                                              int min_visibility) {
  std::array<std::optional<Eigen::Vector2d>, kNumRim> rim;
  for (int i = 0; i < kNumRim; ++i) {
    const auto pos = std::find(category.keypoint_names.begin(), category.keypoint_names.end(), kRimNames[i]);
    const size_t k = pos - category.keypoint_names.begin();
    if (pos == category.keypoint_names.end() || k >= an.keypoints.size()) continue;
    const Keypoint& kp = an.keypoints[k];
    if (kp.visibility < min_visibility || !std::isfinite(kp.x) || !std::isfinite(kp.y)) continue;
    rim[i] = UnprojectToNormalized(camera, Eigen::Vector2d(kp.x, kp.y));
  }
  return rim;
}

double RimScale(const std::array<std::optional<Eigen::Vector2d>, kNumRim>& rim,
                const std::optional<Eigen::Vector2d>& centre) {
  std::vector<double> estimates;
  if (rim[0] && rim[1]) estimates.push_back(0.5 * (rim[1]->y() - rim[0]->y()));
  if (rim[2] && rim[3]) estimates.push_back(0.5 * (rim[3]->x() - rim[2]->x()));
  if (centre) {
    for (int i = 0; i < kNumRim; ++i) {
      if (rim[i]) estimates.push_back(std::abs(i < 2 ? rim[i]->y() - centre->y() : rim[i]->x() - centre->x()));
    }
  }
  if (estimates.empty()) return 0;
  std::sort(estimates.begin(), estimates.end());
  const size_t n = estimates.size();
  const double median = n % 2 ? estimates[n / 2] : 0.5 * (estimates[n / 2 - 1] + estimates[n / 2]);
  return median > 0 && std::isfinite(median) ? median : 0;
}

std::vector<int> Members(const std::map<int, int>& members) {
  std::vector<int> out;
  for (const auto& [view, detection] : members) out.push_back(detection);
  return out;
}

struct ViewGeometry {
  int64_t view_id = 0;
  const Camera* camera = nullptr;
  Pose cam_from_world;
  Eigen::Matrix3d rotation_cw = Eigen::Matrix3d::Identity();
  Eigen::Vector3d centre_world = Eigen::Vector3d::Zero();
  Matrix6d pose_covariance = Matrix6d::Zero();
  // Keypoint noise in normalised units, per axis: exact for PINHOLE; for
  // the other models the largest over the image border, for the prefilters
  // (Predict maps the pixel noise through the lens at the point).
  Eigen::Vector2d pixel_variance = Eigen::Vector2d::Ones();
  double sigma_px = 1;
  // Per-axis angular variance of a ray at min_depth (epipolar prefilter).
  double ray_variance_at_min_depth = 0;
  // The image in normalised coordinates: the bounding box of its undistorted
  // border, and the largest squared radius of that box.
  Eigen::Vector2d image_min_n = Eigen::Vector2d::Zero(), image_max_n = Eigen::Vector2d::Zero();
  double image_max_r2 = 0;
  // Largest eigenvalues of the pose covariance's rotation (rad^2) and
  // translation (m^2) blocks.
  double rotation_variance = 0, translation_variance = 0;
  // The view's region (world axis-aligned box): the image pyramid, widened
  // by the largest InView margin, from the centre out to max_depth_m. Every
  // point InView accepts lies in it. Unbounded without a depth limit.
  Eigen::Vector3d region_min = Eigen::Vector3d::Constant(-kInf), region_max = Eigen::Vector3d::Constant(kInf);
};

struct Detection {
  int64_t annotation_id = 0;
  int view = 0;  // index into the view geometry
  int category = 0;
  // Normalised coordinates of the point keypoints, by slot; valid[k] says
  // whether slot k is usable in this detection.
  std::vector<Eigen::Vector2d> normalized;
  std::vector<char> valid;
  int num_valid = 0;
  // Bunches: the apparent radius over focal length (normalised units) from
  // the rim keypoints, so radius / depth; 0 when unknown.
  double scale = 0;
  // Bunches: the rim keypoints (normalised), rim_valid[i] when labelled.
  std::array<Eigen::Vector2d, kNumRim> rim;
  std::array<char, kNumRim> rim_valid{};
};

struct PointEstimate {
  bool ok = false;
  Eigen::Vector3d point_world = Eigen::Vector3d::Zero();
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
};

// A 3D hypothesis of one instance: a point (with covariance) per keypoint slot.
using Hypothesis = std::vector<PointEstimate>;

struct Seed {
  int det_a = 0, det_b = 0;  // detection indices, det_a < det_b
  Hypothesis hypothesis;
  double angle_deg = 0;
  // Current score; epoch says against which assignment state it was computed.
  int score = 0;
  double cost = 0;
  int epoch = -1;
  // Set once the seed reached the top and was refined into a track at the
  // current epoch: its score is then the refined track's size.
  bool refined = false;
  std::map<int, int> members;  // view -> detection
  AssociationTrack track;
};

class Associator {
 public:
  Associator(const Session& session, const AssociationOptions& options) : session_(session), o_(options) {}

  AssociationResult Run();

 private:
  // Projection of a world point into view v in normalised coordinates,
  // with its Jacobian w.r.t. the point and the observation covariance
  // (pixel noise + pose noise). Returns false when the point is closer
  // than min_depth.
  bool Predict(int v, const Eigen::Vector3d& x_world, Eigen::Vector2d* xn, Eigen::Matrix<double, 2, 3>* j_point,
               Eigen::Matrix2d* observation_cov) const {
    const ViewGeometry& g = views_[v];
    const Eigen::Vector3d xc = g.cam_from_world * x_world;
    if (!(xc.z() >= o_.min_depth_m)) return false;
    const double iz = 1.0 / xc.z();
    *xn = xc.head<2>() * iz;
    Eigen::Matrix<double, 2, 3> jp;
    jp << iz, 0, -xn->x() * iz, 0, iz, -xn->y() * iz;
    *j_point = jp * g.rotation_cw;
    Eigen::Matrix<double, 2, 6> j_pose;
    j_pose.leftCols<3>() = *j_point * Skew(x_world - g.centre_world);
    j_pose.rightCols<3>() = -*j_point;
    *observation_cov = j_pose * g.pose_covariance * j_pose.transpose();
    if (g.camera->model == CameraModelType::kPinhole) {
      observation_cov->diagonal() += g.pixel_variance;
    } else {
      *observation_cov += NormalizedPixelCovariance(g, *xn);
    }
    return true;
  }

  // Isotropic pixel noise in normalised units at a normalised point.
  static Eigen::Matrix2d NormalizedPixelCovariance(const ViewGeometry& g, const Eigen::Vector2d& xn) {
    const Eigen::Matrix2d to_normalized = NormalizedToPixelJacobian(*g.camera, xn).inverse();
    return g.sigma_px * g.sigma_px * to_normalized * to_normalized.transpose();
  }

  // Mahalanobis distance of observation `x` in view v from a point estimate.
  double Distance(int v, const PointEstimate& p, const Eigen::Vector2d& x) const {
    Eigen::Vector2d xn;
    Eigen::Matrix<double, 2, 3> j;
    Eigen::Matrix2d s;
    if (!Predict(v, p.point_world, &xn, &j, &s)) return kInf;
    s += j * p.covariance * j.transpose();
    const Eigen::Vector2d r = x - xn;
    return std::sqrt(r.dot(s.inverse() * r));
  }

  // Normalised projection and depth of a world point in view v, without
  // the noise model: the cheap test before Predict.
  void Project(int v, const Eigen::Vector3d& x_world, Eigen::Vector2d* xn, double* depth) const {
    const Eigen::Vector3d xc = views_[v].cam_from_world * x_world;
    *depth = xc.z();
    *xn = xc.head<2>() / xc.z();
  }

  // The margin InView widens the image by for a point at `distance2`
  // (squared metres) from the camera.
  double ImageMargin(const ViewGeometry& g, double distance2) const {
    const double f = 1.0 + g.image_max_r2;
    return o_.max_mahalanobis * std::sqrt(g.pixel_variance.maxCoeff() + f * f * g.rotation_variance +
                                          f * g.translation_variance / distance2);
  }

  // Whether a world point at `depth` (>= min_depth_m) can be a labelled
  // keypoint in view v: within max_depth_m, and its projection in the image,
  // up to the gate of a point at the image border (pixel noise and pose
  // noise; rotation noise moves a point at normalised radius r by (1 + r^2)
  // times the angle). Labelled keypoints are inside the image, and the
  // linearised gate of a point predicted far outside it means nothing: at
  // 80 degrees off the axis 0.2 degree of rotation noise spans the whole
  // image.
  bool InView(int v, const Eigen::Vector3d& x_world, const Eigen::Vector2d& xn, double depth) const {
    const ViewGeometry& g = views_[v];
    if (!(depth <= o_.max_depth_m)) return false;
    const double margin = ImageMargin(g, (x_world - g.centre_world).squaredNorm());
    return (xn.array() >= g.image_min_n.array() - margin).all() && (xn.array() <= g.image_max_n.array() + margin).all();
  }

  // The views whose region holds at least one usable point of `h`, in
  // increasing order: the only views where the hypothesis can be InView.
  std::vector<int> ViewsHolding(const Hypothesis& h) const;

  // Weighted multi-view triangulation of one point from (view, normalised
  // observation) pairs: DLT, then Gauss-Newton on the Mahalanobis residuals;
  // the covariance is the inverse of the Gauss-Newton information.
  PointEstimate Triangulate(const std::vector<std::pair<int, Eigen::Vector2d>>& obs) const {
    if (obs.size() < 2) return PointEstimate{};
    std::vector<Pose> poses;
    std::vector<Eigen::Vector2d> xs;
    for (const auto& [v, x] : obs) {
      poses.push_back(views_[v].cam_from_world);
      xs.push_back(x);
    }
    const std::optional<Eigen::Vector3d> init = TriangulateDlt(poses, xs);
    if (!init) return PointEstimate{};
    return RefinePoint(obs, *init);
  }

  // The same from two views, started from the midpoint of the rays' closest
  // approach (the seeds triangulate millions of pairs; the Gauss-Newton
  // steps below converge to the same point from either start).
  PointEstimate TriangulatePair(int va, const Eigen::Vector2d& xa, int vb, const Eigen::Vector2d& xb) const {
    const ViewGeometry& ga = views_[va];
    const ViewGeometry& gb = views_[vb];
    const Eigen::Vector3d ray_a = ga.rotation_cw.transpose() * xa.homogeneous();
    const Eigen::Vector3d ray_b = gb.rotation_cw.transpose() * xb.homogeneous();
    const Eigen::Vector3d w = ga.centre_world - gb.centre_world;
    const double aa = ray_a.squaredNorm(), ab = ray_a.dot(ray_b), bb = ray_b.squaredNorm();
    const double aw = ray_a.dot(w), bw = ray_b.dot(w);
    const double denom = aa * bb - ab * ab;
    // Parallel rays have no midpoint (and no usable depth).
    if (!(denom > 1e-12 * aa * bb)) return PointEstimate{};
    const double s = (ab * bw - bb * aw) / denom, t = (aa * bw - ab * aw) / denom;
    const Eigen::Vector3d init = 0.5 * (ga.centre_world + s * ray_a + gb.centre_world + t * ray_b);
    const std::array<std::pair<int, Eigen::Vector2d>, 2> obs{{{va, xa}, {vb, xb}}};
    return RefinePoint(obs, init);
  }

  // Gauss-Newton on the Mahalanobis residuals from `init`.
  PointEstimate RefinePoint(std::span<const std::pair<int, Eigen::Vector2d>> obs, const Eigen::Vector3d& init) const {
    PointEstimate out;
    Eigen::Vector3d x = init;
    Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
    for (int iter = 0; iter < 5; ++iter) {
      info.setZero();
      Eigen::Vector3d grad = Eigen::Vector3d::Zero();
      for (const auto& [v, xo] : obs) {
        Eigen::Vector2d xn;
        Eigen::Matrix<double, 2, 3> j;
        Eigen::Matrix2d s;
        if (!Predict(v, x, &xn, &j, &s)) return out;
        const Eigen::Matrix2d w = s.inverse();
        info += j.transpose() * w * j;
        grad += j.transpose() * w * (xo - xn);
      }
      const Eigen::FullPivLU<Eigen::Matrix3d> lu(info);
      if (!lu.isInvertible()) return out;
      const Eigen::Vector3d step = lu.solve(grad);
      if (!step.allFinite()) return out;
      x += step;
      if (step.norm() < 1e-9) break;
    }
    const Eigen::FullPivLU<Eigen::Matrix3d> lu(info);
    if (!lu.isInvertible() || !x.allFinite()) return out;
    out.ok = true;
    out.point_world = x;
    out.covariance = lu.inverse();
    return out;
  }

  // Two-view seed from detections a and b (different views), or nullopt.
  std::optional<Seed> MakeSeed(int a, int b) const;
  // Views supporting a hypothesis: for each view not in `fixed_views`, the
  // best unassigned detection within the gate. Returns (view -> detection).
  // `radius_m` > 0: bunch detections whose rim scale times the predicted
  // depth differs from it by more than max_bunch_scale_ratio are skipped.
  std::map<int, int> Support(const Hypothesis& h, int category, const std::set<int>& fixed_views, double radius_m,
                             double* cost) const;
  // The radius of a bunch hypothesis: the median over detections with a rim
  // scale of scale x depth of the hypothesis centre; 0 when unknown (or not
  // a bunch, or the check is off).
  double HypothesisRadius(const Hypothesis& h, int category, const std::vector<int>& detections) const;
  void ScoreSeed(Seed* seed) const;
  // Refines a track until membership is stable; returns the final members
  // (view -> detection) and fills the track's geometry.
  // `cost` is set to minus the number of inlier keypoint observations (lower is better).
  std::map<int, int> Refine(std::map<int, int> members, int category, AssociationTrack* track, double* cost);

  // View geometry of every view whose camera is known.
  void PrepareViews();
  // The grid of view regions and each view's overlapping views (with a
  // depth limit only).
  void IndexRegions();
  // Grid cell of a world point (clamped to the grid) and its hash key.
  static constexpr double kMaxCell = (1 << 21) - 1;
  Eigen::Vector3i Cell(const Eigen::Vector3d& x_world) const;
  static uint64_t CellKey(const Eigen::Vector3i& cell);

  const Session& session_;
  const AssociationOptions& o_;
  std::vector<ViewGeometry> views_;
  std::map<int64_t, int> view_index_;
  std::vector<Detection> detections_;
  // Detections by (category, view).
  std::vector<std::vector<std::vector<int>>> by_view_;
  std::vector<int> num_slots_;  // per category
  std::vector<std::vector<std::string>> slot_names_;
  std::vector<char> assigned_;
  // With a depth limit: a grid over the view regions (cell key -> views
  // whose region meets the cell) and, per view, the other views whose
  // regions overlap its own, in increasing order.
  bool bounded_ = false;
  Eigen::Vector3d grid_origin_ = Eigen::Vector3d::Zero();
  double cell_m_ = 1;
  std::unordered_map<uint64_t, std::vector<int>> views_of_cell_;
  std::vector<std::vector<int>> overlapping_;
  int refine_rounds_ = 0;
  int centre_slot_ = -1;  // the bunch "centre" slot
};

std::optional<Seed> Associator::MakeSeed(int a, int b) const {
  const Detection& da = detections_[a];
  const Detection& db = detections_[b];
  const ViewGeometry& ga = views_[da.view];
  const ViewGeometry& gb = views_[db.view];
  // Epipolar prefilter (Sampson distance with per-view isotropic noise,
  // pose noise taken at min_depth): the median over shared keypoints.
  const Eigen::Matrix3d r_ba = gb.rotation_cw * ga.rotation_cw.transpose();
  const Eigen::Vector3d t_ba = gb.cam_from_world.translation - r_ba * ga.cam_from_world.translation;
  const Eigen::Matrix3d essential = Skew(t_ba) * r_ba;
  const double var_a = ga.pixel_variance.mean() + ga.ray_variance_at_min_depth;
  const double var_b = gb.pixel_variance.mean() + gb.ray_variance_at_min_depth;
  // Buffers reused across the millions of pairs a thread tests.
  thread_local std::vector<double> epipolar, sorted;
  thread_local std::vector<int> shared;
  epipolar.clear();
  shared.clear();
  for (size_t k = 0; k < da.valid.size(); ++k) {
    if (!da.valid[k] || !db.valid[k]) continue;
    const Eigen::Vector3d xa = da.normalized[k].homogeneous();
    const Eigen::Vector3d xb = db.normalized[k].homogeneous();
    const Eigen::Vector3d line_b = essential * xa;
    const Eigen::Vector3d line_a = essential.transpose() * xb;
    const double denom = line_b.head<2>().squaredNorm() * var_b + line_a.head<2>().squaredNorm() * var_a;
    epipolar.push_back(denom > 0 ? std::abs(xb.dot(line_b)) / std::sqrt(denom) : kInf);
    shared.push_back(static_cast<int>(k));
  }
  if (shared.empty()) return std::nullopt;
  sorted = epipolar;
  std::nth_element(sorted.begin(), sorted.begin() + MedianIndex(static_cast<int>(sorted.size())), sorted.end());
  if (!(sorted[MedianIndex(static_cast<int>(sorted.size()))] <= o_.max_epipolar_sigma)) return std::nullopt;

  // Two-view triangulation of every shared keypoint; a strict majority must
  // fit both views and lie in front of both cameras.
  Seed seed;
  seed.det_a = a;
  seed.det_b = b;
  seed.hypothesis.assign(da.valid.size(), PointEstimate{});
  const int need = MedianIndex(static_cast<int>(shared.size())) + 1;
  int agree = 0, disagree = 0;
  for (size_t s = 0; s < shared.size(); ++s) {
    // Once the majority is out of reach the rest cannot change the answer.
    if (static_cast<int>(shared.size()) - disagree < need) return std::nullopt;
    ++disagree;
    const int k = shared[s];
    if (!(epipolar[s] <= o_.max_epipolar_sigma)) continue;
    PointEstimate p = TriangulatePair(da.view, da.normalized[k], db.view, db.normalized[k]);
    if (!p.ok) continue;
    Eigen::Vector2d xn;
    double depth = 0;
    Project(da.view, p.point_world, &xn, &depth);
    if (!InView(da.view, p.point_world, xn, depth)) continue;
    Project(db.view, p.point_world, &xn, &depth);
    if (!InView(db.view, p.point_world, xn, depth)) continue;
    // The fit's own residuals: the point is not yet uncertain about itself.
    PointEstimate fixed = p;
    fixed.covariance.setZero();
    if (!(Distance(da.view, fixed, da.normalized[k]) <= o_.max_mahalanobis) ||
        !(Distance(db.view, fixed, db.normalized[k]) <= o_.max_mahalanobis)) {
      continue;
    }
    seed.angle_deg = std::max(seed.angle_deg,
                              TriangulationAngle(ga.centre_world, gb.centre_world, p.point_world) / kRadiansPerDegree);
    seed.hypothesis[k] = p;
    --disagree;
    ++agree;
  }
  if (agree < need) return std::nullopt;
  if (!(seed.angle_deg >= o_.min_seed_angle_deg)) return std::nullopt;
  // Two detections of one bunch agree on its size (scale x depth).
  if (o_.max_bunch_scale_ratio > 0 && da.scale > 0 && db.scale > 0 && centre_slot_ >= 0 &&
      seed.hypothesis[centre_slot_].ok) {
    const Eigen::Vector3d& x = seed.hypothesis[centre_slot_].point_world;
    const double ratio = (ga.cam_from_world * x).z() * da.scale / ((gb.cam_from_world * x).z() * db.scale);
    if (!(ratio <= o_.max_bunch_scale_ratio && ratio * o_.max_bunch_scale_ratio >= 1.0)) return std::nullopt;
  }
  return seed;
}

double Associator::HypothesisRadius(const Hypothesis& h, int category, const std::vector<int>& detections) const {
  if (o_.max_bunch_scale_ratio <= 0 || kObjectCategories[category] != ObjectCategory::kBunch || centre_slot_ < 0 ||
      !h[centre_slot_].ok) {
    return 0;
  }
  std::vector<double> radii;
  for (int d : detections) {
    const Detection& det = detections_[d];
    if (!(det.scale > 0)) continue;
    const double z = (views_[det.view].cam_from_world * h[centre_slot_].point_world).z();
    if (z > 0) radii.push_back(z * det.scale);
  }
  if (radii.empty()) return 0;
  std::sort(radii.begin(), radii.end());
  const size_t n = radii.size();
  return n % 2 ? radii[n / 2] : 0.5 * (radii[n / 2 - 1] + radii[n / 2]);
}

std::map<int, int> Associator::Support(const Hypothesis& h, int category, const std::set<int>& fixed_views,
                                       double radius_m, double* cost) const {
  std::map<int, int> support;
  *cost = 0;
  // Per view: predicted position and gate radius of each hypothesis point,
  // so most detections are rejected by a squared distance.
  const int slots = static_cast<int>(h.size());
  std::vector<Eigen::Vector2d> predicted(slots);
  std::vector<Eigen::Matrix2d> inverse_cov(slots);
  std::vector<double> radius2(slots);
  std::vector<char> usable(slots);
  std::array<Eigen::Vector2d, kNumRim> rim_predicted;
  std::array<Eigen::Matrix2d, kNumRim> rim_inverse_cov;
  std::array<double, kNumRim> rim_radius2{};
  const double gate2 = o_.max_mahalanobis * o_.max_mahalanobis;
  std::vector<double> errors;
  for (int v : ViewsHolding(h)) {
    if (fixed_views.count(v)) continue;
    const std::vector<int>& candidates = by_view_[category][v];
    if (candidates.empty()) continue;
    bool any = false, behind = false;
    for (int k = 0; k < slots; ++k) {
      usable[k] = 0;
      if (!h[k].ok) continue;
      double depth = 0;
      Project(v, h[k].point_world, &predicted[k], &depth);
      if (!(depth >= o_.min_depth_m)) {
        behind = true;
        break;
      }
      // A point predicted outside the image cannot match a labelled
      // keypoint: detections that label it count it as a miss.
      if (!InView(v, h[k].point_world, predicted[k], depth)) {
        radius2[k] = -1;
        continue;
      }
      Eigen::Matrix<double, 2, 3> j;
      Eigen::Matrix2d s;
      Predict(v, h[k].point_world, &predicted[k], &j, &s);
      s += j * h[k].covariance * j.transpose();
      inverse_cov[k] = s.inverse();
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(s, Eigen::EigenvaluesOnly);
      radius2[k] = gate2 * eig.eigenvalues().maxCoeff();
      usable[k] = 1;
      any = true;
    }
    // A track must be in front of every camera it is seen in.
    if (!any || behind) continue;
    // Bunches of known radius: the rim keypoints are where the annotation
    // puts them, the centre -/+ radius along the camera's y (top, bottom)
    // and x (left, right) axes; their gate adds the centre's uncertainty and
    // bunch_rim_sigma_fraction of the radius along the axis.
    const bool use_rim = radius_m > 0 && centre_slot_ >= 0 && h[centre_slot_].ok;
    if (use_rim) {
      const ViewGeometry& g = views_[v];
      for (int i = 0; i < kNumRim; ++i) {
        const Eigen::Vector3d axis = g.rotation_cw.row(i < 2 ? 1 : 0).transpose();
        const Eigen::Vector3d x_world = h[centre_slot_].point_world + (i % 2 == 0 ? -radius_m : radius_m) * axis;
        Eigen::Matrix<double, 2, 3> j;
        Eigen::Matrix2d cov;
        if (!Predict(v, x_world, &rim_predicted[i], &j, &cov) ||
            !InView(v, x_world, rim_predicted[i], (g.cam_from_world * x_world).z())) {
          rim_radius2[i] = -1;
          continue;
        }
        const Eigen::Vector2d along = j * axis * (o_.bunch_rim_sigma_fraction * radius_m);
        cov += j * h[centre_slot_].covariance * j.transpose() + along * along.transpose();
        rim_inverse_cov[i] = cov.inverse();
        const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(cov, Eigen::EigenvaluesOnly);
        rim_radius2[i] = gate2 * eig.eigenvalues().maxCoeff();
      }
    }
    int best = -1;
    double best_error = kInf;
    for (int d : candidates) {
      if (assigned_[d]) continue;
      const Detection& det = detections_[d];
      errors.clear();
      int shared = 0;
      if (use_rim) {
        for (int i = 0; i < kNumRim; ++i) {
          if (!det.rim_valid[i]) continue;
          ++shared;
          const Eigen::Vector2d r = det.rim[i] - rim_predicted[i];
          if (r.squaredNorm() > rim_radius2[i]) continue;
          const double e2 = r.dot(rim_inverse_cov[i] * r);
          if (e2 <= gate2) errors.push_back(std::sqrt(e2));
        }
      }
      for (int k = 0; k < slots; ++k) {
        if (!h[k].ok || !det.valid[k]) continue;
        ++shared;
        const Eigen::Vector2d r = det.normalized[k] - predicted[k];
        if (r.squaredNorm() > radius2[k]) continue;
        const double e2 = r.dot(inverse_cov[k] * r);
        if (e2 <= gate2) errors.push_back(std::sqrt(e2));
      }
      const int need = MedianIndex(shared) + 1;
      if (shared == 0 || static_cast<int>(errors.size()) < need) continue;
      // The median over all shared slots, misses counting as infinite.
      std::sort(errors.begin(), errors.end());
      const double median = errors[MedianIndex(shared)];
      if (median < best_error) {
        best_error = median;
        best = d;
      }
    }
    if (best >= 0) {
      support[v] = best;
      *cost += best_error;
    }
  }
  return support;
}

void Associator::ScoreSeed(Seed* seed) const {
  const int category = detections_[seed->det_a].category;
  double cost = 0;
  const double radius = HypothesisRadius(seed->hypothesis, category, {seed->det_a, seed->det_b});
  const std::map<int, int> support = Support(
      seed->hypothesis, category, {detections_[seed->det_a].view, detections_[seed->det_b].view}, radius, &cost);
  seed->score = 2 + static_cast<int>(support.size());
  seed->cost = cost;
}

std::map<int, int> Associator::Refine(std::map<int, int> members, int category, AssociationTrack* track, double* cost) {
  const int slots = num_slots_[category];
  Hypothesis h(slots);
  std::vector<std::vector<std::pair<int, Eigen::Vector2d>>> inliers(slots);
  // Each keypoint from every member that has it, dropping the worst
  // observation until the rest fit.
  auto fit = [&] {
    for (int k = 0; k < slots; ++k) {
      std::vector<std::pair<int, Eigen::Vector2d>> obs;
      for (const auto& [v, d] : members) {
        if (detections_[d].valid[k]) obs.emplace_back(v, detections_[d].normalized[k]);
      }
      h[k] = PointEstimate{};
      while (obs.size() >= 2) {
        PointEstimate p = Triangulate(obs);
        if (!p.ok) break;
        PointEstimate fixed = p;
        fixed.covariance.setZero();
        size_t worst = 0;
        double worst_error = -1;
        for (size_t i = 0; i < obs.size(); ++i) {
          const double e = Distance(obs[i].first, fixed, obs[i].second);
          if (e > worst_error) {
            worst_error = e;
            worst = i;
          }
        }
        if (worst_error <= o_.max_mahalanobis) {
          h[k] = p;
          break;
        }
        obs.erase(obs.begin() + static_cast<std::ptrdiff_t>(worst));
      }
      inliers[k] = h[k].ok ? obs : std::vector<std::pair<int, Eigen::Vector2d>>{};
    }
  };
  bool converged = false;
  for (int round = 0; round < o_.max_refine_iterations && !converged; ++round) {
    ++refine_rounds_;
    fit();
    // Re-search every view, members included, against the refined points.
    double unused_cost = 0;
    std::map<int, int> next = Support(h, category, {}, HypothesisRadius(h, category, Members(members)), &unused_cost);
    converged = next == members;
    members = std::move(next);
    if (static_cast<int>(members.size()) < o_.min_track_views) break;
  }
  if (!converged) {
    // Still oscillating: keep the members that agree with a fit to all of them.
    fit();
    double unused_cost = 0;
    const std::map<int, int> next =
        Support(h, category, {}, HypothesisRadius(h, category, Members(members)), &unused_cost);
    std::map<int, int> kept;
    for (const auto& [v, d] : members) {
      const auto it = next.find(v);
      if (it != next.end() && it->second == d) kept[v] = d;
    }
    members = std::move(kept);
    fit();
  }
  *cost = 0;
  for (int k = 0; k < slots; ++k) *cost -= static_cast<double>(inliers[k].size());
  // Geometry of the final membership.
  std::vector<double> errors_px;
  double max_angle = 0;
  track->points_world.clear();
  for (int k = 0; k < slots; ++k) {
    if (!h[k].ok) continue;
    track->points_world[slot_names_[category][k]] = h[k].point_world;
    std::vector<int> used;
    for (const auto& [v, x] : inliers[k]) {
      if (!members.count(v)) continue;
      used.push_back(v);
      Eigen::Vector2d xn;
      Eigen::Matrix<double, 2, 3> j;
      Eigen::Matrix2d s;
      if (Predict(v, h[k].point_world, &xn, &j, &s)) {
        const Camera& camera = *views_[v].camera;
        errors_px.push_back((NormalizedToPixel(camera, x) - NormalizedToPixel(camera, xn)).norm());
      }
    }
    for (size_t a = 0; a < used.size(); ++a) {
      for (size_t b = a + 1; b < used.size(); ++b) {
        max_angle = std::max(max_angle, TriangulationAngle(views_[used[a]].centre_world, views_[used[b]].centre_world,
                                                           h[k].point_world));
      }
    }
  }
  if (!errors_px.empty()) {
    std::nth_element(errors_px.begin(), errors_px.begin() + static_cast<std::ptrdiff_t>(errors_px.size() / 2),
                     errors_px.end());
    track->median_error_px = errors_px[errors_px.size() / 2];
  }
  track->max_triangulation_angle_deg = max_angle / kRadiansPerDegree;
  return members;
}

void Associator::PrepareViews() {
  const double default_rot_var = std::pow(o_.default_pose_sigma_rotation_deg * kRadiansPerDegree, 2);
  const double default_trans_var = std::pow(o_.default_pose_sigma_translation_mm * 1e-3, 2);
  for (const View& view : session_.views) {
    const Camera* camera = session_.FindCamera(view.camera_id);
    if (!camera || !(camera->fx > 0) || !(camera->fy > 0)) continue;
    ViewGeometry g;
    g.view_id = view.id;
    g.camera = camera;
    g.cam_from_world = view.world_from_cam.Inverse();
    g.rotation_cw = g.cam_from_world.rotation.toRotationMatrix();
    g.centre_world = view.world_from_cam.translation;
    if (view.pose_covariance) {
      g.pose_covariance = *view.pose_covariance;
    } else {
      g.pose_covariance.diagonal() << default_rot_var, default_rot_var, default_rot_var, default_trans_var,
          default_trans_var, default_trans_var;
    }
    g.sigma_px = o_.sigma_px;
    g.pixel_variance = Eigen::Vector2d(std::pow(o_.sigma_px / camera->fx, 2), std::pow(o_.sigma_px / camera->fy, 2));
    g.ray_variance_at_min_depth =
        g.pose_covariance.topLeftCorner<3, 3>().trace() / 3.0 +
        g.pose_covariance.bottomRightCorner<3, 3>().trace() / 3.0 / (o_.min_depth_m * o_.min_depth_m);
    {
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> rot(g.pose_covariance.topLeftCorner<3, 3>(),
                                                               Eigen::EigenvaluesOnly);
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> trans(g.pose_covariance.bottomRightCorner<3, 3>(),
                                                                 Eigen::EigenvaluesOnly);
      g.rotation_variance = std::max(0.0, rot.eigenvalues().maxCoeff());
      g.translation_variance = std::max(0.0, trans.eigenvalues().maxCoeff());
    }
    // The image border, sampled and undistorted (pixel centres at integers,
    // so the image spans -0.5 .. size - 0.5).
    g.image_min_n = Eigen::Vector2d::Constant(kInf);
    g.image_max_n = Eigen::Vector2d::Constant(-kInf);
    constexpr int kBorderSamples = 16;
    for (int i = 0; i <= kBorderSamples; ++i) {
      const double u = -0.5 + camera->width * static_cast<double>(i) / kBorderSamples;
      const double w = -0.5 + camera->height * static_cast<double>(i) / kBorderSamples;
      for (const Eigen::Vector2d& px : {Eigen::Vector2d(u, -0.5), Eigen::Vector2d(u, camera->height - 0.5),
                                        Eigen::Vector2d(-0.5, w), Eigen::Vector2d(camera->width - 0.5, w)}) {
        const std::optional<Eigen::Vector2d> xn = UnprojectToNormalized(*camera, px);
        if (!xn) continue;
        g.image_min_n = g.image_min_n.cwiseMin(*xn);
        g.image_max_n = g.image_max_n.cwiseMax(*xn);
        if (camera->model != CameraModelType::kPinhole) {
          g.pixel_variance = g.pixel_variance.cwiseMax(NormalizedPixelCovariance(g, *xn).diagonal());
        }
      }
    }
    if (!g.image_min_n.allFinite() || !g.image_max_n.allFinite()) continue;
    g.image_max_r2 = std::max(g.image_min_n.cwiseAbs2().sum(), g.image_max_n.cwiseAbs2().sum());
    g.image_max_r2 = std::max({g.image_max_r2, Eigen::Vector2d(g.image_min_n.x(), g.image_max_n.y()).squaredNorm(),
                               Eigen::Vector2d(g.image_max_n.x(), g.image_min_n.y()).squaredNorm()});
    if (std::isfinite(o_.max_depth_m)) {
      // The pyramid is the convex hull of the centre and its far corners.
      const double margin = ImageMargin(g, o_.min_depth_m * o_.min_depth_m);
      const Eigen::Vector2d lo = g.image_min_n.array() - margin, hi = g.image_max_n.array() + margin;
      g.region_min = g.region_max = g.centre_world;
      for (const Eigen::Vector2d& corner : {lo, hi, Eigen::Vector2d(lo.x(), hi.y()), Eigen::Vector2d(hi.x(), lo.y())}) {
        const Eigen::Vector3d x_world =
            g.centre_world +
            g.rotation_cw.transpose() * (o_.max_depth_m * Eigen::Vector3d(corner.x(), corner.y(), 1.0));
        g.region_min = g.region_min.cwiseMin(x_world);
        g.region_max = g.region_max.cwiseMax(x_world);
      }
      // Rounding: a point on the boundary stays inside.
      g.region_min.array() -= 1e-6;
      g.region_max.array() += 1e-6;
    }
    view_index_[view.id] = static_cast<int>(views_.size());
    views_.push_back(g);
  }
}

Eigen::Vector3i Associator::Cell(const Eigen::Vector3d& x_world) const {
  Eigen::Vector3i cell;
  for (int i = 0; i < 3; ++i) {
    cell[i] = static_cast<int>(std::clamp(std::floor((x_world[i] - grid_origin_[i]) / cell_m_), 0.0, kMaxCell));
  }
  return cell;
}

uint64_t Associator::CellKey(const Eigen::Vector3i& cell) {
  return (static_cast<uint64_t>(cell[0]) << 42) | (static_cast<uint64_t>(cell[1]) << 21) |
         static_cast<uint64_t>(cell[2]);
}

void Associator::IndexRegions() {
  bounded_ = std::isfinite(o_.max_depth_m) && !views_.empty();
  if (!bounded_) return;
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(kInf), hi = Eigen::Vector3d::Constant(-kInf);
  for (const ViewGeometry& g : views_) {
    lo = lo.cwiseMin(g.region_min);
    hi = hi.cwiseMax(g.region_max);
  }
  grid_origin_ = lo;
  // Cells of half the depth limit: a view's region meets a few per axis;
  // coarser when the regions span more than the key's cells per axis.
  cell_m_ = std::max(0.5 * o_.max_depth_m, (hi - lo).maxCoeff() / (0.5 * kMaxCell));
  auto overlap = [](const ViewGeometry& a, const ViewGeometry& b) {
    return (a.region_min.array() <= b.region_max.array()).all() && (b.region_min.array() <= a.region_max.array()).all();
  };
  std::vector<std::vector<uint64_t>> cells_of(views_.size());
  for (int v = 0; v < static_cast<int>(views_.size()); ++v) {
    const ViewGeometry& g = views_[v];
    const Eigen::Vector3i first = Cell(g.region_min), last = Cell(g.region_max);
    for (int x = first[0]; x <= last[0]; ++x) {
      for (int y = first[1]; y <= last[1]; ++y) {
        for (int z = first[2]; z <= last[2]; ++z) {
          const uint64_t key = CellKey(Eigen::Vector3i(x, y, z));
          views_of_cell_[key].push_back(v);
          cells_of[v].push_back(key);
        }
      }
    }
  }
  overlapping_.assign(views_.size(), {});
  ParallelFor(static_cast<int>(views_.size()), o_.num_threads, [&](int v) {
    std::vector<int>& out = overlapping_[v];
    for (uint64_t key : cells_of[v]) {
      for (int w : views_of_cell_.at(key)) {
        if (w != v && overlap(views_[v], views_[w])) out.push_back(w);
      }
    }
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
  });
}

std::vector<int> Associator::ViewsHolding(const Hypothesis& h) const {
  std::vector<int> out;
  if (!bounded_) {
    out.resize(views_.size());
    for (int v = 0; v < static_cast<int>(views_.size()); ++v) out[v] = v;
    return out;
  }
  for (const PointEstimate& p : h) {
    if (!p.ok) continue;
    const auto it = views_of_cell_.find(CellKey(Cell(p.point_world)));
    if (it == views_of_cell_.end()) continue;
    for (int v : it->second) {
      const ViewGeometry& g = views_[v];
      if ((p.point_world.array() >= g.region_min.array()).all() &&
          (p.point_world.array() <= g.region_max.array()).all()) {
        out.push_back(v);
      }
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

AssociationResult Associator::Run() {
  const Clock::time_point start = Clock::now();
  AssociationResult result;
  if (!session_.annotations) return result;
  const Annotations& annotations = *session_.annotations;
  PrepareViews();

  // Point keypoint slots per category, by name, from the category's own list.
  num_slots_.assign(kNumCategories, 0);
  slot_names_.assign(kNumCategories, {});
  std::map<int64_t, std::pair<int, std::vector<int>>> category_slots;  // category id -> (category, slot per keypoint)
  for (const KeypointCategory& c : annotations.categories) {
    for (int ci = 0; ci < kNumCategories; ++ci) {
      if (c.object() != kObjectCategories[ci] || !slot_names_[ci].empty()) continue;
      std::vector<int> slot_of(c.keypoint_names.size(), -1);
      for (size_t i = 0; i < c.keypoint_names.size(); ++i) {
        if (IsRimKeypoint(kObjectCategories[ci], c.keypoint_names[i])) continue;
        slot_of[i] = static_cast<int>(slot_names_[ci].size());
        slot_names_[ci].push_back(c.keypoint_names[i]);
      }
      num_slots_[ci] = static_cast<int>(slot_names_[ci].size());
      category_slots[c.id] = {ci, slot_of};
    }
  }
  {
    const auto& names = slot_names_[0];  // bunch
    const auto it = std::find(names.begin(), names.end(), "centre");
    centre_slot_ = it == names.end() ? -1 : static_cast<int>(it - names.begin());
  }

  // Detections, in annotation id order.
  std::vector<const KeypointAnnotation*> ordered;
  for (const KeypointAnnotation& an : annotations.annotations) ordered.push_back(&an);
  std::sort(ordered.begin(), ordered.end(), [](auto* a, auto* b) { return a->id < b->id; });
  by_view_.assign(kNumCategories, std::vector<std::vector<int>>(views_.size()));
  std::vector<int> detection_of(ordered.size(), -1);
  for (size_t i = 0; i < ordered.size(); ++i) {
    const KeypointAnnotation& an = *ordered[i];
    DetectionAssignment out;
    out.annotation_id = an.id;
    out.view_id = an.view_id;
    const KeypointCategory* category = annotations.FindCategory(an.category_id);
    if (category != nullptr) out.category = category->object();
    const auto cs = category_slots.find(an.category_id);
    const auto vi = view_index_.find(an.view_id);
    if (cs == category_slots.end() || an.keypoints.size() != category->keypoint_names.size()) {
      out.status = AssociationStatus::kUnsupportedCategory;
    } else if (vi == view_index_.end()) {
      out.status = AssociationStatus::kUnknownView;
    } else {
      const auto& [ci, slot_of] = cs->second;
      Detection d;
      d.annotation_id = an.id;
      d.view = vi->second;
      d.category = ci;
      d.normalized.assign(num_slots_[ci], Eigen::Vector2d::Zero());
      d.valid.assign(num_slots_[ci], 0);
      const Camera& camera = *views_[d.view].camera;
      for (size_t k = 0; k < an.keypoints.size(); ++k) {
        const Keypoint& kp = an.keypoints[k];
        if (slot_of[k] < 0 || kp.visibility < o_.min_visibility || !std::isfinite(kp.x) || !std::isfinite(kp.y)) {
          continue;
        }
        const std::optional<Eigen::Vector2d> xn = UnprojectToNormalized(camera, Eigen::Vector2d(kp.x, kp.y));
        if (!xn) continue;
        d.normalized[slot_of[k]] = *xn;
        d.valid[slot_of[k]] = 1;
        ++d.num_valid;
      }
      if (ci == 0) {
        const auto rim = RimPoints(an, *category, camera, o_.min_visibility);
        for (int i = 0; i < kNumRim; ++i) {
          d.rim_valid[i] = rim[i].has_value();
          if (rim[i]) d.rim[i] = *rim[i];
        }
        d.scale = RimScale(
            rim, centre_slot_ >= 0 && d.valid[centre_slot_] ? std::optional(d.normalized[centre_slot_]) : std::nullopt);
      }
      if (d.num_valid == 0) {
        out.status = AssociationStatus::kNoUsableKeypoints;
      } else {
        detection_of[i] = static_cast<int>(detections_.size());
        by_view_[ci][d.view].push_back(static_cast<int>(detections_.size()));
        detections_.push_back(std::move(d));
      }
    }
    result.detections.push_back(out);
  }
  assigned_.assign(detections_.size(), 0);
  IndexRegions();

  // Seeds: every pair of same-category detections in different views.
  const Clock::time_point seeds_start = Clock::now();
  const int num_det = static_cast<int>(detections_.size());
  std::vector<std::vector<Seed>> seeds_of(num_det);
  ParallelFor(num_det, o_.num_threads, [&](int a) {
    const Detection& da = detections_[a];
    if (!bounded_) {
      for (int b = a + 1; b < num_det; ++b) {
        const Detection& db = detections_[b];
        if (db.category != da.category || db.view == da.view) continue;
        if (std::optional<Seed> s = MakeSeed(a, b)) seeds_of[a].push_back(std::move(*s));
      }
      return;
    }
    for (int w : overlapping_[da.view]) {
      for (int b : by_view_[da.category][w]) {
        if (b <= a) continue;
        if (std::optional<Seed> s = MakeSeed(a, b)) seeds_of[a].push_back(std::move(*s));
      }
    }
    // Partners in detection order, as the unbounded search finds them.
    std::sort(seeds_of[a].begin(), seeds_of[a].end(), [](const Seed& x, const Seed& y) { return x.det_b < y.det_b; });
  });
  std::vector<Seed> seeds;
  std::vector<char> has_partner(detections_.size(), 0);
  for (auto& list : seeds_of) {
    for (Seed& s : list) {
      has_partner[s.det_a] = has_partner[s.det_b] = 1;
      seeds.push_back(std::move(s));
    }
  }
  seeds_of.clear();
  result.summary.num_seeds = static_cast<int>(seeds.size());
  result.summary.seeds_time_s = Seconds(seeds_start);

  const Clock::time_point scoring_start = Clock::now();
  ParallelFor(static_cast<int>(seeds.size()), o_.num_threads, [&](int i) {
    ScoreSeed(&seeds[i]);
    seeds[i].epoch = 0;
  });
  int num_scored = static_cast<int>(seeds.size());
  result.summary.scoring_time_s = Seconds(scoring_start);

  // Greedy best-first with lazy re-scoring. Key: more views, then lower
  // cost, then lower seed index (seeds are in annotation id order).
  const Clock::time_point greedy_start = Clock::now();
  using Key = std::tuple<int, double, int>;
  auto better = [](const Key& a, const Key& b) {
    if (std::get<0>(a) != std::get<0>(b)) return std::get<0>(a) < std::get<0>(b);
    if (std::get<1>(a) != std::get<1>(b)) return std::get<1>(a) > std::get<1>(b);
    return std::get<2>(a) > std::get<2>(b);
  };
  std::priority_queue<Key, std::vector<Key>, decltype(better)> queue(better);
  for (int i = 0; i < static_cast<int>(seeds.size()); ++i) queue.emplace(seeds[i].score, seeds[i].cost, i);
  int epoch = 0;
  struct Accepted {
    int category;
    std::vector<int> members;  // detection indices
    AssociationTrack track;
  };
  std::vector<Accepted> accepted;
  while (!queue.empty()) {
    const int i = std::get<2>(queue.top());
    queue.pop();
    Seed& seed = seeds[i];
    if (assigned_[seed.det_a] || assigned_[seed.det_b]) continue;
    if (seed.epoch != epoch) {
      ScoreSeed(&seed);
      seed.epoch = epoch;
      seed.refined = false;
      ++num_scored;
      queue.emplace(seed.score, seed.cost, i);
      continue;
    }
    const int category = detections_[seed.det_a].category;
    if (!seed.refined) {
      // Two-view hypotheses with a short baseline are uncertain in depth and
      // gather loose support; their refined size is what counts, so refine
      // before accepting and queue again with the refined score.
      double cost = 0;
      std::map<int, int> members =
          Support(seed.hypothesis, category, {detections_[seed.det_a].view, detections_[seed.det_b].view},
                  HypothesisRadius(seed.hypothesis, category, {seed.det_a, seed.det_b}), &cost);
      members[detections_[seed.det_a].view] = seed.det_a;
      members[detections_[seed.det_b].view] = seed.det_b;
      seed.track = AssociationTrack{};
      seed.track.category = kObjectCategories[category];
      seed.members = Refine(std::move(members), category, &seed.track, &seed.cost);
      seed.refined = true;
      seed.score = static_cast<int>(seed.members.size());
      if (seed.score < o_.min_track_views || seed.track.points_world.empty()) continue;
      queue.emplace(seed.score, seed.cost, i);
      continue;
    }
    const std::map<int, int> members = std::move(seed.members);
    AssociationTrack track = std::move(seed.track);
    Accepted a;
    a.category = category;
    for (const auto& [v, d] : members) {
      a.members.push_back(d);
      assigned_[d] = 1;
    }
    a.track = std::move(track);
    accepted.push_back(std::move(a));
    ++epoch;
  }
  result.summary.greedy_time_s = Seconds(greedy_start);

  // Deterministic numbering: category order, then smallest annotation id.
  for (Accepted& a : accepted) {
    std::sort(a.members.begin(), a.members.end(),
              [&](int x, int y) { return views_[detections_[x].view].view_id < views_[detections_[y].view].view_id; });
  }
  auto min_id = [&](const Accepted& a) {
    int64_t m = std::numeric_limits<int64_t>::max();
    for (int d : a.members) m = std::min(m, detections_[d].annotation_id);
    return m;
  };
  std::sort(accepted.begin(), accepted.end(), [&](const Accepted& a, const Accepted& b) {
    if (a.category != b.category) return a.category < b.category;
    return min_id(a) < min_id(b);
  });
  std::map<int64_t, int64_t> track_of_annotation;
  for (size_t t = 0; t < accepted.size(); ++t) {
    AssociationTrack& track = accepted[t].track;
    track.track_id = static_cast<int64_t>(t) + 1;
    for (int d : accepted[t].members) {
      track.annotation_ids.push_back(detections_[d].annotation_id);
      track.view_ids.push_back(views_[detections_[d].view].view_id);
      track_of_annotation[detections_[d].annotation_id] = track.track_id;
    }
    result.tracks.push_back(std::move(track));
  }
  for (size_t i = 0; i < result.detections.size(); ++i) {
    DetectionAssignment& out = result.detections[i];
    if (detection_of[i] < 0) continue;
    const auto it = track_of_annotation.find(out.annotation_id);
    if (it != track_of_annotation.end()) {
      out.track_id = it->second;
      out.status = AssociationStatus::kAssigned;
    } else {
      out.status =
          has_partner[detection_of[i]] ? AssociationStatus::kNotInAnyTrack : AssociationStatus::kNoConsistentPartner;
    }
  }

  AssociationSummary& s = result.summary;
  s.num_detections = static_cast<int>(result.detections.size());
  s.num_tracks = static_cast<int>(result.tracks.size());
  s.num_seeds_scored = num_scored;
  s.num_refine_rounds = refine_rounds_;
  for (const DetectionAssignment& d : result.detections) {
    ++s.num_by_status[AssociationStatusName(d.status)];
    if (d.track_id) ++s.num_assigned;
  }
  s.total_time_s = Seconds(start);
  return result;
}

}  // namespace

bool AssociationOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (!(sigma_px > 0) || !std::isfinite(sigma_px)) return fail("sigma_px must be positive");
  if (!(default_pose_sigma_rotation_deg >= 0) || !std::isfinite(default_pose_sigma_rotation_deg) ||
      !(default_pose_sigma_translation_mm >= 0) || !std::isfinite(default_pose_sigma_translation_mm)) {
    return fail("default pose sigmas must be finite and non-negative");
  }
  if (!(max_mahalanobis > 0) || !std::isfinite(max_mahalanobis)) return fail("max_mahalanobis must be positive");
  if (!(max_epipolar_sigma > 0) || !std::isfinite(max_epipolar_sigma)) {
    return fail("max_epipolar_sigma must be positive");
  }
  if (!(min_seed_angle_deg >= 0) || !(min_seed_angle_deg < 90)) return fail("min_seed_angle_deg must be in [0, 90)");
  if (!(min_depth_m > 0) || !std::isfinite(min_depth_m)) return fail("min_depth_m must be positive");
  if (!(max_depth_m > min_depth_m)) return fail("max_depth_m must be greater than min_depth_m (infinity: no limit)");
  if (min_visibility < 1 || min_visibility > 2) return fail("min_visibility must be 1 or 2");
  if (!(max_bunch_scale_ratio == 0 || max_bunch_scale_ratio > 1)) {
    return fail("max_bunch_scale_ratio must be 0 (off) or greater than 1");
  }
  if (!(bunch_rim_sigma_fraction >= 0) || !std::isfinite(bunch_rim_sigma_fraction)) {
    return fail("bunch_rim_sigma_fraction must be finite and non-negative");
  }
  if (min_track_views < 2) return fail("min_track_views must be at least 2");
  if (max_refine_iterations < 1) return fail("max_refine_iterations must be at least 1");
  if (num_threads < 1) return fail("num_threads must be at least 1");
  return true;
}

std::string AssociationStatusName(AssociationStatus status) {
  switch (status) {
    case AssociationStatus::kAssigned: return "assigned";
    case AssociationStatus::kUnsupportedCategory: return "unsupported_category";
    case AssociationStatus::kUnknownView: return "unknown_view";
    case AssociationStatus::kNoUsableKeypoints: return "no_usable_keypoints";
    case AssociationStatus::kNoConsistentPartner: return "no_consistent_partner";
    case AssociationStatus::kNotInAnyTrack: return "not_in_any_track";
  }
  return "unknown";
}

std::string AssociationSummary::ToText() const {
  char buf[256];
  std::snprintf(buf, sizeof buf, "association: %d detections, %d assigned to %d tracks (%d seeds, %d scorings); %.2f s",
                num_detections, num_assigned, num_tracks, num_seeds, num_seeds_scored, total_time_s);
  std::string text = buf;
  std::snprintf(buf, sizeof buf, " (seeds %.2f s, scoring %.2f s, greedy %.2f s)", seeds_time_s, scoring_time_s,
                greedy_time_s);
  text += buf;
  for (const auto& [name, count] : num_by_status) {
    if (name != "assigned") text += "; " + name + " " + std::to_string(count);
  }
  return text;
}

const DetectionAssignment* AssociationResult::Find(int64_t annotation_id) const {
  const auto it = std::lower_bound(detections.begin(), detections.end(), annotation_id,
                                   [](const DetectionAssignment& d, int64_t id) { return d.annotation_id < id; });
  return it != detections.end() && it->annotation_id == annotation_id ? &*it : nullptr;
}

AssociationResult AssociateDetections(const Session& session, const AssociationOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("association options: " + error);
  return Associator(session, options).Run();
}

Annotations AnnotationsWithAssociatedIds(const Session& session, const AssociationResult& result) {
  Annotations out = session.annotations.value_or(Annotations{});
  for (KeypointAnnotation& an : out.annotations) {
    const DetectionAssignment* d = result.Find(an.id);
    an.instance_id = d && d->track_id ? std::optional<int64_t>(*d->track_id) : std::nullopt;
  }
  return out;
}

Session SessionWithAssociatedIds(const Session& session, const AssociationResult& result) {
  Session out = session;
  if (out.annotations) out.annotations = AnnotationsWithAssociatedIds(session, result);
  return out;
}

std::map<int64_t, int64_t> TruthInstancesFromAnnotations(const Annotations& annotations) {
  std::map<int64_t, int64_t> truth;
  for (const KeypointAnnotation& an : annotations.annotations) {
    if (an.instance_id) truth[an.id] = *an.instance_id;
  }
  return truth;
}

Session StripInstanceIds(const Session& session) {
  Session out = session;
  if (out.annotations) {
    for (KeypointAnnotation& an : out.annotations->annotations) an.instance_id.reset();
  }
  return out;
}

AssociationMetrics EvaluateAssociation(const AssociationResult& result,
                                       const std::map<int64_t, int64_t>& truth_instance_by_annotation,
                                       std::optional<ObjectCategory> category) {
  AssociationMetrics m;
  // (category, true instance) -> detections; track -> (category, true instance) per member.
  using Instance = std::pair<std::optional<ObjectCategory>, int64_t>;
  std::map<Instance, std::vector<const DetectionAssignment*>> by_instance;
  std::map<int64_t, std::vector<Instance>> by_track;
  for (const DetectionAssignment& d : result.detections) {
    if (category && d.category != category) continue;
    const auto it = truth_instance_by_annotation.find(d.annotation_id);
    if (it == truth_instance_by_annotation.end()) {
      ++m.num_without_truth;
      continue;
    }
    ++m.num_detections;
    by_instance[{d.category, it->second}].push_back(&d);
    if (d.track_id) {
      ++m.num_assigned;
      by_track[*d.track_id].push_back({d.category, it->second});
    }
  }
  for (const auto& [instance, dets] : by_instance) {
    const int64_t n = static_cast<int64_t>(dets.size());
    m.num_true_pairs += n * (n - 1) / 2;
    std::set<int64_t> views, tracks;
    for (const DetectionAssignment* d : dets) {
      views.insert(d->view_id);
      if (d->track_id) tracks.insert(*d->track_id);
    }
    if (views.size() >= 2) {
      ++m.num_multi_view_instances;
      m.num_multi_view_detections += n;
      for (const DetectionAssignment* d : dets) m.num_multi_view_assigned += d->track_id ? 1 : 0;
      if (tracks.size() > 1) ++m.num_split_instances;
    }
  }
  for (const auto& [track, members] : by_track) {
    ++m.num_tracks;
    const int64_t n = static_cast<int64_t>(members.size());
    m.num_predicted_pairs += n * (n - 1) / 2;
    std::map<Instance, int64_t> count;
    for (const auto& key : members) ++count[key];
    for (const auto& [key, c] : count) m.num_correct_pairs += c * (c - 1) / 2;
    if (count.size() == 1) ++m.num_pure_tracks;
  }
  if (m.num_predicted_pairs > 0) m.precision = static_cast<double>(m.num_correct_pairs) / m.num_predicted_pairs;
  if (m.num_true_pairs > 0) m.recall = static_cast<double>(m.num_correct_pairs) / m.num_true_pairs;
  if (m.num_detections > 0) m.assigned_fraction = static_cast<double>(m.num_assigned) / m.num_detections;
  if (m.num_multi_view_detections > 0) {
    m.multi_view_assigned_fraction = static_cast<double>(m.num_multi_view_assigned) / m.num_multi_view_detections;
  }
  return m;
}

std::string AssociationMetrics::ToText() const {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "pairwise precision %.4f (%lld/%lld), recall %.4f (%lld/%lld); assigned %.4f of %lld detections, "
                "%.4f of %lld in multi-view instances; %d tracks (%d pure), %d multi-view instances (%d split)",
                precision, static_cast<long long>(num_correct_pairs), static_cast<long long>(num_predicted_pairs),
                recall, static_cast<long long>(num_correct_pairs), static_cast<long long>(num_true_pairs),
                assigned_fraction, static_cast<long long>(num_detections), multi_view_assigned_fraction,
                static_cast<long long>(num_multi_view_detections), num_tracks, num_pure_tracks,
                num_multi_view_instances, num_split_instances);
  return buf;
}

}  // namespace seereach
