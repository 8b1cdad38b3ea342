#include "reconstruction/triangulate.h"

#include "reconstruction/association.h"
#include "reconstruction/depth_merge.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <map>
#include <memory>
#include <mutex>
#include <numeric>
#include <set>
#include <thread>

#include "core/camera_model.h"
#include "core/log.h"
#include "core/parallel.h"
#include "core/progress.h"
#include "core/rng.h"

namespace seereach {

bool TriangulateOptions::IsValid(std::string* error) const {
  if (!(sigma_px > 0 && std::isfinite(sigma_px))) {
    *error = "sigma_px must be positive";
    return false;
  }
  if (!(occluded_sigma_scale >= 0 && std::isfinite(occluded_sigma_scale))) {
    *error = "occluded_sigma_scale must be non-negative (0 ignores occluded keypoints)";
    return false;
  }
  if (num_threads < 1) {
    *error = "num_threads must be positive";
    return false;
  }
  if (!(high_residual_sigma > 0)) {
    *error = "high_residual_sigma must be positive";
    return false;
  }
  for (const auto* sigma : {&bunch_sigma_px, &leaf_sigma_px, &occluded_sigma_px}) {
    if (*sigma && !(**sigma > 0 && std::isfinite(**sigma))) {
      *error = "per-category sigma_px must be positive";
      return false;
    }
  }
  std::string sub;
  if (!triangulation.IsValid(&sub)) *error = "triangulation: " + sub;
  else if (!bundle_adjustment.IsValid(&sub)) *error = "bundle adjustment: " + sub;
  else if (!covariance.IsValid(&sub)) *error = "covariance: " + sub;
  else if (!association.IsValid(&sub)) *error = "association: " + sub;
  else return true;
  return false;
}

std::string TriangulateSummary::ToText() const {
  std::string noise = "pixel noise (" + pixel_noise.method + "):";
  for (const PixelNoiseCategory& c : pixel_noise.categories) {
    char part[160];
    std::snprintf(part, sizeof part, " %s %.3f px%s%s", c.category.c_str(), c.sigma_px,
                  c.estimate_px ? (" (estimate " + std::to_string(*c.estimate_px).substr(0, 5) + ")").c_str() : "",
                  c.reliable ? "" : " [few redundant observations]");
    noise += part;
  }
  std::string per_pass = "BA per noise pass:";
  for (size_t i = 0; i < noise_passes.size(); ++i) {
    const BundleAdjustmentSummary& p = noise_passes[i];
    char part[160];
    std::snprintf(part, sizeof part, "%s %d iterations %.3f s (%.1f ms/iteration)", i == 0 ? "" : ";", p.num_iterations,
                  p.time_s, p.num_iterations > 0 ? 1e3 * p.time_s / p.num_iterations : 0.0);
    per_pass += part;
  }
  char buf[1024];
  std::snprintf(
      buf, sizeof buf,
      "%d tracks: %d triangulated, %d rejected; %d of %d observations dropped as outliers\n"
      "%d bunches, %d leaves, %d objects rejected\n"
      "%s\ncovariance: %s, %.3f s\ntime: triangulation %.3f s, adjustment + covariance %.3f s, objects %.3f s, "
      "total %.3f s\n",
      num_tracks, num_triangulated, num_rejected_tracks, num_outlier_observations, num_observations, num_bunches,
      num_leaves, num_rejected_objects, bundle_adjustment.ToText().c_str(), covariance_method.c_str(),
      covariance_time_s, triangulation_time_s, adjustment_time_s, objects_time_s, total_time_s);
  return buf + noise + "\n" + (noise_passes.empty() ? "" : per_pass + "\n");
}

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) { return std::chrono::duration<double>(Clock::now() - since).count(); }

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(int n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int Find(int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void Union(int a, int b) {
    a = Find(a);
    b = Find(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  }
};

// One connected component of the adjustment, and what came out of it.
struct Component {
  std::vector<int> points;                // global point indices, ascending
  std::vector<int> views;                 // global view indices, ascending
  std::vector<std::vector<int>> groups;   // local point indices, per object group
  std::vector<int> group_ids;             // which global group each is (object groups come first)
  std::vector<int> pair_ids;              // then the leaf-bunch pair groups: which global pair each is
  std::vector<std::vector<int>> inliers;  // per local point: observation indices of its track
  // Kept from the adjustment to the covariance (the pair groups depend on
  // the object geometry, which needs every component's refined values).
  std::unique_ptr<BundleAdjuster> adjuster;
  // Outputs.
  BundleAdjustmentSummary summary;
  std::vector<Eigen::Vector3d> refined_points;
  std::vector<std::optional<Eigen::Matrix3d>> point_covariances;
  std::vector<std::optional<Eigen::MatrixXd>> group_covariances;
  std::vector<Pose> refined_poses;
  std::vector<bool> pose_free;
  std::vector<std::optional<Matrix6d>> pose_covariances;
  std::vector<double> residuals_px;                   // per observation, in BAProblem order
  std::vector<std::pair<int, int>> observation_keys;  // (global point, observation index in its track)
  std::string covariance_method;
  double covariance_time_s = 0;
  bool rank_deficient = false;
  bool covariance_failed = false;
};

// Residuals by noise category, for the a-posteriori estimate: each
// residual e of a track with n >= 3 inlier views enters as e² / (1 − 3/(2n)).
// A point fitted to n 2-D observations takes 3 of their 2n degrees of
// freedom, so on average e² ~ σ² (1 − 3/(2n)) χ²(2); dividing by the share
// left makes every entry σ² χ²(2), whose median is σ² · 2 ln 2. Poses
// refined under their priors take a little more, which the estimate
// ignores (docs/reconstruction.md).
enum NoiseCategory { kNoiseBunch = 0, kNoiseLeaf = 1, kNoiseOccluded = 2 };
constexpr const char* kNoiseCategoryNames[3] = {"bunch", "leaf", "occluded"};
struct NoiseResiduals {
  std::array<std::vector<double>, 3> scaled_sq;
  std::array<bool, 3> present = {false, false, false};  // any observation of the category was used
};

std::optional<double> RobustSigma(std::vector<double> scaled_sq) {
  if (scaled_sq.empty()) return std::nullopt;
  std::sort(scaled_sq.begin(), scaled_sq.end());
  const size_t n = scaled_sq.size();
  const double median = n % 2 ? scaled_sq[n / 2] : 0.5 * (scaled_sq[n / 2 - 1] + scaled_sq[n / 2]);
  return std::sqrt(median / (2 * std::log(2.0)));
}

double ObservationSigma(const TriangulateOptions& o, ObjectCategory category, bool occluded, double built) {
  if (occluded) return o.occluded_sigma_px.value_or(built);
  if (category == ObjectCategory::kBunch) return o.bunch_sigma_px.value_or(built);
  return o.leaf_sigma_px.value_or(built);
}

const std::vector<std::string>& GroupKeypoints(ObjectCategory category) {
  static const std::vector<std::string> kBunch = {"cut_point", "peduncle_top", "centre"};
  static const std::vector<std::string> kLeaf = {"centre", "tip", "base", "left", "right"};
  return category == ObjectCategory::kBunch ? kBunch : kLeaf;
}

}  // namespace

namespace {

// The steps of one adjustment (ReconstructOnce), in order, each with what
// it hands on.

// 1. The session's tracks from instance identity, each observation with the
// noise the options give its category, and where each view's camera is.
struct SessionTracks {
  std::vector<Track> tracks;
  std::map<int64_t, int> view_index;       // view id -> index in session.views
  std::vector<const Camera*> view_camera;  // per view index
};

SessionTracks BuildSessionTracks(const Session& session, const TriangulateOptions& options, TriangulateSummary& summary,
                                 NoiseResiduals* noise) {
  if (!session.annotations) {
    throw InputError(Issue{kAnnotationsFileName, "", "", "the session has no annotations; nothing to triangulate"});
  }
  std::vector<Issue> warnings;
  std::vector<Track> tracks = BuildTracksFromIdentity(session, options.sigma_px, options.occluded_sigma_scale,
                                                      &warnings, &summary.num_without_identity);
  for (Track& track : tracks) {
    for (TrackObservation& o : track.observations) {
      o.sigma_px = ObservationSigma(options, track.key.category, o.occluded, o.sigma_px);
      noise->present[o.occluded                                     ? kNoiseOccluded
                     : track.key.category == ObjectCategory::kBunch ? kNoiseBunch
                                                                    : kNoiseLeaf] = true;
    }
  }
  for (const Issue& w : warnings) SEEREACH_LOG_WARN("{}", w.ToString());
  if (tracks.empty() && summary.num_without_identity > 0) {
    throw InputError(Issue{kAnnotationsFileName, "", "/annotations",
                           "no annotation carries an instance_id; triangulation from identity needs it"});
  }
  std::map<int64_t, int> view_index;
  for (size_t v = 0; v < session.views.size(); ++v) view_index[session.views[v].id] = static_cast<int>(v);
  std::vector<const Camera*> view_camera(session.views.size());
  for (size_t v = 0; v < session.views.size(); ++v) view_camera[v] = session.FindCamera(session.views[v].camera_id);
  return SessionTracks{std::move(tracks), std::move(view_index), std::move(view_camera)};
}

// 2. Robust triangulation, per track; the accepted tracks become points, the
// others track rejects.
struct TriangulatedTracks {
  std::vector<TriangulationResult> results;   // per track
  std::vector<std::vector<int>> track_views;  // per track: global view index per observation (-1 unknown)
  std::vector<int> point_of_track;            // per track: its point, -1 when rejected
  std::vector<int> track_of_point;            // per point: its track
};

TriangulatedTracks TriangulateTracks(const Session& session, const TriangulateOptions& options, const SessionTracks& st,
                                     Clock::time_point start, TriangulateSummary& summary, Reconstruction& recon) {
  const std::vector<Track>& tracks = st.tracks;
  const std::map<int64_t, int>& view_index = st.view_index;
  const std::vector<const Camera*>& view_camera = st.view_camera;
  const int num_tracks = static_cast<int>(tracks.size());
  summary.num_tracks = num_tracks;
  std::vector<TriangulationResult> results(num_tracks);
  std::vector<std::vector<int>> track_views(num_tracks);  // global view index per observation (-1 unknown)
  {
    std::unique_ptr<Progress> progress;
    if (options.show_progress) progress = std::make_unique<Progress>("triangulate", num_tracks);
    ParallelFor(num_tracks, options.num_threads, [&](int t) {
      std::vector<TriangulationObservation> obs;
      for (const TrackObservation& o : tracks[t].observations) {
        const auto it = view_index.find(o.view_id);
        const int v = it == view_index.end() ? -1 : it->second;
        if (v < 0 || view_camera[v] == nullptr) continue;
        track_views[t].push_back(v);
        obs.push_back(TriangulationObservation{view_camera[v], session.views[v].world_from_cam, o.pixel,
                                               session.views[v].pose_covariance, o.sigma_px});
      }
      results[t] = TriangulateRobust(obs, options.triangulation, MixSeed(options.seed, static_cast<uint64_t>(t)));
      if (progress) progress->Advance();
    });
    if (progress) progress->Finish();
  }
  summary.triangulation_time_s = Seconds(start);

  // Accepted tracks become BA points.
  std::vector<int> point_of_track(num_tracks, -1);
  std::vector<int> track_of_point;
  for (int t = 0; t < num_tracks; ++t) {
    summary.num_observations += static_cast<int>(tracks[t].observations.size());
    const TriangulationResult& r = results[t];
    if (!r.ok()) {
      TrackReject reject{tracks[t].key, TriangulationStatusName(r.status), r.message, {}};
      for (const TrackObservation& o : tracks[t].observations) reject.view_ids.push_back(o.view_id);
      recon.track_rejects.push_back(std::move(reject));
      continue;
    }
    point_of_track[t] = static_cast<int>(track_of_point.size());
    track_of_point.push_back(t);
  }
  summary.num_rejected_tracks = static_cast<int>(recon.track_rejects.size());
  summary.num_triangulated = static_cast<int>(track_of_point.size());
  return TriangulatedTracks{std::move(results), std::move(track_views), std::move(point_of_track),
                            std::move(track_of_point)};
}

// 3. Components: points joined through the poses that will be free; the
// object groups (the keypoints of one bunch or leaf), split over them.
struct AdjustmentLayout {
  std::vector<bool> view_free;  // per view: its pose is refined
  std::vector<Component> components;
  std::vector<int> component_of_point;  // per point
  std::vector<int> local_of_point;      // per point: its index in its component
  std::map<std::pair<ObjectCategory, int64_t>, std::vector<int>> object_points;  // keypoint order of GroupKeypoints
  std::vector<std::vector<int>> groups;                                          // global points, per object group
  std::map<std::pair<ObjectCategory, int64_t>, int> group_of_object;
};

AdjustmentLayout LayOutAdjustment(const Session& session, const TriangulateOptions& options, const SessionTracks& st,
                                  const TriangulatedTracks& tt) {
  const std::vector<Track>& tracks = st.tracks;
  const std::vector<TriangulationResult>& results = tt.results;
  const std::vector<std::vector<int>>& track_views = tt.track_views;
  const std::vector<int>& point_of_track = tt.point_of_track;
  const std::vector<int>& track_of_point = tt.track_of_point;
  const int num_tracks = static_cast<int>(tracks.size());
  const int num_points = static_cast<int>(track_of_point.size());
  const int num_views = static_cast<int>(session.views.size());
  std::vector<bool> view_free(num_views, false);
  for (int v = 0; v < num_views; ++v) {
    const auto& cov = session.views[v].pose_covariance;
    view_free[v] = options.bundle_adjustment.refine_poses && cov && PoseWhitening(*cov).has_value();
  }
  UnionFind uf(num_points + num_views);
  for (int p = 0; p < num_points; ++p) {
    const int t = track_of_point[p];
    for (int k : results[t].inliers) {
      const int v = track_views[t][k];
      if (view_free[v]) uf.Union(p, num_points + v);
    }
  }
  std::map<int, int> component_of_root;
  std::vector<Component> components;
  std::vector<int> component_of_point(num_points), local_of_point(num_points);
  for (int p = 0; p < num_points; ++p) {
    const int root = uf.Find(p);
    auto [it, inserted] = component_of_root.emplace(root, static_cast<int>(components.size()));
    if (inserted) components.emplace_back();
    component_of_point[p] = it->second;
    local_of_point[p] = static_cast<int>(components[it->second].points.size());
    components[it->second].points.push_back(p);
  }
  // Object groups (global points), split over components.
  std::map<std::pair<ObjectCategory, int64_t>, std::vector<int>> object_points;  // keypoint order of GroupKeypoints
  for (int t = 0; t < num_tracks; ++t) {
    const TrackKey& key = tracks[t].key;
    auto& slots = object_points[{key.category, key.instance_id}];
    const auto& names = GroupKeypoints(key.category);
    slots.resize(names.size(), -1);
    const auto pos = std::find(names.begin(), names.end(), key.keypoint);
    if (pos != names.end()) slots[pos - names.begin()] = point_of_track[t];
  }
  std::vector<std::vector<int>> groups;
  std::map<std::pair<ObjectCategory, int64_t>, int> group_of_object;
  for (const auto& [object, slots] : object_points) {
    std::vector<int> g;
    for (int p : slots)
      if (p >= 0) g.push_back(p);
    if (g.size() < 2) continue;
    group_of_object[object] = static_cast<int>(groups.size());
    groups.push_back(g);
  }
  for (size_t g = 0; g < groups.size(); ++g) {
    std::map<int, std::vector<int>> by_component;
    for (int p : groups[g]) by_component[component_of_point[p]].push_back(local_of_point[p]);
    for (auto& [c, local] : by_component) {
      if (local.size() < 2) continue;
      components[c].groups.push_back(local);
      components[c].group_ids.push_back(static_cast<int>(g));
    }
  }
  return AdjustmentLayout{std::move(view_free),      std::move(components),    std::move(component_of_point),
                          std::move(local_of_point), std::move(object_points), std::move(groups),
                          std::move(group_of_object)};
}

// The point of an object's keypoint (-1 when it has none).
int PointOf(const std::map<std::pair<ObjectCategory, int64_t>, std::vector<int>>& object_points,
            ObjectCategory category, int64_t instance, const std::string& keypoint) {
  const auto& names = GroupKeypoints(category);
  const auto& slots = object_points.at({category, instance});
  return slots[std::find(names.begin(), names.end(), keypoint) - names.begin()];
}

// 4. Adjustment, per component, with track completion between two passes;
// the tracks' inliers become the adjusted ones.
void AdjustComponents(const Session& session, const TriangulateOptions& options, const SessionTracks& st,
                      TriangulatedTracks* tt, AdjustmentLayout* layout, TriangulateSummary& summary) {
  const std::vector<Track>& tracks = st.tracks;
  const std::vector<const Camera*>& view_camera = st.view_camera;
  std::vector<TriangulationResult>& results = tt->results;
  const std::vector<std::vector<int>>& track_views = tt->track_views;
  const std::vector<int>& track_of_point = tt->track_of_point;
  const std::vector<bool>& view_free = layout->view_free;
  std::vector<Component>& components = layout->components;
  const int num_points = static_cast<int>(track_of_point.size());
  const auto adjust_start = Clock::now();
  {
    std::unique_ptr<Progress> progress;
    if (options.show_progress) progress = std::make_unique<Progress>("adjust", components.size());
    ParallelFor(static_cast<int>(components.size()), options.num_threads, [&](int c) {
      Component& comp = components[c];
      for (int p : comp.points) comp.inliers.push_back(results[track_of_point[p]].inliers);
      std::vector<Eigen::Vector3d> start_points;
      for (int p : comp.points) start_points.push_back(results[track_of_point[p]].point_world);
      std::set<int> free_views;  // the free poses of this component: it must not grow new ones
      for (int p : comp.points) {
        const int t = track_of_point[p];
        for (int k : results[t].inliers)
          if (view_free[track_views[t][k]]) free_views.insert(track_views[t][k]);
      }
      std::unique_ptr<BundleAdjuster> adjuster;
      // Pass 0 adjusts the triangulated inliers; then detections that the
      // noisy prior poses pushed over the completion threshold but that
      // agree with the refined poses are re-admitted (COLMAP's track
      // completion after adjustment) and pass 1 adjusts again.
      for (int pass = 0; pass < 2; ++pass) {
        std::map<int, int> local_view;
        for (size_t lp = 0; lp < comp.points.size(); ++lp) {
          const int t = track_of_point[comp.points[lp]];
          for (int k : comp.inliers[lp]) local_view.emplace(track_views[t][k], 0);
        }
        BAProblem problem;
        comp.views.clear();
        for (auto& [v, local] : local_view) {
          local = static_cast<int>(problem.views.size());
          comp.views.push_back(v);
          const View& view = session.views[v];
          problem.views.push_back(BAView{view_camera[v], view.world_from_cam, view.pose_covariance});
        }
        for (size_t lp = 0; lp < comp.points.size(); ++lp) {
          const int t = track_of_point[comp.points[lp]];
          problem.points.push_back(start_points[lp]);
          for (int k : comp.inliers[lp]) {
            const TrackObservation& o = tracks[t].observations[k];
            problem.observations.push_back(
                BAObservation{static_cast<int>(lp), local_view.at(track_views[t][k]), o.pixel, o.sigma_px});
          }
        }
        adjuster = std::make_unique<BundleAdjuster>(std::move(problem), options.bundle_adjustment);
        const BundleAdjustmentSummary pass_summary = adjuster->Solve();
        if (pass == 0) {
          comp.summary = pass_summary;
        } else {
          comp.summary.final_cost = pass_summary.final_cost;
          comp.summary.num_iterations += pass_summary.num_iterations;
          comp.summary.termination = pass_summary.termination;
          comp.summary.message = pass_summary.message;
          comp.summary.usable = pass_summary.usable;
          comp.summary.time_s += pass_summary.time_s;
          comp.summary.num_observations = pass_summary.num_observations;
          comp.summary.num_fixed_poses = pass_summary.num_fixed_poses;
          break;
        }
        bool added = false;
        for (size_t lp = 0; lp < comp.points.size(); ++lp) {
          const int t = track_of_point[comp.points[lp]];
          const Eigen::Vector3d x = adjuster->Point(static_cast<int>(lp));
          start_points[lp] = x;
          std::vector<int> next;
          size_t i = 0;
          for (int k = 0; k < static_cast<int>(track_views[t].size()); ++k) {
            if (i < comp.inliers[lp].size() && comp.inliers[lp][i] == k) {
              next.push_back(k);
              ++i;
              continue;
            }
            const int v = track_views[t][k];
            if (view_free[v] && !free_views.count(v)) continue;
            const auto lv = local_view.find(v);
            const Pose pose =
                lv == local_view.end() ? session.views[v].world_from_cam : adjuster->RefinedPose(lv->second);
            const auto px = ProjectWorldPoint(*view_camera[v], pose, x);
            if (px &&
                (*px - tracks[t].observations[k].pixel).norm() <= options.triangulation.complete_max_reproj_error_px) {
              next.push_back(k);
              added = true;
            }
          }
          comp.inliers[lp] = next;
        }
        if (!added) break;
      }
      comp.residuals_px = adjuster->ReprojectionErrorsPx();
      for (size_t lp = 0; lp < comp.points.size(); ++lp)
        comp.refined_points.push_back(adjuster->Point(static_cast<int>(lp)));
      for (size_t lv = 0; lv < comp.views.size(); ++lv) {
        comp.refined_poses.push_back(adjuster->RefinedPose(static_cast<int>(lv)));
        comp.pose_free.push_back(adjuster->PoseIsFree(static_cast<int>(lv)));
      }
      comp.adjuster = std::move(adjuster);
      if (progress) progress->Advance();
    });
    if (progress) progress->Finish();
  }
  summary.adjustment_time_s = Seconds(adjust_start);

  for (const Component& comp : components) {
    for (size_t lp = 0; lp < comp.points.size(); ++lp)
      results[track_of_point[comp.points[lp]]].inliers = comp.inliers[lp];
  }
  for (int p = 0; p < num_points; ++p) {
    const int t = track_of_point[p];
    summary.num_outlier_observations += static_cast<int>(track_views[t].size() - results[t].inliers.size());
  }
}

// 5. Refined values (their covariances come in step 8).
struct RefinedValues {
  std::vector<PoseRecord> poses;             // per view
  std::vector<Eigen::Vector3d> point_world;  // per point
};

RefinedValues CollectRefinedValues(const Session& session, const AdjustmentLayout& layout, int num_points) {
  const std::vector<Component>& components = layout.components;
  const int num_views = static_cast<int>(session.views.size());
  std::vector<PoseRecord> poses(num_views);
  for (int v = 0; v < num_views; ++v) {
    poses[v] =
        PoseRecord{session.views[v].id, session.views[v].world_from_cam, false, session.views[v].pose_covariance};
  }
  for (const Component& comp : components) {
    for (size_t lv = 0; lv < comp.views.size(); ++lv) {
      if (!comp.pose_free[lv]) continue;
      poses[comp.views[lv]].world_from_cam = comp.refined_poses[lv];
      poses[comp.views[lv]].refined = true;
    }
  }
  std::vector<Eigen::Vector3d> point_world(num_points);
  for (const Component& comp : components) {
    for (size_t lp = 0; lp < comp.points.size(); ++lp) point_world[comp.points[lp]] = comp.refined_points[lp];
  }
  return RefinedValues{std::move(poses), std::move(point_world)};
}

// 6. Objects, values first: which leaf may occlude which bunch decides the
// cross-covariances the covariance pass computes.
struct LeafInputs {
  std::array<Eigen::Vector3d, 5> points;
  Eigen::Vector3d viewer;
  std::pair<ObjectCategory, int64_t> object;
};

struct ObjectValues {
  std::vector<std::vector<BunchRimObservation>> bunch_rims;  // per recon.bunches entry
  std::vector<LeafInputs> leaf_inputs;                       // per recon.leaves entry
};

ObjectValues EstimateObjects(const Session& session, const TriangulateOptions& options, const SessionTracks& st,
                             const TriangulatedTracks& tt, const AdjustmentLayout& layout, const RefinedValues& refined,
                             TriangulateSummary& summary, Reconstruction& recon) {
  const std::vector<Track>& tracks = st.tracks;
  const std::map<int64_t, int>& view_index = st.view_index;
  const std::vector<const Camera*>& view_camera = st.view_camera;
  const std::vector<TriangulationResult>& results = tt.results;
  const std::vector<std::vector<int>>& track_views = tt.track_views;
  const std::vector<int>& track_of_point = tt.track_of_point;
  const auto& object_points = layout.object_points;
  const std::vector<PoseRecord>& poses = refined.poses;
  const std::vector<Eigen::Vector3d>& point_world = refined.point_world;
  const auto objects_start = Clock::now();
  auto missing_reason = [&](const TrackKey& key) {
    for (const TrackReject& r : recon.track_rejects) {
      if (r.key == key) return key.keypoint + " rejected (" + r.reason + "): " + r.message;
    }
    return key.keypoint + " has no detections";
  };
  // Views that saw each bunch (inliers of its cut point and centre tracks).
  std::map<int64_t, std::set<int>> bunch_views;
  std::vector<std::vector<BunchRimObservation>> bunch_rims;  // per recon.bunches entry
  const Annotations& annotations = *session.annotations;
  for (const auto& [object, slots] : object_points) {
    const auto& [category, instance] = object;
    if (category != ObjectCategory::kBunch) continue;
    const int cut = PointOf(object_points, category, instance, "cut_point");
    const int centre = PointOf(object_points, category, instance, "centre");
    if (cut < 0 || centre < 0) {
      const std::string which = cut < 0 ? "cut_point" : "centre";
      recon.object_rejects.push_back(
          ObjectReject{category, instance, "missing_" + which, missing_reason(TrackKey{category, instance, which})});
      continue;
    }
    BunchGeometry bunch;
    bunch.instance_id = instance;
    bunch.cut_point = point_world[cut];
    bunch.centre = point_world[centre];
    std::set<int>& seen = bunch_views[instance];
    for (int p : {cut, centre}) {
      const int t = track_of_point[p];
      for (int k : results[t].inliers) seen.insert(track_views[t][k]);
    }
    // Rim keypoints of this bunch in the views where the centre is an inlier.
    std::set<int64_t> centre_inlier_views;
    {
      const int t = track_of_point[centre];
      for (int k : results[t].inliers) centre_inlier_views.insert(tracks[t].observations[k].view_id);
    }
    std::vector<BunchRimObservation> rims;
    for (const KeypointAnnotation& an : annotations.annotations) {
      if (!an.instance_id || *an.instance_id != instance || !centre_inlier_views.count(an.view_id)) continue;
      const KeypointCategory* cat = annotations.FindCategory(an.category_id);
      if (cat == nullptr || cat->name != "bunch") continue;
      BunchRimObservation rim;
      int found = 0;
      const char* names[4] = {"rim_top", "rim_bottom", "rim_left", "rim_right"};
      for (int i = 0; i < 4; ++i) {
        rim.rim_valid[i] = false;
        const auto pos = std::find(cat->keypoint_names.begin(), cat->keypoint_names.end(), names[i]);
        const size_t k = pos - cat->keypoint_names.begin();
        if (pos == cat->keypoint_names.end() || k >= an.keypoints.size()) continue;
        const int visibility = an.keypoints[k].visibility;
        if (visibility == 0 || (visibility == 1 && options.occluded_sigma_scale <= 0)) continue;
        rim.rim_px[i] = Eigen::Vector2d(an.keypoints[k].x, an.keypoints[k].y);
        rim.rim_valid[i] = true;
        ++found;
      }
      if (found == 0) continue;
      const int v = view_index.at(an.view_id);
      rim.camera = view_camera[v];
      rim.world_from_cam = poses[v].world_from_cam;
      rim.sigma_px = recon.sigma_px;
      rims.push_back(rim);
    }
    // The radius does not depend on the centre's covariance, its variance
    // does (set below).
    const RadiusEstimate radius = EstimateBunchRadius(bunch.centre, Eigen::Matrix3d::Zero(), rims);
    if (!radius.ok) {
      recon.object_rejects.push_back(
          ObjectReject{category, instance, "no_radius", "no rim keypoint in any view where the centre is an inlier"});
      continue;
    }
    bunch.radius_m = radius.radius_m;
    bunch.radius_num_views = radius.num_views;
    if (radius.num_partial_views > 0) bunch.flags.push_back("radius_from_partial_rim");
    recon.bunches.push_back(bunch);
    bunch_rims.push_back(std::move(rims));
  }
  std::vector<LeafInputs> leaf_inputs;  // per recon.leaves entry
  for (const auto& [object, slots] : object_points) {
    const auto& [category, instance] = object;
    if (category != ObjectCategory::kLeaf) continue;
    LeafInputs in;
    in.object = object;
    std::string missing;
    const auto& names = GroupKeypoints(category);
    for (size_t i = 0; i < names.size(); ++i) {
      if (slots[i] < 0) {
        missing = missing_reason(TrackKey{category, instance, names[i]});
        break;
      }
      in.points[i] = point_world[slots[i]];
    }
    if (!missing.empty()) {
      recon.object_rejects.push_back(ObjectReject{category, instance, "missing_keypoint", missing});
      continue;
    }
    in.viewer = Eigen::Vector3d::Zero();
    const int centre_track = track_of_point[slots[0]];
    for (int k : results[centre_track].inliers)
      in.viewer += poses[track_views[centre_track][k]].world_from_cam.translation;
    in.viewer /= static_cast<double>(results[centre_track].inliers.size());
    LeafDisk leaf = FitLeafDisk(in.points, std::nullopt, in.viewer);
    leaf.instance_id = instance;
    for (const BunchGeometry& bunch : recon.bunches) {
      LeafOcclusion occlusion{bunch.instance_id, {}, std::nullopt, std::nullopt};
      for (int v : bunch_views[bunch.instance_id]) {
        if (LeafOccludesFrom(poses[v].world_from_cam.translation, bunch.centre, bunch.radius_m, leaf.centre,
                             leaf.radius_m)) {
          occlusion.view_ids.push_back(session.views[v].id);
        }
      }
      if (!occlusion.view_ids.empty()) leaf.may_occlude.push_back(occlusion);
    }
    recon.leaves.push_back(std::move(leaf));
    leaf_inputs.push_back(in);
  }
  summary.objects_time_s = Seconds(objects_start);
  return ObjectValues{std::move(bunch_rims), std::move(leaf_inputs)};
}

// 7. Leaf-bunch pairs for the cross-covariances: the leaf centre, then the
// bunch's cut point and centre where they are in the leaf centre's
// component (elsewhere they share no free pose: independent, zero). Their
// groups follow the object groups of each component.
struct PairGroup {
  size_t leaf = 0, occlusion = 0;
  int cut_slot = -1, centre_slot = -1;  // position in the group, -1 when independent
};

std::vector<PairGroup> AddLeafBunchPairGroups(const Reconstruction& recon, AdjustmentLayout* layout) {
  const auto& object_points = layout->object_points;
  const std::vector<int>& component_of_point = layout->component_of_point;
  const std::vector<int>& local_of_point = layout->local_of_point;
  std::vector<Component>& components = layout->components;
  std::vector<PairGroup> pairs;
  for (size_t li = 0; li < recon.leaves.size(); ++li) {
    const LeafDisk& leaf = recon.leaves[li];
    const int leaf_centre = PointOf(object_points, ObjectCategory::kLeaf, leaf.instance_id, "centre");
    const int c = component_of_point[leaf_centre];
    for (size_t oi = 0; oi < leaf.may_occlude.size(); ++oi) {
      const int64_t b = leaf.may_occlude[oi].bunch_instance_id;
      PairGroup pair{li, oi, -1, -1};
      std::vector<int> local = {local_of_point[leaf_centre]};
      for (const auto& [keypoint, slot] : {std::pair<const char*, int*>{"cut_point", &pair.cut_slot},
                                           std::pair<const char*, int*>{"centre", &pair.centre_slot}}) {
        const int p = PointOf(object_points, ObjectCategory::kBunch, b, keypoint);
        if (component_of_point[p] != c) continue;
        *slot = static_cast<int>(local.size());
        local.push_back(local_of_point[p]);
      }
      if (local.size() < 2) continue;
      components[c].groups.push_back(local);
      components[c].pair_ids.push_back(static_cast<int>(pairs.size()));
      pairs.push_back(pair);
    }
  }
  return pairs;
}

// 8. Covariance, per component.
void ComputeComponentCovariances(const TriangulateOptions& options, AdjustmentLayout* layout,
                                 TriangulateSummary& summary) {
  std::vector<Component>& components = layout->components;
  const auto covariance_start = Clock::now();
  {
    std::unique_ptr<Progress> progress;
    if (options.show_progress) progress = std::make_unique<Progress>("covariance", components.size());
    ParallelFor(static_cast<int>(components.size()), options.num_threads, [&](int c) {
      Component& comp = components[c];
      const auto component_start = Clock::now();
      CovarianceOptions covariance = options.covariance;
      if (components.size() == 1 && covariance.algorithm == CovarianceAlgorithm::kSchur) {
        covariance.num_threads = options.num_threads;
      }
      const CovarianceResult cov = ComputeCovariances(comp.adjuster.get(), comp.groups, covariance);
      comp.covariance_time_s = Seconds(component_start);
      comp.covariance_method = cov.method;
      comp.rank_deficient = cov.rank_deficient;
      comp.covariance_failed = !cov.success;
      comp.point_covariances = cov.points;
      comp.group_covariances = cov.groups;
      comp.pose_covariances = cov.poses;
      comp.adjuster.reset();
      if (progress) progress->Advance();
    });
    if (progress) progress->Finish();
  }
  summary.adjustment_time_s += Seconds(covariance_start);
}

// 9. Collect: summary, poses, tracks (and the residuals for the noise
// estimate). Returns the points' covariances.
std::vector<std::optional<Eigen::Matrix3d>> CollectTracks(const TriangulateOptions& options, const SessionTracks& st,
                                                          const TriangulatedTracks& tt, const AdjustmentLayout& layout,
                                                          RefinedValues* refined, NoiseResiduals* noise,
                                                          TriangulateSummary& summary, Reconstruction& recon) {
  const std::vector<Track>& tracks = st.tracks;
  const std::vector<TriangulationResult>& results = tt.results;
  const std::vector<std::vector<int>>& track_views = tt.track_views;
  const std::vector<int>& track_of_point = tt.track_of_point;
  const std::vector<Component>& components = layout.components;
  std::vector<PoseRecord>& poses = refined->poses;
  const std::vector<Eigen::Vector3d>& point_world = refined->point_world;
  const int num_points = static_cast<int>(track_of_point.size());
  std::set<std::string> methods;
  for (const Component& comp : components) {
    summary.bundle_adjustment.Accumulate(comp.summary);
    methods.insert(comp.covariance_method);
    summary.covariance_time_s += comp.covariance_time_s;
    recon.covariance_rank_deficient = recon.covariance_rank_deficient || comp.rank_deficient;
  }
  for (const std::string& m : methods) {
    recon.covariance_method += (recon.covariance_method.empty() ? "" : "+") + m;
  }
  if (components.empty()) recon.covariance_method = "none";
  recon.bundle_adjustment = summary.bundle_adjustment;
  summary.covariance_method = recon.covariance_method;

  for (const Component& comp : components) {
    for (size_t lv = 0; lv < comp.views.size(); ++lv) {
      if (comp.pose_free[lv]) poses[comp.views[lv]].covariance = comp.pose_covariances[lv];
    }
  }
  recon.poses = poses;

  std::vector<std::optional<Eigen::Matrix3d>> point_cov(num_points);
  for (const Component& comp : components) {
    size_t obs = 0;
    for (size_t lp = 0; lp < comp.points.size(); ++lp) {
      const int p = comp.points[lp];
      const int t = track_of_point[p];
      const TriangulationResult& r = results[t];
      point_cov[p] = comp.point_covariances[lp];
      TrackRecord rec;
      rec.key = tracks[t].key;
      rec.point_world = point_world[p];
      rec.covariance = point_cov[p];
      rec.triangulation_angle_deg = r.triangulation_angle_deg;
      double whitened_ss = 0, ss = 0;
      bool behind = false;
      std::set<int> inlier_set(r.inliers.begin(), r.inliers.end());
      for (int k : r.inliers) {
        const double e = comp.residuals_px[obs++];
        rec.view_ids.push_back(tracks[t].observations[k].view_id);
        rec.residuals_px.push_back(e);
        if (e < 0) behind = true;
        const double ee = std::max(e, 0.0);
        ss += ee * ee;
        whitened_ss += ee * ee / (tracks[t].observations[k].sigma_px * tracks[t].observations[k].sigma_px);
        if (r.inliers.size() >= 3 && e >= 0) {
          const double n = static_cast<double>(r.inliers.size());
          const int category = tracks[t].observations[k].occluded                 ? kNoiseOccluded
                               : tracks[t].key.category == ObjectCategory::kBunch ? kNoiseBunch
                                                                                  : kNoiseLeaf;
          noise->scaled_sq[category].push_back(ee * ee / (1 - 1.5 / n));
        }
      }
      for (size_t k = 0; k < track_views[t].size(); ++k) {
        if (!inlier_set.count(static_cast<int>(k))) rec.outlier_view_ids.push_back(tracks[t].observations[k].view_id);
      }
      const double n = static_cast<double>(r.inliers.size());
      rec.rms_residual_px = std::sqrt(ss / n);
      if (r.inliers.size() == 2) rec.flags.push_back("two_view");
      if (!rec.outlier_view_ids.empty()) rec.flags.push_back("outliers_removed");
      if (behind) rec.flags.push_back("behind_camera_after_adjustment");
      if (std::sqrt(whitened_ss / n) > options.high_residual_sigma) rec.flags.push_back("high_residual");
      if (comp.rank_deficient) rec.flags.push_back("covariance_pseudo_inverse");
      if (!rec.covariance) rec.flags.push_back("covariance_unavailable");
      recon.tracks.push_back(std::move(rec));
    }
  }
  std::sort(recon.tracks.begin(), recon.tracks.end(),
            [](const TrackRecord& a, const TrackRecord& b) { return a.key < b.key; });
  return point_cov;
}

// 10. Joint covariance of each object group: within-component blocks from
// the covariance pass, zero across components (no shared free pose:
// independent).
std::vector<std::optional<Eigen::MatrixXd>> GroupCovariances(
    const AdjustmentLayout& layout, const std::vector<std::optional<Eigen::Matrix3d>>& point_cov) {
  const std::vector<std::vector<int>>& groups = layout.groups;
  const std::vector<Component>& components = layout.components;
  std::vector<std::optional<Eigen::MatrixXd>> group_cov(groups.size());
  for (size_t g = 0; g < groups.size(); ++g) {
    Eigen::MatrixXd joint = Eigen::MatrixXd::Zero(3 * groups[g].size(), 3 * groups[g].size());
    bool ok = true;
    for (size_t a = 0; a < groups[g].size(); ++a) {
      if (!point_cov[groups[g][a]]) ok = false;
      else joint.block<3, 3>(3 * a, 3 * a) = *point_cov[groups[g][a]];
    }
    group_cov[g] = ok ? std::optional<Eigen::MatrixXd>(joint) : std::nullopt;
  }
  for (const Component& comp : components) {
    for (size_t i = 0; i < comp.group_ids.size(); ++i) {
      const int g = comp.group_ids[i];
      if (!group_cov[g]) continue;
      if (!comp.group_covariances[i]) {
        group_cov[g].reset();
        continue;
      }
      // Place the component's sub-group into the global group's order.
      std::vector<int> slot;
      for (int lp : comp.groups[i]) {
        const int p = comp.points[lp];
        slot.push_back(static_cast<int>(std::find(groups[g].begin(), groups[g].end(), p) - groups[g].begin()));
      }
      for (size_t a = 0; a < slot.size(); ++a)
        for (size_t b = 0; b < slot.size(); ++b)
          group_cov[g]->block<3, 3>(3 * slot[a], 3 * slot[b]) = comp.group_covariances[i]->block<3, 3>(3 * a, 3 * b);
    }
  }
  return group_cov;
}

// 11. Objects, covariances.
void SetObjectCovariances(const AdjustmentLayout& layout, const ObjectValues& objects,
                          const std::vector<PairGroup>& pairs,
                          const std::vector<std::optional<Eigen::Matrix3d>>& point_cov,
                          const std::vector<std::optional<Eigen::MatrixXd>>& group_cov, TriangulateSummary& summary,
                          Reconstruction& recon) {
  const auto& object_points = layout.object_points;
  const auto& group_of_object = layout.group_of_object;
  const std::vector<Component>& components = layout.components;
  const std::vector<std::vector<BunchRimObservation>>& bunch_rims = objects.bunch_rims;
  const std::vector<LeafInputs>& leaf_inputs = objects.leaf_inputs;
  const auto object_covariance_start = Clock::now();
  for (size_t bi = 0; bi < recon.bunches.size(); ++bi) {
    BunchGeometry& bunch = recon.bunches[bi];
    bunch.cut_point_covariance =
        point_cov[PointOf(object_points, ObjectCategory::kBunch, bunch.instance_id, "cut_point")];
    bunch.centre_covariance = point_cov[PointOf(object_points, ObjectCategory::kBunch, bunch.instance_id, "centre")];
    const RadiusEstimate radius =
        EstimateBunchRadius(bunch.centre, bunch.centre_covariance.value_or(Eigen::Matrix3d::Zero()), bunch_rims[bi]);
    bunch.radius_variance_m2 = radius.variance_m2;
    if (!bunch.cut_point_covariance || !bunch.centre_covariance) bunch.flags.push_back("covariance_unavailable");
  }
  for (size_t li = 0; li < recon.leaves.size(); ++li) {
    LeafDisk& leaf = recon.leaves[li];
    const auto g = group_of_object.find(leaf_inputs[li].object);
    if (g != group_of_object.end() && group_cov[g->second]) {
      leaf.covariance = FitLeafDisk(leaf_inputs[li].points, group_cov[g->second], leaf_inputs[li].viewer).covariance;
    }
    if (!leaf.covariance) leaf.flags.push_back("covariance_unavailable");
  }
  for (const Component& comp : components) {
    for (size_t i = 0; i < comp.pair_ids.size(); ++i) {
      const std::optional<Eigen::MatrixXd>& joint = comp.group_covariances[comp.group_ids.size() + i];
      if (!joint) continue;
      const PairGroup& pair = pairs[comp.pair_ids[i]];
      LeafOcclusion& occlusion = recon.leaves[pair.leaf].may_occlude[pair.occlusion];
      // The leaf disk's centre is its centre keypoint: rows 0-2 of the group.
      if (pair.cut_slot >= 0) occlusion.cross_covariance_cut_point = joint->block<3, 3>(0, 3 * pair.cut_slot);
      if (pair.centre_slot >= 0) occlusion.cross_covariance_centre = joint->block<3, 3>(0, 3 * pair.centre_slot);
    }
  }
  summary.objects_time_s += Seconds(object_covariance_start);
}

// 12. Counts, and the pixel noise by category from the residuals.
void FinishSummary(const TriangulateOptions& options, const NoiseResiduals& noise_residuals, Clock::time_point start,
                   TriangulateSummary& summary, Reconstruction& recon) {
  const NoiseResiduals* noise = &noise_residuals;
  summary.num_bunches = static_cast<int>(recon.bunches.size());
  summary.num_leaves = static_cast<int>(recon.leaves.size());
  summary.num_rejected_objects = static_cast<int>(recon.object_rejects.size());
  summary.total_time_s = Seconds(start);
  for (int c = 0; c < 3; ++c) {
    if (!noise->present[c]) continue;
    PixelNoiseCategory category;
    category.category = kNoiseCategoryNames[c];
    category.sigma_px = c == kNoiseOccluded
                            ? options.occluded_sigma_px.value_or(options.sigma_px * options.occluded_sigma_scale)
                        : c == kNoiseBunch ? options.bunch_sigma_px.value_or(options.sigma_px)
                                           : options.leaf_sigma_px.value_or(options.sigma_px);
    category.estimate_px = RobustSigma(noise->scaled_sq[c]);
    category.num_observations = static_cast<int>(noise->scaled_sq[c].size());
    category.reliable = category.num_observations >= kMinPixelNoiseObservations;
    recon.pixel_noise.categories.push_back(category);
  }
}

// One adjustment with the noise the options give; `noise` receives the
// residuals by category.
Reconstruction ReconstructOnce(const Session& session, const TriangulateOptions& options,
                               TriangulateSummary* summary_out, NoiseResiduals* noise) {
  const auto start = Clock::now();
  TriangulateSummary summary;
  Reconstruction recon;
  recon.session_id = session.session_id;
  recon.sigma_px = options.bunch_sigma_px.value_or(options.sigma_px);
  summary.num_views = static_cast<int>(session.views.size());

  const SessionTracks st = BuildSessionTracks(session, options, summary, noise);
  TriangulatedTracks tt = TriangulateTracks(session, options, st, start, summary, recon);
  AdjustmentLayout layout = LayOutAdjustment(session, options, st, tt);
  AdjustComponents(session, options, st, &tt, &layout, summary);
  RefinedValues refined = CollectRefinedValues(session, layout, static_cast<int>(tt.track_of_point.size()));
  const ObjectValues objects = EstimateObjects(session, options, st, tt, layout, refined, summary, recon);
  const std::vector<PairGroup> pairs = AddLeafBunchPairGroups(recon, &layout);
  ComputeComponentCovariances(options, &layout, summary);
  const std::vector<std::optional<Eigen::Matrix3d>> point_cov =
      CollectTracks(options, st, tt, layout, &refined, noise, summary, recon);
  const std::vector<std::optional<Eigen::MatrixXd>> group_cov = GroupCovariances(layout, point_cov);
  SetObjectCovariances(layout, objects, pairs, point_cov, group_cov, summary, recon);
  FinishSummary(options, *noise, start, summary, recon);
  if (summary_out) *summary_out = summary;
  return recon;
}

}  // namespace

Reconstruction ReconstructSession(const Session& session, const TriangulateOptions& options,
                                  TriangulateSummary* summary_out) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("triangulate: " + error);
  TriangulateSummary summary;
  NoiseResiduals noise;
  Reconstruction recon = ReconstructOnce(session, options, &summary, &noise);
  std::vector<BundleAdjustmentSummary> noise_passes = {summary.bundle_adjustment};
  if (!options.sigma_px_auto) {
    recon.pixel_noise.method = "given";
    summary.pixel_noise = recon.pixel_noise;
    summary.noise_passes = noise_passes;
    if (summary_out) *summary_out = summary;
    return recon;
  }
  // Adjust again with the estimated noise until the estimate reproduces
  // the sigma it was made with: the residuals' weights, the robust loss
  // and the re-admitted detections all depend on it.
  TriangulateOptions pass = options;
  pass.sigma_px_auto = false;
  std::map<std::string, std::string> source;
  for (const auto& c : recon.pixel_noise.categories) source[c.category] = "nominal";
  int passes = 1;
  for (;;) {
    std::vector<double> all;
    for (const auto& v : noise.scaled_sq) all.insert(all.end(), v.begin(), v.end());
    const std::optional<double> pooled = RobustSigma(all);
    const bool pooled_ok = static_cast<int>(all.size()) >= kMinPixelNoiseObservations;
    bool changed = false;
    std::map<std::string, std::string> next_source;
    TriangulateOptions next_pass = pass;
    for (const PixelNoiseCategory& c : recon.pixel_noise.categories) {
      double next = c.sigma_px;
      std::string from = "nominal";
      if (c.reliable && c.estimate_px) {
        next = std::max(*c.estimate_px, kMinPixelNoise_px);
        from = "estimate";
      } else if (pooled_ok && pooled) {
        next = std::max(*pooled, kMinPixelNoise_px);
        from = "pooled";
      }
      if (from != source[c.category] || std::abs(next - c.sigma_px) > 0.02 * c.sigma_px) changed = true;
      next_source[c.category] = from;
      std::optional<double>* slot = c.category == "bunch"  ? &next_pass.bunch_sigma_px
                                    : c.category == "leaf" ? &next_pass.leaf_sigma_px
                                                           : &next_pass.occluded_sigma_px;
      if (from != "nominal") *slot = next;
    }
    if (!changed || passes >= kMaxPixelNoisePasses) break;
    pass = next_pass;
    source = next_source;
    noise = NoiseResiduals();
    recon = ReconstructOnce(session, pass, &summary, &noise);
    noise_passes.push_back(summary.bundle_adjustment);
    ++passes;
  }
  summary.noise_passes = noise_passes;
  recon.pixel_noise.method = "auto";
  recon.pixel_noise.num_passes = passes;
  for (PixelNoiseCategory& c : recon.pixel_noise.categories) c.source = source[c.category];
  summary.pixel_noise = recon.pixel_noise;
  if (summary_out) *summary_out = summary;
  return recon;
}

TriangulateSummary RunTriangulate(const TriangulateOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("triangulate: " + error);
  if (options.output_dir.empty()) throw UsageError("triangulate: an output directory is required");
  const auto start = Clock::now();
  Session session = LoadSession(options.session_dir);
  TriangulateSummary summary;
  // Without any instance identity (`sim --no-identity`, or annotations
  // without track ids), associate detections across views first.
  if (session.annotations && !session.annotations->annotations.empty() &&
      std::none_of(session.annotations->annotations.begin(), session.annotations->annotations.end(),
                   [](const KeypointAnnotation& a) { return a.instance_id.has_value(); })) {
    AssociationOptions association = options.association;
    association.sigma_px = options.sigma_px;
    association.num_threads = options.num_threads;
    const AssociationResult result = AssociateDetections(session, association);
    summary.associated = true;
    summary.num_association_tracks = static_cast<int>(result.tracks.size());
    SEEREACH_LOG_INFO("triangulate: no instance ids; associated {} detections into {} tracks",
                      session.annotations->annotations.size(), result.tracks.size());
    if (result.tracks.empty()) {
      std::string statuses;
      for (const auto& [status, count] : result.summary.num_by_status) {
        statuses += (statuses.empty() ? "" : ", ") + status + " " + std::to_string(count);
      }
      char limit[32];
      std::snprintf(limit, sizeof limit, "%g", association.max_depth_m);
      throw InputError(Issue{kAnnotationsFileName, "", "/annotations",
                             "no instance ids, and associating the " +
                                 std::to_string(session.annotations->annotations.size()) +
                                 " detections across views found no track (" + statuses + "); cameras farther than " +
                                 limit + " m from what they see need a larger --association-max-depth-m"});
    }
    session = SessionWithAssociatedIds(session, result);
  }
  Reconstruction recon = ReconstructSession(session, options, &summary);
  const bool has_depth = std::any_of(session.views.begin(), session.views.end(),
                                     [](const View& v) { return v.depth.has_value() && v.instance_mask.has_value(); });
  if (options.fuse_depth && has_depth) {
    DepthFusionOptions depth_options = options.depth_fusion;
    depth_options.num_threads = options.num_threads;
    const auto depth_start = Clock::now();
    const DepthFusionResult depth = FuseDepth(session, depth_options);
    const DepthMergeSummary merged = MergeDepthEstimates(depth, &recon);
    summary.depth_leaves_fused = merged.leaves_fused;
    summary.depth_bunches_fused = merged.bunches_fused;
    if (!depth.octomap_binary.empty()) {
      WriteOctoMap(depth, options.output_dir / kOctoMapFileName);
      summary.octomap_file = options.output_dir / kOctoMapFileName;
    }
    summary.depth_time_s = Seconds(depth_start);
    SEEREACH_LOG_INFO("triangulate: depth fusion: {}; fused {} leaves and {} bunches", depth.summary.ToText(),
                      merged.leaves_fused, merged.bunches_fused);
  }
  WriteReconstruction(recon, options.output_dir);
  summary.reconstruction_file = options.output_dir / kReconstructionFileName;
  summary.rejects_file = options.output_dir / kRejectsFileName;
  summary.total_time_s = Seconds(start);
  SEEREACH_LOG_INFO("triangulate {}: {} of {} tracks triangulated, {} rejected; {} bunches, {} leaves; {:.3f} s",
                    session.session_id, summary.num_triangulated, summary.num_tracks, summary.num_rejected_tracks,
                    summary.num_bunches, summary.num_leaves, summary.total_time_s);
  return summary;
}

}  // namespace seereach
