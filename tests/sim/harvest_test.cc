// The closed-loop harvest simulator: the physical sign against the disk
// criterion, cut semantics, the no-pass-through rule against an
// independent full-scene renderer, the expert against always-approach on
// the same episodes, s_phys at the start against the rollouts, and
// byte-identical output for any thread count.

#include <cmath>
#include <filesystem>
#include <map>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/json.h"
#include "core/sha256.h"
#include "labeling/criterion.h"
#include "labeling/disk_raycast.h"
#include "sim/approach_sign.h"
#include "sim/harvest.h"
#include "sim/renderer.h"
#include "tests/support/temp_dir.h"

namespace seereach::sim {
namespace {

// A flat disk of radius 1 in its xy plane (a triangle fan).
std::shared_ptr<const TriangleMesh> UnitDisk(int segments = 96) {
  auto mesh = std::make_shared<TriangleMesh>();
  mesh->vertices.push_back(Eigen::Vector3f::Zero());
  for (int k = 0; k < segments; ++k) {
    const double phi = 2.0 * M_PI * k / segments;
    mesh->vertices.emplace_back(static_cast<float>(std::cos(phi)), static_cast<float>(std::sin(phi)), 0.0f);
  }
  for (int k = 0; k < segments; ++k) mesh->triangles.emplace_back(0, 1 + k, 1 + (k + 1) % segments);
  return mesh;
}

// Target at the origin, approached along +y (camera at y = -d); one leaf
// disk facing the camera at distance L from the target and offset dx.
struct OneLeaf {
  std::unique_ptr<Renderer> renderer;
  explicit OneLeaf(double L, double dx, double r_leaf) {
    RenderScene scene;
    RenderObject leaf;
    leaf.mesh = UnitDisk();
    leaf.instance_id = 5;
    leaf.world_from_object = Eigen::Translation3d(dx, -L, 0.0) * Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()) *
                             Eigen::Scaling(r_leaf);
    scene.objects.push_back(leaf);
    renderer = std::make_unique<Renderer>(scene);
  }
};

constexpr double kTargetRadius = 0.012;

ApproachSignResult SignAt(const OneLeaf& s, double d) {
  const RendererOccluder occ(*s.renderer);
  const int32_t own[1] = {1};
  return PhysicalApproachSign(occ, Eigen::Vector3d(0, -d, 0), Eigen::Vector3d::Zero(), kTargetRadius, own);
}

TEST(ApproachSign, LateralLeafClearsBelowTheOnsetDistance) {
  const double L = 0.2, r_leaf = 0.08, dx = 0.085;  // lateral: r_L < dx < r_L + r_B
  double d_star = 0;
  ASSERT_TRUE(OnsetDistance(L, dx, kTargetRadius, r_leaf, &d_star));
  const OneLeaf scene(L, dx, r_leaf);
  const ApproachSignResult r = SignAt(scene, 1.0);
  EXPECT_EQ(r.sign, +1);
  EXPECT_LT(r.visible_fraction_now, 0.95);
  ASSERT_TRUE(r.clear_distance_m.has_value());
  EXPECT_FALSE(r.stopped_by_obstacle);
  // v_min = 0.95 counts a target with at most 5 % hidden as visible: the
  // closed-form shadow overlap (labeling/disk_raycast.h) is small where the
  // cast first sees it and larger one step before.
  DiskScene disk;
  disk.normal_world = Eigen::Vector3d::UnitY();
  disk.target_radius_m = kTargetRadius;
  disk.leaf_center_world = Eigen::Vector3d(dx, -L, 0.0);
  disk.leaf_radius_m = r_leaf;
  const double clear = *r.clear_distance_m;
  EXPECT_LE(ShadowOverlapFraction(disk, clear), 0.08);
  EXPECT_GT(ShadowOverlapFraction(disk, clear + 0.02), 0.01);
  EXPECT_GE(clear, d_star - 0.02 - 1e-9);  // fully clear at d*: found within one step
  EXPECT_LT(clear, 1.2 * d_star);
}

TEST(ApproachSign, NearAxisLeafStopsTheApproachAndHurts) {
  const double L = 0.3, r_leaf = 0.08;
  const OneLeaf scene(L, 0.02, r_leaf);
  const ApproachSignResult r = SignAt(scene, 0.9);
  EXPECT_EQ(r.sign, -1);
  EXPECT_TRUE(r.stopped_by_obstacle);
  // The camera stops at the leaf's plane plus the clearance.
  EXPECT_NEAR(r.closest_admissible_m, L + 0.01, 1e-3);
}

TEST(ApproachSign, DistantLeafIsNeutral) {
  const OneLeaf scene(0.2, 0.3, 0.08);
  const ApproachSignResult r = SignAt(scene, 0.8);
  EXPECT_EQ(r.sign, 0);
  EXPECT_DOUBLE_EQ(r.visible_fraction_now, 1.0);
}

// ---- Episodes ---------------------------------------------------------------

class HarvestEpisodes : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    cultivar_ = new Cultivar(LoadCultivar("medium_leaf"));
    SceneOptions so;
    so.num_bunches = 6;
    so.seed = 21;
    world_ = new HarvestWorld(*cultivar_, so);
  }
  static void TearDownTestSuite() {
    delete world_;
    delete cultivar_;
  }

  // Deterministic starts around every bunch.
  static std::vector<EpisodeSpec> Specs(const HarvestOptions& o) {
    std::vector<EpisodeSpec> specs;
    for (int b = 0; b < 6; ++b) {
      for (double d : {0.45, 0.7, 0.95}) {
        for (double lateral : {-0.1, 0.0, 0.1}) {
          EpisodeSpec s;
          s.episode_id = static_cast<int64_t>(specs.size()) + 1;
          s.scene_seed = 21;
          s.target_bunch = b;
          s.start = StartAroundAxis(*world_, b, d, lateral, 0.03, 0.1, o);
          s.seed = 1000 + specs.size();
          specs.push_back(s);
        }
      }
    }
    return specs;
  }

  static HarvestOptions Still() {
    HarvestOptions o;
    o.sway_amplitude_fraction = 0.0;
    o.sway_tilt_rad = 0.0;
    o.target_estimate_sigma_mm = 0.0;
    o.image_width = o.image_height = 32;
    return o;
  }

  static EpisodeLog Run(const EpisodeSpec& spec, ReferencePolicy p, const HarvestOptions& o) {
    auto policy = MakeReferencePolicy(p, o);
    return RunEpisode(*world_, spec, o, policy.get(), "medium_leaf");
  }

  static Cultivar* cultivar_;
  static HarvestWorld* world_;
};

Cultivar* HarvestEpisodes::cultivar_ = nullptr;
HarvestWorld* HarvestEpisodes::world_ = nullptr;

Action OneHot(HarvestOption o) {
  Action a;
  a.option_probabilities[static_cast<int>(o)] = 1.0;
  a.base_command = {0.25, 0.1, 0.0};
  a.arm_command = {0.2, 0.3, 0.3};
  return a;
}

TEST_F(HarvestEpisodes, ACutIsIrreversible) {
  const HarvestOptions o;
  const EpisodeSpec spec = Specs(o)[4];
  HarvestEpisodeSim sim(*world_, spec, o);
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(sim.Step(OneHot(HarvestOption::kApproach), nullptr));
  ASSERT_TRUE(sim.Step(OneHot(HarvestOption::kCut), nullptr));
  ASSERT_TRUE(sim.ended());
  const EpisodeOutcome after_cut = sim.outcome();
  const RobotState state = sim.state();
  const double t = sim.time_s();
  for (HarvestOption op : {HarvestOption::kApproach, HarvestOption::kBackOff, HarvestOption::kCut, HarvestOption::kSkip,
                           HarvestOption::kReconfigureWrist}) {
    EXPECT_FALSE(sim.Step(OneHot(op), nullptr));
  }
  EXPECT_EQ(sim.outcome().result, after_cut.result);
  EXPECT_EQ(sim.outcome().success, after_cut.success);
  EXPECT_EQ(sim.outcome().cycle_time_s, after_cut.cycle_time_s);
  EXPECT_EQ(sim.state().extension_m, state.extension_m);
  EXPECT_EQ(sim.state().base_x_m, state.base_x_m);
  EXPECT_EQ(sim.time_s(), t);
  // The cut takes its stated duration.
  EXPECT_DOUBLE_EQ(after_cut.cycle_time_s, 0.5 + o.restoration_s[static_cast<int>(HarvestOption::kCut)]);
}

TEST_F(HarvestEpisodes, ABlindCutIsNeverASuccess) {
  const HarvestOptions o = Still();
  int blind = 0, success = 0;
  for (const EpisodeSpec& spec : Specs(o)) {
    // Cut at once, from wherever the episode starts (out of reach: a miss),
    // and after the always-approach run.
    for (bool approach_first : {false, true}) {
      HarvestEpisodeSim sim(*world_, spec, o);
      if (approach_first) {
        PlanFollower f({PlanStep{HarvestOption::kApproach, o.closest_reach_m}}, o);
        while (!f.done() && !sim.ended()) sim.Step(f.Next(sim.Proprio()), nullptr);
      }
      const double visible = sim.VisibleFraction();
      const double distance = (sim.CameraCentre() - sim.target_world()).norm();
      sim.Step(OneHot(HarvestOption::kCut), nullptr);
      const EpisodeOutcome& out = sim.outcome();
      EXPECT_EQ(out.success, visible >= o.visible_fraction_min && distance <= o.cut_reach_m);
      if (visible < o.visible_fraction_min && distance <= o.cut_reach_m) {
        ++blind;
        EXPECT_EQ(out.result, EpisodeResult::kBlindCut);
        EXPECT_FALSE(out.success);
        EXPECT_EQ(out.undamaged, out.berries_lost == 0);
      }
      success += out.success;
    }
  }
  EXPECT_GT(blind, 3);
  EXPECT_GT(success, 3);
}

TEST_F(HarvestEpisodes, TheCameraNeverPassesThroughAnObject) {
  // Leaves still, so a renderer of the whole scene (leaves included) is an
  // independent judge of every camera motion.
  const HarvestOptions o = Still();
  const Renderer full(world_->scene().render);
  int stopped = 0;
  for (const EpisodeSpec& spec : Specs(o)) {
    for (ReferencePolicy p : {ReferencePolicy::kAlwaysApproach, ReferencePolicy::kRandom}) {
      const EpisodeLog log = Run(spec, p, o);
      Eigen::Vector3d prev = log.spec.start.camera_centre_world;
      for (const auto& t : log.ticks) {
        const Eigen::Vector3d next[1] = {t.camera_world};
        if ((next[0] - prev).norm() > 1e-9) {
          EXPECT_EQ(full.SegmentsOccluded(prev, next, {}, 0.0)[0], 0)
              << "episode " << spec.episode_id << " t " << t.t_s;
        }
        prev = t.camera_world;
      }
      if (p == ReferencePolicy::kAlwaysApproach && log.start.sign.stopped_by_obstacle) {
        ++stopped;
        // Always-approach ends in front of the obstacle, not past it.
        EXPECT_GE(log.outcome.cut_distance_m, log.start.sign.closest_admissible_m - 2e-3);
        EXPECT_TRUE(std::any_of(log.ticks.begin(), log.ticks.end(), [](const auto& t) { return t.contact; }));
      }
    }
  }
  EXPECT_GT(stopped, 0);
}

TEST_F(HarvestEpisodes, ExpertNeverDoesWorseThanAlwaysApproach) {
  const HarvestOptions o;  // with sway and the target estimate error
  int better = 0;
  for (const EpisodeSpec& spec : Specs(o)) {
    const EpisodeLog aa = Run(spec, ReferencePolicy::kAlwaysApproach, o);
    const EpisodeLog ex = Run(spec, ReferencePolicy::kExpert, o);
    EXPECT_GE(ex.outcome.success, aa.outcome.success) << spec.episode_id;
    EXPECT_GE(ex.outcome.undamaged, aa.outcome.undamaged) << spec.episode_id;
    if (aa.outcome.success) {
      EXPECT_LE(ex.outcome.cycle_time_s, aa.outcome.cycle_time_s + 1e-9) << spec.episode_id;
    }
    better += ex.outcome.success && !aa.outcome.success;
  }
  EXPECT_GT(better, 0);
}

// Searching again at every slow tick from where it is, the expert still
// harvests every episode its one-shot plan harvests: on its own path the
// search finds the rest of its plan again (and keeps its follower), or a
// plan as good.
TEST_F(HarvestEpisodes, TheReplanningExpertHarvestsWhatTheExpertHarvests) {
  const HarvestOptions o;  // with sway and the target estimate error
  int harvested = 0;
  for (const EpisodeSpec& spec : Specs(o)) {
    const EpisodeLog ex = Run(spec, ReferencePolicy::kExpert, o);
    auto replanning = MakeReplanningExpert(o);
    EXPECT_EQ(replanning->Name(), "replanning-expert");
    const EpisodeLog re = RunEpisode(*world_, spec, o, replanning.get(), "medium_leaf");
    EXPECT_GE(re.outcome.success, ex.outcome.success) << spec.episode_id;
    harvested += re.outcome.success;
  }
  EXPECT_GT(harvested, 0);
}

// The expert cuts from at most the cut reach less its margin (where its
// shorter approach ends), never from the reach's edge.
TEST_F(HarvestEpisodes, TheExpertCutsFromInsideItsMargin) {
  for (double margin : {0.01, 0.03}) {
    HarvestOptions o = Still();
    o.expert_cut_margin_m = margin;
    int at_margin = 0;
    for (const EpisodeSpec& spec : Specs(o)) {
      const EpisodeLog ex = Run(spec, ReferencePolicy::kExpert, o);
      if (!ex.outcome.success) continue;
      const double d = ex.outcome.cut_distance_m;
      EXPECT_LE(d, o.cut_reach_m - margin + 2e-3) << "margin " << margin << " episode " << spec.episode_id;
      at_margin += std::abs(d - (o.cut_reach_m - margin)) < 2e-3;
    }
    EXPECT_GT(at_margin, 0) << "margin " << margin;
  }
  HarvestOptions bad;
  bad.expert_cut_margin_m = bad.cut_reach_m - bad.closest_reach_m + 0.01;
  std::string error;
  EXPECT_FALSE(bad.IsValid(&error));
  EXPECT_NE(error.find("expert_cut_margin_m"), std::string::npos) << error;
}

TEST_F(HarvestEpisodes, TheStartSignAgreesWithTheRollouts) {
  // Leaves still and the target known exactly: s_phys is then exactly what
  // approaching does.
  const HarvestOptions o = Still();
  std::map<int, int> count;
  int escapes = 0;
  for (const EpisodeSpec& spec : Specs(o)) {
    const EpisodeLog aa = Run(spec, ReferencePolicy::kAlwaysApproach, o);
    HarvestEpisodeSim sim(*world_, spec, o);
    const ExpertPlan plan = PlanExpert(HarvestLookahead(sim), o, 0.0);
    const int s = aa.start.s_phys;
    ++count[s];
    if (s >= 0) {
      // Helps (a lateral leaf clears on approach) or nothing in the way:
      // approaching then cutting succeeds, and the expert needs no new view.
      EXPECT_TRUE(aa.outcome.success) << spec.episode_id << " s " << s;
      EXPECT_TRUE(plan.direct) << spec.episode_id << ": " << PlanToString(plan.plan);
    } else {
      // Hurts: approaching never clears; whatever succeeds changes the view.
      EXPECT_FALSE(aa.outcome.success) << spec.episode_id;
      if (plan.predicted.success) {
        EXPECT_FALSE(plan.direct) << spec.episode_id << ": " << PlanToString(plan.plan);
        ++escapes;
      } else {
        EXPECT_EQ(plan.plan.front().option, HarvestOption::kSkip);
      }
    }
    // The expert's prediction is what its episode does.
    const EpisodeLog ex = Run(spec, ReferencePolicy::kExpert, o);
    EXPECT_EQ(ex.outcome.success, plan.predicted.success) << spec.episode_id;
    EXPECT_DOUBLE_EQ(ex.outcome.cycle_time_s, plan.predicted.cycle_time_s) << spec.episode_id;
  }
  EXPECT_GT(count[+1], 0);
  EXPECT_GT(count[-1], 0);
  EXPECT_GT(count[0], 0);
  EXPECT_GT(escapes, 0);
}

TEST_F(HarvestEpisodes, TheSignGatedRuleNeverCutsBlindOnStillLeaves) {
  // With still leaves the true sign is exact, so the rule cuts only where
  // it sees the cut zone and escapes the starts where approaching hurts.
  const HarvestOptions o = Still();
  int hurts = 0, recovered = 0;
  for (const EpisodeSpec& spec : Specs(o)) {
    const EpisodeLog oracle = Run(spec, ReferencePolicy::kOracleSign, o);
    EXPECT_NE(oracle.outcome.result, EpisodeResult::kBlindCut) << spec.episode_id;
    EXPECT_TRUE(oracle.outcome.undamaged) << spec.episode_id;
    if (oracle.start.s_phys >= 0) {
      EXPECT_TRUE(oracle.outcome.success) << spec.episode_id;
    }
    if (oracle.start.s_phys < 0) {
      ++hurts;
      recovered += oracle.outcome.success;
      const bool changed_view = std::any_of(oracle.ticks.begin(), oracle.ticks.end(), [](const auto& t) {
        return t.option == HarvestOption::kReconfigureWrist || t.option == HarvestOption::kReposition;
      });
      EXPECT_TRUE(changed_view) << spec.episode_id;
    }
  }
  EXPECT_GT(hurts, 0);
  EXPECT_GT(recovered, 0);
}

TEST_F(HarvestEpisodes, ObservationsCarryNoGroundTruthAndFollowTheLayout) {
  HarvestOptions o;
  o.image_width = 48;
  o.image_height = 40;
  const EpisodeSpec spec = Specs(o)[1];
  HarvestEpisodeSim sim(*world_, spec, o);
  const Observation a = sim.Observe(0), b = sim.Observe(0), c = sim.Observe(1);
  EXPECT_EQ(a.rgb.size(), 48u * 40u * 3u);
  EXPECT_EQ(a.depth_mm.size(), 48u * 40u);
  EXPECT_EQ(a.rgb, b.rgb);
  EXPECT_EQ(a.depth_mm, b.depth_mm);
  EXPECT_NE(a.depth_mm, c.depth_mm);  // a fresh noise draw
  // The robot's estimate, not the truth.
  EXPECT_NE(a.proprio.target_estimate_m[0], sim.target_world().x());
  const auto& vocabulary = HarvestVocabulary();
  ASSERT_GE(a.instruction_tokens.size(), 3u);
  EXPECT_EQ(vocabulary[a.instruction_tokens.front()], "<bos>");
  EXPECT_EQ(vocabulary[a.instruction_tokens.back()], "<eos>");
  for (int32_t t : a.instruction_tokens) EXPECT_NE(vocabulary[t], "<unk>") << sim.Instruction();
  // Depth at the image centre: the camera looks at the estimated target.
  const int centre = (20 * 48 + 24);
  const double d_est = a.proprio.camera_to_target_estimate_m;
  if (a.depth_mm[centre] > 0) {
    EXPECT_LE(a.depth_mm[centre] * 1e-3, d_est + 0.1);
  }
}

// A run of `episodes` episodes of `policy` at 32x32 pixels into `out_dir`,
// without trajectory pictures.
HarvestRunOptions SmallRun(const std::string& policy, int episodes, const std::filesystem::path& out_dir) {
  HarvestRunOptions o;
  o.policy = policy;
  o.episodes = episodes;
  o.svg_episodes = 0;
  o.harvest.image_width = o.harvest.image_height = 32;
  o.out_dir = out_dir;
  return o;
}

TEST(HarvestRun, ByteIdenticalForAnyThreadCount) {
  test_support::TempDir tmp;
  std::string bytes[2][3];
  for (int k = 0; k < 2; ++k) {
    HarvestRunOptions o = SmallRun("expert", 8, tmp.path() / ("run" + std::to_string(k)));
    o.seed = 5;
    o.num_threads = k == 0 ? 1 : 3;
    o.svg_episodes = 2;
    o.harvest.bunches_per_scene = 2;
    RunHarvest(o);
    bytes[k][0] = ReadFileBytes(o.out_dir / "episodes.jsonl");
    bytes[k][1] = ReadFileBytes(o.out_dir / "summary.json");
    bytes[k][2] = ReadFileBytes(o.out_dir / "trajectories" / "episode_000002.svg");
  }
  for (int f = 0; f < 3; ++f) EXPECT_EQ(bytes[0][f], bytes[1][f]) << f;
  // Every line validates (RunHarvest checks too); the summary counts them.
  const Json summary = Json::parse(bytes[0][1]);
  EXPECT_EQ(summary["episodes"], 8);
  EXPECT_EQ(summary["overall"]["episodes"], 8);
  int n = 0;
  for (const char* s : {"plus1", "minus1", "zero"}) n += summary["by_start_sign"][s]["episodes"].get<int>();
  EXPECT_EQ(n, 8);
}

// A seed names the same episodes on every compiler and platform, as it
// names the same capture (Capture.ASeedGivesTheSameCaptureOnEveryCompiler
// says why this needs one draw per statement). The digest is that of GCC
// 12's build; a change to the harvest simulator that means to change its
// episodes updates it.
TEST(HarvestRun, ASeedGivesTheSameEpisodesOnEveryCompiler) {
  test_support::TempDir tmp;
  HarvestRunOptions o = SmallRun("expert", 6, tmp.path() / "run");
  o.seed = 9;
  o.harvest.bunches_per_scene = 2;
  RunHarvest(o);
  EXPECT_EQ(Sha256OfFile(o.out_dir / "episodes.jsonl"),
            "4288a5d6217691ca1617350d68dd4c2aafaafdd8c51b1ea5a58c61b622650289");
}

TEST(HarvestRun, FixedLatencyDelaysTheFirstAction) {
  test_support::TempDir tmp;
  HarvestRunOptions o = SmallRun("always-approach", 1, tmp.path() / "lat");
  o.harvest.slow_latency_ms = 600.0;
  RunHarvest(o);
  std::string line = ReadFileBytes(o.out_dir / "episodes.jsonl");
  const Json j = Json::parse(line);
  // Ticks before the first slow result (0.6 s) pause; the slow ticks come
  // no faster than their latency allows.
  for (const Json& t : j["ticks"]) {
    if (t["t_s"].get<double>() < 0.6 - 1e-9) {
      EXPECT_EQ(t["option"], "pause");
    }
  }
  EXPECT_EQ(j["ticks"][6]["option"], "approach");
  const Json& slow = j["slow_ticks"];
  for (size_t i = 1; i < slow.size(); ++i) {
    EXPECT_GE(slow[i]["t_s"].get<double>() - slow[i - 1]["t_s"].get<double>(), 0.6 - 1e-9);
    EXPECT_DOUBLE_EQ(slow[i]["latency_s"].get<double>(), 0.6);
  }
}

}  // namespace
}  // namespace seereach::sim
