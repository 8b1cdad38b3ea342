// Association without identity: exact recovery on hand-built scenes (with
// outlier keypoints, missed detections and one-view instances), the
// pairwise metrics on known cases, and precision / recall against the
// simulator's truth on a default-noise capture, identical for any thread
// count.

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "core/camera_model.h"
#include "core/error.h"
#include "core/session.h"
#include "reconstruction/association.h"
#include "reconstruction/triangulation.h"
#include "sim/capture.h"
#include "sim/cultivar.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

using test_support::TempDir;

// ---- hand-built scenes ------------------------------------------------------

// A camera at `centre` looking at `target` (x right, y down, z forward; world z up).
Pose LookAt(const Eigen::Vector3d& centre, const Eigen::Vector3d& target) {
  const Eigen::Vector3d z = (target - centre).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d r;
  r.col(0) = x;
  r.col(1) = y;
  r.col(2) = z;
  Pose p;
  p.rotation = Eigen::Quaterniond(r);
  p.translation = centre;
  return p;
}

struct HandScene {
  Session session;
  std::map<int64_t, int64_t> truth;  // annotation id -> instance
};

// Leaves (5 point keypoints each) seen from `num_views` cameras on an arc
// 0.6 m in front of the row. `leaf_points[i]` are leaf i's keypoints in
// world coordinates. `views_of[i]`, when given, limits the views leaf i is
// detected in.
HandScene MakeHandScene(const std::vector<std::vector<Eigen::Vector3d>>& leaf_points, int num_views,
                        const std::map<int, std::set<int>>& views_of = {}) {
  HandScene s;
  Camera cam;
  cam.id = 1;
  cam.width = 640;
  cam.height = 480;
  cam.fx = cam.fy = 500;
  cam.cx = 320;
  cam.cy = 240;
  s.session.cameras.push_back(cam);
  for (int v = 0; v < num_views; ++v) {
    const double a = (v - (num_views - 1) / 2.0) * 0.25;  // radians along the arc
    View view;
    view.id = v + 1;
    view.camera_id = 1;
    view.image = "images/" + std::to_string(v) + ".png";
    view.world_from_cam =
        LookAt(Eigen::Vector3d(0.6 * std::sin(a), -0.6 * std::cos(a), 1.0 + 0.03 * v), Eigen::Vector3d(0, 0, 1.0));
    s.session.views.push_back(view);
  }
  Annotations an;
  an.categories.push_back(KeypointCategory{1, "bunch", BunchKeypointNames()});
  an.categories.push_back(KeypointCategory{2, "leaf", LeafKeypointNames()});
  int64_t next = 1;
  for (const View& view : s.session.views) {
    for (size_t i = 0; i < leaf_points.size(); ++i) {
      const auto it = views_of.find(static_cast<int>(i));
      if (it != views_of.end() && !it->second.count(static_cast<int>(view.id))) continue;
      KeypointAnnotation a;
      a.id = next++;
      a.view_id = view.id;
      a.category_id = 2;
      for (const Eigen::Vector3d& p : leaf_points[i]) {
        const auto px = ProjectWorldPoint(cam, view.world_from_cam, p);
        a.keypoints.push_back(px ? Keypoint{px->x(), px->y(), 2} : Keypoint{0, 0, 0});
      }
      s.truth[a.id] = static_cast<int64_t>(i) + 100;
      an.annotations.push_back(a);
    }
  }
  s.session.annotations = an;
  return s;
}

// A leaf-like set of 5 points: centre, tip, base, left, right.
std::vector<Eigen::Vector3d> LeafPoints(const Eigen::Vector3d& centre, double angle) {
  const Eigen::Vector3d up(std::sin(angle), 0, std::cos(angle));
  const Eigen::Vector3d side(std::cos(angle), 0.02, -std::sin(angle));
  return {centre, centre + 0.08 * up, centre - 0.03 * up, centre + 0.06 * side + 0.02 * up,
          centre - 0.06 * side + 0.02 * up};
}

AssociationOptions ExactOptions() {
  AssociationOptions o;
  o.sigma_px = 1.0;
  return o;
}

TEST(Association, OptionsValidate) {
  std::string error;
  EXPECT_TRUE(AssociationOptions{}.IsValid(&error)) << error;
  AssociationOptions o;
  o.sigma_px = 0;
  EXPECT_FALSE(o.IsValid(&error));
  o = AssociationOptions{};
  o.min_track_views = 1;
  EXPECT_FALSE(o.IsValid(&error));
  o = AssociationOptions{};
  o.max_mahalanobis = std::nan("");
  EXPECT_FALSE(o.IsValid(&error));
  o = AssociationOptions{};
  o.min_visibility = 0;
  EXPECT_FALSE(o.IsValid(&error));
  o = AssociationOptions{};
  o.max_depth_m = o.min_depth_m;
  EXPECT_FALSE(o.IsValid(&error));
  o.max_depth_m = std::numeric_limits<double>::infinity();
  EXPECT_TRUE(o.IsValid(&error)) << error;
  o = AssociationOptions{};
  o.num_threads = 0;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_THROW(AssociateDetections(Session{}, o), UsageError);
}

TEST(Association, RecoversLeavesExactlyAndNamesOneViewDetections) {
  // Three leaves close together (their centres 5-7 cm apart), one of them
  // seen in a single view only.
  HandScene s = MakeHandScene(
      {LeafPoints({0.0, 0.0, 1.0}, 0.1), LeafPoints({0.05, 0.02, 1.02}, -0.4), LeafPoints({-0.04, -0.03, 0.97}, 0.8)},
      5, {{2, {3}}});
  const AssociationResult r = AssociateDetections(s.session, ExactOptions());
  ASSERT_EQ(r.tracks.size(), 2u);
  for (const AssociationTrack& t : r.tracks) {
    EXPECT_EQ(t.category, ObjectCategory::kLeaf);
    EXPECT_EQ(t.annotation_ids.size(), 5u);
    EXPECT_LT(t.median_error_px, 1e-6);
    EXPECT_EQ(t.points_world.size(), 5u);
  }
  // The triangulated centre of each track is its leaf's centre.
  for (const AssociationTrack& t : r.tracks) {
    const int64_t instance = s.truth.at(t.annotation_ids.front());
    const Eigen::Vector3d truth = instance == 100 ? Eigen::Vector3d(0, 0, 1.0) : Eigen::Vector3d(0.05, 0.02, 1.02);
    EXPECT_LT((t.points_world.at("centre") - truth).norm(), 1e-9);
  }
  const AssociationMetrics m = EvaluateAssociation(r, s.truth);
  EXPECT_EQ(m.num_true_pairs, 2 * 10);
  EXPECT_EQ(m.num_correct_pairs, 20);
  EXPECT_EQ(m.num_predicted_pairs, 20);
  EXPECT_EQ(m.num_multi_view_instances, 2);
  EXPECT_EQ(m.num_detections, 11);
  EXPECT_EQ(m.num_assigned, 10);
  EXPECT_DOUBLE_EQ(m.multi_view_assigned_fraction, 1.0);
  int single = 0;
  for (const DetectionAssignment& d : r.detections) {
    if (s.truth.at(d.annotation_id) == 102) {
      EXPECT_FALSE(d.track_id.has_value());
      EXPECT_EQ(d.status, AssociationStatus::kNoConsistentPartner);
      ++single;
    } else {
      EXPECT_EQ(d.status, AssociationStatus::kAssigned);
    }
  }
  EXPECT_EQ(single, 1);
  EXPECT_EQ(r.summary.num_by_status.at("no_consistent_partner"), 1);
}

TEST(Association, OutlierKeypointsAndMissedDetectionsDoNotBreakTracks) {
  HandScene s = MakeHandScene(
      {LeafPoints({0.0, 0.0, 1.0}, 0.1), LeafPoints({0.06, 0.01, 1.03}, -0.5), LeafPoints({-0.05, -0.02, 0.96}, 0.7)},
      6, {{1, {1, 2, 4, 5, 6}}});
  // Displace one keypoint of every detection by 40 px (a minority of 5),
  // cycling through the keypoints, plus pixel-level jitter on the rest.
  int n = 0;
  for (KeypointAnnotation& a : s.session.annotations->annotations) {
    const int k = n % 5;
    a.keypoints[k].x += 40 * std::cos(n);
    a.keypoints[k].y += 40 * std::sin(n);
    for (int j = 0; j < 5; ++j) {
      if (j == k) continue;
      a.keypoints[j].x += 0.7 * std::sin(3.0 * n + j);
      a.keypoints[j].y += 0.7 * std::cos(5.0 * n + j);
    }
    ++n;
  }
  const AssociationResult r = AssociateDetections(s.session, ExactOptions());
  const AssociationMetrics m = EvaluateAssociation(r, s.truth);
  EXPECT_EQ(m.num_tracks, 3);
  EXPECT_EQ(m.num_pure_tracks, 3);
  EXPECT_DOUBLE_EQ(m.precision, 1.0);
  EXPECT_DOUBLE_EQ(m.recall, 1.0);
  EXPECT_EQ(m.num_assigned, 17);
}

TEST(Association, SeparatesLeavesOnOneRayOfOneView) {
  // Two leaves at the same image position in view 1 (one behind the other
  // along its ray): only the other views can tell them apart.
  const Pose first =
      LookAt(Eigen::Vector3d(0.6 * std::sin(-0.25), -0.6 * std::cos(-0.25), 1.0), Eigen::Vector3d(0, 0, 1.0));
  const Eigen::Vector3d near_centre(0, 0, 1.0);
  const Eigen::Vector3d ray = (near_centre - first.translation).normalized();
  HandScene s = MakeHandScene({LeafPoints(near_centre, 0.1), LeafPoints(near_centre + 0.15 * ray, 0.1)}, 3);
  const AssociationResult r = AssociateDetections(s.session, ExactOptions());
  const AssociationMetrics m = EvaluateAssociation(r, s.truth);
  EXPECT_EQ(m.num_tracks, 2);
  EXPECT_DOUBLE_EQ(m.precision, 1.0);
  EXPECT_DOUBLE_EQ(m.recall, 1.0);
}

TEST(Association, PointsBeyondTheDepthLimitAreNotInAnyView) {
  // A leaf near the arc's centre (0.6 m from the cameras) and one 2.9 m
  // behind it (about 3.5 m deep in every view, inside every image).
  HandScene s = MakeHandScene({LeafPoints({0.0, 0.0, 1.0}, 0.1), LeafPoints({0.0, 2.9, 1.0}, -0.3)}, 3);
  for (const View& view : s.session.views) {
    const Eigen::Vector3d far_cam = view.world_from_cam.Inverse() * Eigen::Vector3d(0.0, 2.9, 1.0);
    ASSERT_GT(far_cam.z(), 3.3);
    ASSERT_LT(far_cam.z(), 3.7);
  }
  AssociationOptions limited = ExactOptions();  // the default limit, 3 m
  const AssociationResult r = AssociateDetections(s.session, limited);
  ASSERT_EQ(r.tracks.size(), 1u);
  for (const DetectionAssignment& d : r.detections) {
    if (s.truth.at(d.annotation_id) == 101) {
      EXPECT_EQ(d.status, AssociationStatus::kNoConsistentPartner);
    } else {
      EXPECT_EQ(d.status, AssociationStatus::kAssigned);
    }
  }
  for (const double max_depth_m : {4.0, std::numeric_limits<double>::infinity()}) {
    AssociationOptions deeper = ExactOptions();
    deeper.max_depth_m = max_depth_m;
    const AssociationMetrics m = EvaluateAssociation(AssociateDetections(s.session, deeper), s.truth);
    EXPECT_EQ(m.num_tracks, 2) << max_depth_m;
    EXPECT_DOUBLE_EQ(m.precision, 1.0) << max_depth_m;
    EXPECT_DOUBLE_EQ(m.recall, 1.0) << max_depth_m;
  }
}

TEST(Association, MetricsCountPairs) {
  // Instance 1: detections 1, 2, 3; instance 2: 4, 5; instance 3: 6 alone.
  // Predicted: track 1 = {1, 2, 4}, track 2 = {3, 5}, 6 unassigned.
  AssociationResult r;
  auto add = [&](int64_t id, int64_t view, std::optional<int64_t> track) {
    DetectionAssignment d;
    d.annotation_id = id;
    d.view_id = view;
    d.category = ObjectCategory::kLeaf;
    d.track_id = track;
    d.status = track ? AssociationStatus::kAssigned : AssociationStatus::kNoConsistentPartner;
    r.detections.push_back(d);
  };
  add(1, 1, 1);
  add(2, 2, 1);
  add(3, 3, 2);
  add(4, 3, 1);
  add(5, 4, 2);
  add(6, 1, std::nullopt);
  const std::map<int64_t, int64_t> truth = {{1, 1}, {2, 1}, {3, 1}, {4, 2}, {5, 2}, {6, 3}};
  const AssociationMetrics m = EvaluateAssociation(r, truth);
  EXPECT_EQ(m.num_true_pairs, 3 + 1);
  EXPECT_EQ(m.num_predicted_pairs, 3 + 1);
  EXPECT_EQ(m.num_correct_pairs, 1);  // (1, 2)
  EXPECT_DOUBLE_EQ(m.precision, 0.25);
  EXPECT_DOUBLE_EQ(m.recall, 0.25);
  EXPECT_EQ(m.num_multi_view_instances, 2);
  EXPECT_EQ(m.num_multi_view_detections, 5);
  EXPECT_EQ(m.num_split_instances, 2);
  EXPECT_EQ(m.num_pure_tracks, 0);
  EXPECT_DOUBLE_EQ(m.assigned_fraction, 5.0 / 6.0);
  EXPECT_EQ(EvaluateAssociation(r, truth, ObjectCategory::kBunch).num_detections, 0);
}

// ---- simulator sessions -----------------------------------------------------

class SimulatedAssociation : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    tmp_ = new TempDir();
    sim::SceneOptions scene;
    scene.num_bunches = 8;
    scene.seed = 11;
    sim::CaptureOptions capture;  // default noise: 1 px, 2 mm / 0.2 deg, 5 % outliers, 2 % missed
    capture.views_per_bunch = 8;
    capture.width = 320;
    capture.height = 240;
    capture.write_depth = false;
    capture.write_masks = false;
    capture.seed = 11;
    capture.num_threads = 2;
    capture.show_progress = false;
    sim::SimulateCapture(sim::LoadCultivar("medium_leaf"), scene, capture, tmp_->path() / "session");
    const Session with_identity = LoadSession(tmp_->path() / "session");
    truth_ = new std::map<int64_t, int64_t>(TruthInstancesFromAnnotations(*with_identity.annotations));
    session_ = new Session(StripInstanceIds(with_identity));
    AssociationOptions options;
    options.num_threads = 1;
    result_ = new AssociationResult(AssociateDetections(*session_, options));
  }
  static void TearDownTestSuite() {
    delete result_;
    delete session_;
    delete truth_;
    delete tmp_;
  }

  static TempDir* tmp_;
  static Session* session_;
  static std::map<int64_t, int64_t>* truth_;
  static AssociationResult* result_;
};
TempDir* SimulatedAssociation::tmp_ = nullptr;
Session* SimulatedAssociation::session_ = nullptr;
std::map<int64_t, int64_t>* SimulatedAssociation::truth_ = nullptr;
AssociationResult* SimulatedAssociation::result_ = nullptr;

TEST_F(SimulatedAssociation, MeetsPrecisionAndRecallTargets) {
  ASSERT_EQ(truth_->size(), session_->annotations->annotations.size());
  std::printf("%s\n", result_->summary.ToText().c_str());
  for (const std::optional<ObjectCategory> category :
       {std::optional(ObjectCategory::kBunch), std::optional(ObjectCategory::kLeaf), std::optional<ObjectCategory>()}) {
    const AssociationMetrics m = EvaluateAssociation(*result_, *truth_, category);
    const char* name = category ? ObjectCategoryName(*category) : "all";
    std::printf("%-5s %s\n", name, m.ToText().c_str());
    EXPECT_GT(m.num_true_pairs, 0);
    // Target 0.99 (measured 2026-12-12: bunches 1.000 / 1.000, leaves
    // 0.9965 / 0.9956; docs/association.md), also met on the README's
    // larger session.
    EXPECT_GE(m.precision, 0.99) << name;
    EXPECT_GE(m.recall, 0.99) << name;
    EXPECT_GE(m.multi_view_assigned_fraction, 0.97) << name;
  }
}

TEST_F(SimulatedAssociation, TracksAreUniquePerViewAndNumberedInOrder) {
  std::set<int64_t> seen;
  int64_t expected_id = 1;
  ObjectCategory last_category = ObjectCategory::kBunch;
  for (const AssociationTrack& t : result_->tracks) {
    EXPECT_EQ(t.track_id, expected_id++);
    EXPECT_GE(t.annotation_ids.size(), 2u);
    EXPECT_EQ(std::set<int64_t>(t.view_ids.begin(), t.view_ids.end()).size(), t.view_ids.size());
    for (int64_t id : t.annotation_ids) {
      EXPECT_TRUE(seen.insert(id).second) << "annotation " << id << " in two tracks";
      EXPECT_EQ(result_->Find(id)->track_id, t.track_id);
    }
    if (t.category != last_category) {
      EXPECT_EQ(last_category, ObjectCategory::kBunch);
      last_category = t.category;
    }
    // Every track point is in front of every camera of the track.
    for (int64_t view_id : t.view_ids) {
      const Pose cam_from_world = session_->FindView(view_id)->world_from_cam.Inverse();
      for (const auto& [name, p] : t.points_world) EXPECT_GT((cam_from_world * p).z(), 0) << name;
    }
  }
}

TEST_F(SimulatedAssociation, IdenticalForAnyThreadCount) {
  AssociationOptions options;
  options.num_threads = 2;
  const AssociationResult two = AssociateDetections(*session_, options);
  ASSERT_EQ(two.detections.size(), result_->detections.size());
  for (size_t i = 0; i < two.detections.size(); ++i) {
    EXPECT_EQ(two.detections[i].annotation_id, result_->detections[i].annotation_id);
    EXPECT_EQ(two.detections[i].track_id, result_->detections[i].track_id);
    EXPECT_EQ(two.detections[i].status, result_->detections[i].status);
  }
  ASSERT_EQ(two.tracks.size(), result_->tracks.size());
  for (size_t t = 0; t < two.tracks.size(); ++t) {
    EXPECT_EQ(two.tracks[t].annotation_ids, result_->tracks[t].annotation_ids);
    EXPECT_EQ(two.tracks[t].median_error_px, result_->tracks[t].median_error_px);
  }
}

// The depth limit only drops hypotheses beyond it: on this session
// (instances at most ~2 m deep) it forms fewer seeds than the search over
// every pair of views, and loses no correct pair nor adds a wrong one in
// any category (here: one correct leaf pair more, one wrong pair fewer).
TEST_F(SimulatedAssociation, DepthLimitLosesNothingAgainstEveryPairOfViews) {
  AssociationOptions every_pair;
  every_pair.num_threads = 2;
  every_pair.max_depth_m = std::numeric_limits<double>::infinity();
  const AssociationResult all = AssociateDetections(*session_, every_pair);
  EXPECT_LT(result_->summary.num_seeds, all.summary.num_seeds);
  for (const ObjectCategory category : kObjectCategories) {
    const AssociationMetrics limited = EvaluateAssociation(*result_, *truth_, category);
    const AssociationMetrics unlimited = EvaluateAssociation(all, *truth_, category);
    EXPECT_GE(limited.num_correct_pairs, unlimited.num_correct_pairs) << ObjectCategoryName(category);
    EXPECT_LE(limited.num_predicted_pairs - limited.num_correct_pairs,
              unlimited.num_predicted_pairs - unlimited.num_correct_pairs)
        << ObjectCategoryName(category);
  }
}

TEST_F(SimulatedAssociation, AssignedIdsFeedIdentityTracks) {
  const Session associated = SessionWithAssociatedIds(*session_, *result_);
  int with_id = 0;
  for (const KeypointAnnotation& an : associated.annotations->annotations) {
    const DetectionAssignment* d = result_->Find(an.id);
    ASSERT_NE(d, nullptr);
    EXPECT_EQ(an.instance_id, d->track_id);
    with_id += an.instance_id ? 1 : 0;
  }
  EXPECT_EQ(with_id, result_->summary.num_assigned);
  int without = 0;
  const std::vector<Track> tracks = BuildTracksFromIdentity(associated, 1.0, 0.0, nullptr, &without);
  EXPECT_EQ(without, result_->summary.num_detections - result_->summary.num_assigned);
  // Every identity track comes from one association track.
  std::set<std::pair<ObjectCategory, int64_t>> instances;
  for (const Track& t : tracks) instances.insert({t.key.category, t.key.instance_id});
  EXPECT_LE(instances.size(), result_->tracks.size());
  EXPECT_GE(instances.size(), result_->tracks.size() * 9 / 10);
}

}  // namespace
}  // namespace seereach
