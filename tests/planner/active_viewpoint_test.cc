// The active-viewpoint baseline (planner/active_viewpoint.h): information
// gain against a closed-form voxel count, the choice of a view that clears
// a synthetic occluder (checked by geometry and by a fresh synthetic
// image), deference to the inner policy where the target is visible,
// determinism, refused options, and a closed-loop figure on occluded
// starts of the harvest simulator.

#include <cmath>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "core/atomic_file.h"
#include "core/json.h"
#include "planner/active_viewpoint.h"
#include "sim/harvest.h"
#include "tests/support/temp_dir.h"

namespace seereach::planner {
namespace {

// ---- Options -------------------------------------------------------------------

TEST(ActiveViewpointOptions, DefaultsAreValidAndBadValuesNameTheirField) {
  std::string error;
  EXPECT_TRUE(ActiveViewpointOptions{}.IsValid(&error)) << error;
  struct Case {
    const char* field;
    void (*mutate)(ActiveViewpointOptions*);
  };
  const Case cases[] = {
      {"voxel_size_m", [](ActiveViewpointOptions* o) { o->voxel_size_m = 0.0; }},
      {"voxel_size_m", [](ActiveViewpointOptions* o) { o->voxel_size_m = NAN; }},
      {"integration_max_range_m", [](ActiveViewpointOptions* o) { o->integration_max_range_m = -1.0; }},
      {"integration_pixel_stride", [](ActiveViewpointOptions* o) { o->integration_pixel_stride = 0; }},
      {"target_region_radius_m", [](ActiveViewpointOptions* o) { o->target_region_radius_m = 0.005; }},
      {"occlusion_radius_m", [](ActiveViewpointOptions* o) { o->occlusion_radius_m = 0.0; }},
      {"occlusion_margin_m", [](ActiveViewpointOptions* o) { o->occlusion_margin_m = -0.01; }},
      {"occlusion_fraction_min", [](ActiveViewpointOptions* o) { o->occlusion_fraction_min = 1.5; }},
      {"wrist_yaw_offsets_rad", [](ActiveViewpointOptions* o) { o->wrist_yaw_offsets_rad.push_back(INFINITY); }},
      {"base_offsets_m", [](ActiveViewpointOptions* o) { o->base_offsets_m.push_back(NAN); }},
      {"back_off_offsets_m", [](ActiveViewpointOptions* o) { o->back_off_offsets_m = {-0.1}; }},
      {"rays_per_axis", [](ActiveViewpointOptions* o) { o->rays_per_axis = 0; }},
      {"ray_max_range_m", [](ActiveViewpointOptions* o) { o->ray_max_range_m = 0.0; }},
      {"cost_per_m", [](ActiveViewpointOptions* o) { o->cost_per_m = -1.0; }},
      {"cost_per_rad", [](ActiveViewpointOptions* o) { o->cost_per_rad = NAN; }},
      {"max_moves_per_episode", [](ActiveViewpointOptions* o) { o->max_moves_per_episode = -1; }},
  };
  for (const Case& c : cases) {
    ActiveViewpointOptions o;
    c.mutate(&o);
    error.clear();
    EXPECT_FALSE(o.IsValid(&error)) << c.field;
    EXPECT_NE(error.find(c.field), std::string::npos) << c.field << ": " << error;
  }
  // The factory refuses them too, as a usage error.
  ActiveViewpointOptions bad;
  bad.rays_per_axis = 0;
  EXPECT_THROW(MakeActiveViewpointPolicy(sim::MakeReferencePolicy(sim::ReferencePolicy::kAlwaysApproach, {}), bad, {}),
               UsageError);
}

// ---- Information gain ---------------------------------------------------------------

// Voxel centres of a grid of edge `res` anchored at the origin (OctoMap's:
// centres at (i + 1/2) res) within r of c, counted without the map.
int GridCentresWithin(const Eigen::Vector3d& c, double r, double res) {
  int n = 0;
  const int lo = static_cast<int>(std::floor((c.minCoeff() - r) / res)) - 2;
  const int hi = static_cast<int>(std::ceil((c.maxCoeff() + r) / res)) + 2;
  for (int i = lo; i <= hi; ++i) {
    for (int j = lo; j <= hi; ++j) {
      for (int k = lo; k <= hi; ++k) {
        const Eigen::Vector3d p((i + 0.5) * res, (j + 0.5) * res, (k + 0.5) * res);
        n += (p - c).norm() <= r;
      }
    }
  }
  return n;
}

TEST(OccupancyMap, InformationGainAroundAWallIsTheClosedFormCount) {
  const double res = 0.02, radius = 0.05;
  const Eigen::Vector3d target(0.013, -0.007, 0.004);
  OccupancyMap map(res);
  // A wall of occupied voxels at y = 0.25 between the target and a camera
  // on +y; everything else unknown.
  for (double x = -0.3; x <= 0.3; x += 0.5 * res) {
    for (double z = -0.3; z <= 0.3; z += 0.5 * res) map.MarkOccupied(Eigen::Vector3d(x, 0.25, z));
  }
  const int n = GridCentresWithin(target, radius, res);
  ASSERT_GT(n, 30);
  EXPECT_EQ(map.CountVoxelsWithin(target, radius), n);
  EXPECT_EQ(map.CountUnknownWithin(target, radius), n);
  const Eigen::Vector3d behind_wall(0.0, 0.6, 0.0), around_wall(0.6, 0.0, 0.0);
  EXPECT_EQ(map.InformationGain(behind_wall, target, radius, 24, 1.5), 0);
  EXPECT_EQ(map.InformationGain(around_wall, target, radius, 24, 1.5), n);
  // Out of the sensor's range nothing is gained.
  EXPECT_EQ(map.InformationGain(around_wall, target, radius, 24, 0.3), 0);
  EXPECT_TRUE(map.SegmentBlocked(behind_wall, target));
  EXPECT_FALSE(map.SegmentBlocked(around_wall, target));

  // Known voxels carry no gain: seeing the half with x below the target's
  // leaves exactly the other half's count.
  int free = 0;
  for (int i = -10; i <= 10; ++i) {
    for (int j = -10; j <= 10; ++j) {
      for (int k = -10; k <= 10; ++k) {
        const Eigen::Vector3d p((i + 0.5) * res, (j + 0.5) * res, (k + 0.5) * res);
        if ((p - target).norm() <= radius && p.x() < target.x()) {
          map.MarkFree(p);
          ++free;
        }
      }
    }
  }
  ASSERT_GT(free, 0);
  EXPECT_EQ(map.InformationGain(around_wall, target, radius, 24, 1.5), n - free);
  EXPECT_EQ(map.CountUnknownWithin(target, radius), n - free);
}

// ---- A synthetic occluder ---------------------------------------------------------------

// The target at T, the camera on +y; a square plate in the plane y = T.y +
// plate_l_m (half size plate_half_m, centred on the line of sight) and a
// background wall at y = T.y - 0.05 (the canopy behind the target).
struct SyntheticScene {
  Eigen::Vector3d target{1.0, 0.0, 0.8};
  double plate_l_m = 0.2;
  double plate_half_m = 0.07;

  // Distance along the unit-z-scaled ray to the first surface, or +inf.
  double Hit(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir) const {
    double best = INFINITY;
    const double plate_y = target.y() + plate_l_m, wall_y = target.y() - 0.05;
    if (std::abs(dir.y()) > 1e-12) {
      const double t = (plate_y - origin.y()) / dir.y();
      const Eigen::Vector3d q = origin + t * dir;
      if (t > 0 && std::abs(q.x() - target.x()) <= plate_half_m && std::abs(q.z() - target.z()) <= plate_half_m)
        best = t;
      const double tw = (wall_y - origin.y()) / dir.y();
      if (tw > 0) best = std::min(best, tw);
    }
    return best;
  }
  // Whether the segment from the camera to the target crosses the plate.
  bool Blocks(const Eigen::Vector3d& camera) const {
    const Eigen::Vector3d seg = target - camera;
    const double t = (target.y() + plate_l_m - camera.y()) / seg.y();
    if (!(t > 0 && t < 1)) return false;
    const Eigen::Vector3d q = camera + t * seg;
    return std::abs(q.x() - target.x()) <= plate_half_m && std::abs(q.z() - target.z()) <= plate_half_m;
  }
  sim::Observation Observe(const sim::Proprioception& p, const sim::HarvestOptions& h) const {
    const Camera c = sim::WristCamera(h);
    const Pose pose = CameraPoseOf(p);
    const Eigen::Matrix3d rot = pose.rotation.toRotationMatrix();
    sim::Observation obs;
    obs.width = c.width;
    obs.height = c.height;
    obs.rgb.assign(static_cast<size_t>(c.width) * c.height * 3, 128);
    obs.depth_mm.assign(static_cast<size_t>(c.width) * c.height, 0);
    for (int y = 0; y < c.height; ++y) {
      for (int x = 0; x < c.width; ++x) {
        const Eigen::Vector3d dir = rot * Eigen::Vector3d((x - c.cx) / c.fx, (y - c.cy) / c.fy, 1.0);
        const double t = Hit(pose.translation, dir);
        if (std::isfinite(t) && t < 60.0)
          obs.depth_mm[static_cast<size_t>(y) * c.width + x] = static_cast<uint16_t>(std::lround(t * 1e3));
      }
    }
    obs.proprio = p;
    obs.time_s = p.time_s;
    return obs;
  }
  sim::Proprioception Start() const {
    sim::Proprioception p;
    p.base_x_m = target.x();
    p.base_y_m = 0.9;
    p.arm_extension_m = 0.3;
    p.target_estimate_m = {target.x(), target.y(), target.z()};
    p.camera_to_target_estimate_m = 0.6;
    p.current_option = static_cast<int>(sim::HarvestOption::kApproach);
    return p;
  }
};

// The proprioception after a candidate's move, by the same kinematics.
sim::Proprioception After(const sim::Proprioception& p, const ViewpointCandidate& c, const sim::HarvestOptions& h) {
  sim::Proprioception q = p;
  for (const sim::PlanStep& s : c.plan) {
    if (s.option == sim::HarvestOption::kReconfigureWrist) {
      q.wrist_yaw_rad = s.goal;
      q.wrist_pitch_rad = s.goal2;
    } else if (s.option == sim::HarvestOption::kReposition) {
      q.base_x_m = s.goal;
      const double root = std::hypot(q.base_x_m - q.target_estimate_m[0], q.base_y_m - q.target_estimate_m[1]);
      q.arm_extension_m = std::clamp(std::min(q.arm_extension_m, root - h.closest_reach_m), 0.0, h.reach_limit_m);
    } else if (s.option == sim::HarvestOption::kBackOff) {
      const double root = std::hypot(q.base_x_m - q.target_estimate_m[0], q.base_y_m - q.target_estimate_m[1]);
      const double grow = s.goal - (CameraCentreOf(q) - TargetEstimateOf(q)).norm();
      const double scale = (root + grow) / root;
      q.base_x_m = q.target_estimate_m[0] + scale * (q.base_x_m - q.target_estimate_m[0]);
      q.base_y_m = q.target_estimate_m[1] + scale * (q.base_y_m - q.target_estimate_m[1]);
    }
  }
  return q;
}

TEST(NextBestView, PicksAViewThatClearsASyntheticOccluder) {
  sim::HarvestOptions h;
  h.image_width = h.image_height = 64;
  const ActiveViewpointOptions o;
  const SyntheticScene scene;
  const sim::Proprioception p = scene.Start();
  ASSERT_TRUE(scene.Blocks(CameraCentreOf(p)));
  const sim::Observation obs = scene.Observe(p, h);
  const OcclusionTest occ = TestOcclusion(obs, h, o);
  EXPECT_TRUE(occ.occluded);
  EXPECT_NEAR(occ.target_depth_m, 0.6, 1e-9);
  EXPECT_EQ(occ.occluders, occ.readings);  // the plate covers the whole disk

  OccupancyMap map(o.voxel_size_m);
  EXPECT_GT(map.InsertDepth(obs.depth_mm, sim::WristCamera(h), CameraPoseOf(p), o.integration_max_range_m, 1), 0);
  const NbvDecision d = PlanNextBestView(map, p, o, h);
  ASSERT_TRUE(d.move);
  const ViewpointCandidate& best = d.candidates[d.best];
  EXPECT_NE(best.kind, ViewpointKind::kStay);
  EXPECT_GT(best.gain_voxels, d.candidates[0].gain_voxels);
  EXPECT_GT(d.region_unknown_voxels, 0);
  // Independent checks: the chosen line of sight misses the plate, and a
  // fresh image from there sees the target.
  EXPECT_FALSE(scene.Blocks(best.camera_centre_m)) << best.ToJson().dump();
  const sim::Proprioception q = After(p, best, h);
  EXPECT_NEAR((CameraCentreOf(q) - best.camera_centre_m).norm(), 0.0, 1e-9);
  EXPECT_FALSE(TestOcclusion(scene.Observe(q, h), h, o).occluded);
  // Every candidate whose line of sight the plate blocks gains less than
  // the chosen one.
  int blocked = 0;
  for (const ViewpointCandidate& c : d.candidates) {
    if (!scene.Blocks(c.camera_centre_m)) continue;
    ++blocked;
    EXPECT_LT(c.gain_voxels, best.gain_voxels) << c.ToJson().dump();
  }
  EXPECT_GT(blocked, 3);

  // A target in plain view is not occluded.
  SyntheticScene open = scene;
  open.plate_half_m = 0.01;
  open.plate_l_m = 0.2;
  sim::Proprioception aside = p;
  aside.wrist_yaw_rad = 0.5;
  EXPECT_FALSE(open.Blocks(CameraCentreOf(aside)));
  EXPECT_FALSE(TestOcclusion(open.Observe(aside, h), h, o).occluded);
}

// ---- Closed loop in the harvest simulator -----------------------------------------------------

class ActiveViewpointEpisodes : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    cultivar_ = new sim::Cultivar(sim::LoadCultivar("medium_leaf"));
    sim::SceneOptions so;
    so.num_bunches = 6;
    so.seed = 21;
    world_ = new sim::HarvestWorld(*cultivar_, so);
  }
  static void TearDownTestSuite() {
    delete world_;
    delete cultivar_;
  }
  static sim::HarvestOptions Options() {
    sim::HarvestOptions o;
    o.image_width = o.image_height = 64;
    return o;
  }
  static std::vector<sim::EpisodeSpec> Specs(const sim::HarvestOptions& o) {
    std::vector<sim::EpisodeSpec> specs;
    for (int b = 0; b < 6; ++b) {
      for (double d : {0.45, 0.7, 0.95}) {
        for (double lateral : {-0.1, 0.0, 0.1}) {
          sim::EpisodeSpec s;
          s.episode_id = static_cast<int64_t>(specs.size()) + 1;
          s.scene_seed = 21;
          s.target_bunch = b;
          s.start = sim::StartAroundAxis(*world_, b, d, lateral, 0.03, 0.1, o);
          s.seed = 1000 + specs.size();
          specs.push_back(s);
        }
      }
    }
    return specs;
  }
  struct Run {
    sim::EpisodeLog log;
    ActiveViewpointEpisodeReport report;
  };
  static Run RunWrapped(const sim::EpisodeSpec& spec, const sim::HarvestOptions& o) {
    auto sink = std::make_shared<ActiveViewpointReportSink>();
    Run r;
    {
      auto policy = MakeActiveViewpointPolicy(sim::MakeReferencePolicy(sim::ReferencePolicy::kAlwaysApproach, o),
                                              ActiveViewpointOptions{}, o, sink);
      r.log = sim::RunEpisode(*world_, spec, o, policy.get(), "medium_leaf");
    }
    const auto reports = sink->Reports();
    EXPECT_EQ(reports.size(), 1u);
    if (!reports.empty()) r.report = reports.front();
    return r;
  }
  static sim::EpisodeLog RunPlain(const sim::EpisodeSpec& spec, const sim::HarvestOptions& o) {
    auto policy = sim::MakeReferencePolicy(sim::ReferencePolicy::kAlwaysApproach, o);
    return sim::RunEpisode(*world_, spec, o, policy.get(), "medium_leaf");
  }
  static void ExpectSameTicks(const sim::EpisodeLog& a, const sim::EpisodeLog& b) {
    ASSERT_EQ(a.ticks.size(), b.ticks.size());
    for (size_t i = 0; i < a.ticks.size(); ++i) {
      EXPECT_EQ(a.ticks[i].option, b.ticks[i].option) << i;
      EXPECT_EQ(a.ticks[i].action.option_probabilities, b.ticks[i].action.option_probabilities) << i;
      EXPECT_EQ(a.ticks[i].action.base_command, b.ticks[i].action.base_command) << i;
      EXPECT_EQ(a.ticks[i].action.arm_command, b.ticks[i].action.arm_command) << i;
      EXPECT_EQ(a.ticks[i].camera_world, b.ticks[i].camera_world) << i;
    }
    EXPECT_EQ(a.outcome.result, b.outcome.result);
    EXPECT_EQ(a.outcome.cycle_time_s, b.outcome.cycle_time_s);
  }
  static sim::Cultivar* cultivar_;
  static sim::HarvestWorld* world_;
};

sim::Cultivar* ActiveViewpointEpisodes::cultivar_ = nullptr;
sim::HarvestWorld* ActiveViewpointEpisodes::world_ = nullptr;

TEST_F(ActiveViewpointEpisodes, DefersToTheInnerPolicyWhereTheTargetIsVisible) {
  const sim::HarvestOptions o = Options();
  int compared = 0;
  for (const sim::EpisodeSpec& spec : Specs(o)) {
    // Ground truth only picks the starts worth trying (the cut zone seen at
    // the start); the wrapper must then never have found it occluded.
    const sim::EpisodeLog plain = RunPlain(spec, o);
    if (plain.start.visible_fraction < o.visible_fraction_min) continue;
    const Run wrapped = RunWrapped(spec, o);
    if (wrapped.report.occluded_observations > 0) continue;
    EXPECT_EQ(wrapped.report.handed_back, "never_occluded");
    EXPECT_TRUE(wrapped.report.decisions.empty());
    EXPECT_EQ(wrapped.log.policy, "active-viewpoint/always-approach");
    ExpectSameTicks(wrapped.log, plain);
    if (++compared == 4) break;
  }
  EXPECT_EQ(compared, 4);
}

TEST_F(ActiveViewpointEpisodes, SameEpisodeSameTrajectory) {
  const sim::HarvestOptions o = Options();
  for (const sim::EpisodeSpec& spec : Specs(o)) {
    const Run a = RunWrapped(spec, o);
    if (a.report.nbv_moves == 0) continue;
    const Run b = RunWrapped(spec, o);
    ExpectSameTicks(a.log, b.log);
    EXPECT_EQ(a.report.ToJson().dump(), b.report.ToJson().dump());
    // The move it made shows in the trajectory: a viewpoint option ran.
    const bool changed_view = std::any_of(a.log.ticks.begin(), a.log.ticks.end(), [](const auto& t) {
      return t.option == sim::HarvestOption::kReconfigureWrist || t.option == sim::HarvestOption::kReposition ||
             t.option == sim::HarvestOption::kBackOff;
    });
    EXPECT_TRUE(changed_view);
    return;
  }
  FAIL() << "no start made the planner move";
}

// The figure, not a threshold: success with and without the planner on the
// starts whose cut zone the simulator says is hidden, and on the others
// (ground truth splits the set; the policies never see it).
TEST_F(ActiveViewpointEpisodes, ClosedLoopOnOccludedStarts) {
  const sim::HarvestOptions o = Options();
  struct Tally {
    int n = 0, plain_success = 0, nbv_success = 0, plain_undamaged = 0, nbv_undamaged = 0, flagged = 0, moved = 0;
  };
  Tally hidden, visible;
  std::vector<ActiveViewpointEpisodeReport> reports;
  for (const sim::EpisodeSpec& spec : Specs(o)) {
    const sim::EpisodeLog plain = RunPlain(spec, o);
    const Run wrapped = RunWrapped(spec, o);
    Tally& t = plain.start.visible_fraction < o.visible_fraction_min ? hidden : visible;
    reports.push_back(wrapped.report);
    ++t.n;
    t.plain_success += plain.outcome.success;
    t.plain_undamaged += plain.outcome.undamaged;
    t.nbv_success += wrapped.log.outcome.success;
    t.nbv_undamaged += wrapped.log.outcome.undamaged;
    // The depth test at the first slow tick, against the truth at the start.
    t.flagged += !wrapped.report.decisions.empty() && wrapped.report.decisions.front().t_s == 0.0;
    t.moved += wrapped.report.nbv_moves > 0;
  }
  ASSERT_GT(hidden.n, 0);
  ASSERT_GT(visible.n, 0);
  RecordProperty("hidden_starts", hidden.n);
  RecordProperty("always_approach_success_hidden", hidden.plain_success);
  RecordProperty("active_viewpoint_success_hidden", hidden.nbv_success);
  for (const auto& [name, t] : {std::pair<const char*, const Tally&>{"hidden", hidden}, {"visible", visible}}) {
    std::printf(
        "%s starts %d (flagged at t=0 %d, moved %d): success always-approach %d, active-viewpoint %d; "
        "undamaged %d vs %d\n",
        name, t.n, t.flagged, t.moved, t.plain_success, t.nbv_success, t.plain_undamaged, t.nbv_undamaged);
  }
  std::printf("%s\n", ActiveViewpointRunText(reports).c_str());
  // The depth test sees most hidden starts and flags fewer visible ones (an
  // independent check of it against the simulator's visible fraction).
  EXPECT_GE(hidden.flagged, (hidden.n + 1) / 2);
  EXPECT_LT(static_cast<double>(visible.flagged) / visible.n, static_cast<double>(hidden.flagged) / hidden.n);
}

// Through the harvest command's library function, as `seereach harvest
// --policy active-viewpoint` runs it: the same bytes for any thread count,
// and the planner's report follows its schema.
TEST(ActiveViewpointRun, ByteIdenticalForAnyThreadCountAndTheReportValidates) {
  test_support::TempDir tmp;
  std::string episodes[2], reports[2];
  for (int k = 0; k < 2; ++k) {
    sim::HarvestRunOptions o;
    o.policy = "active-viewpoint";
    o.episodes = 6;
    o.seed = 3;
    o.num_threads = k == 0 ? 1 : 3;
    o.svg_episodes = 0;
    o.harvest.image_width = o.harvest.image_height = 48;
    o.harvest.bunches_per_scene = 3;
    o.out_dir = tmp.path() / ("run" + std::to_string(k));
    auto sink = std::make_shared<ActiveViewpointReportSink>();
    const sim::HarvestOptions h = o.harvest;
    o.policy_factory = [h, sink]() {
      return MakeActiveViewpointPolicy(sim::MakeReferencePolicy(sim::ReferencePolicy::kAlwaysApproach, h),
                                       ActiveViewpointOptions{}, h, sink);
    };
    sim::RunHarvest(o);
    episodes[k] = ReadFileBytes(o.out_dir / "episodes.jsonl");
    const auto r = sink->Reports();
    ASSERT_EQ(r.size(), 6u);
    for (size_t i = 0; i < r.size(); ++i) EXPECT_EQ(r[i].episode_id, static_cast<int64_t>(i) + 1);
    const Json j = ActiveViewpointRunJson(r, ActiveViewpointOptions{});
    EXPECT_NO_THROW(RequireJsonSchema(j, "active_viewpoint_report.schema.json", "active_viewpoint.json"));
    reports[k] = DumpJson(j);
  }
  EXPECT_EQ(episodes[0], episodes[1]);
  EXPECT_EQ(reports[0], reports[1]);
  EXPECT_NE(episodes[0].find("active-viewpoint/always-approach"), std::string::npos);
}

}  // namespace
}  // namespace seereach::planner
