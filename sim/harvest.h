#pragma once
// Closed-loop harvesting: one quadruped-with-arm episode at one target
// bunch of a generated row (docs/harvest.md).
//
// The world: a VineyardScene (sim/scene.h) whose bunch leaves sway
// (seeded sinusoids, amplitude from the cultivar's leaf radius), the rest
// static. Static objects are ray cast by a Renderer built once per scene;
// swaying leaves are flat (the leaf mesh is planar) and are intersected
// analytically at the episode's current time against a mask of the leaf
// outline, and drawn over the static render with the renderer's shading.
//
// The robot (all in world metres and radians):
//   base    the arm root on the ground plane: (x along the row, y away from
//           the row plane) and a heading; the root's height is the estimated
//           target's (a lift stage), so the line of sight starts level;
//   arm     extension e along the line of sight, e in [0, reach_limit],
//           and wrist angles (yaw about world z, pitch up) that turn the
//           camera about the estimated target T^ within a dexterity cone.
// With h the horizontal unit vector from T^ to the root and D their
// horizontal distance, the camera centre is
//     C = T^ + (D - e) (cos(p) Rz(y) h + sin(p) z),
// looking at T^. The camera never passes through an object (a leaf
// included): a motion is cut short an obstacle clearance before the first
// object on its way, and the time still passes (pushing costs time).
//
// Determinism: an episode is a function of (cultivar, scene seed, target,
// start state, policy, seed). Sway, the target estimate error, the depth
// noise and the blind-cut damage draw from their own Rng streams of the
// episode seed, so they are the same for every policy on the same episode.

#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/json.h"
#include "sim/approach_sign.h"
#include "sim/capture.h"
#include "sim/cultivar.h"
#include "sim/harvest_policy.h"
#include "sim/renderer.h"
#include "sim/scene.h"

namespace seereach::sim {

struct HarvestOptions {
  // Rates.
  double tick_hz = 10.0;  // control ticks (fast callback)
  double slow_hz = 2.0;   // fresh observations (slow callback)
  // Wrist camera (pinhole) and its sensor.
  int image_width = 96;
  int image_height = 96;
  double horizontal_fov_deg = 70.0;
  double depth_sigma_mm_at_1m = 2.0;  // as the capture's depth noise: sigma = this * z^2
  double depth_hole_rate = 0.01;
  // The robot's estimate of the target: truth plus N(0, sigma) per axis,
  // drawn once per episode (the reconstruction's cut-point error).
  double target_estimate_sigma_mm = 0.65;
  // Kinematics.
  double reach_limit_m = 0.6;          // arm extension limit
  double dexterity_cone_deg = 40.0;    // wrist angles: sqrt(yaw^2 + pitch^2) <= this
  double base_min_standoff_m = 0.35;   // the arm root's distance from the row plane, at least
  double closest_reach_m = 0.15;       // the closest camera-to-target distance (the cutter's length)
  double cut_reach_m = 0.25;           // a cut reaches the target from at most this camera distance
  double obstacle_clearance_m = 0.01;  // the camera stops this far before an obstacle
  double visible_fraction_min = 0.95;  // v_min: the cut zone counts as visible
  // Speeds of the options' motions.
  double approach_speed_mps = 0.25;
  double lean_speed_mps = 0.20;
  double lateral_speed_mps = 0.15;
  double backoff_speed_mps = 0.25;
  double yaw_rate_max_radps = 0.5;
  double wrist_rate_max_radps = 0.6;
  // Restoration time paid when an option is chosen after another one
  // (HarvestOption order); the cut's is its duration.
  std::array<double, kNumHarvestOptions> restoration_s = {0.6, 0.2, 0.8, 0.4, 0.2, 0.0, 0.0, 1.5};
  // Leaf sway (bunch leaves): in-plane translation amplitude as a fraction
  // of the leaf radius, tilt amplitude, and the range of periods.
  double sway_amplitude_fraction = 0.1;
  double sway_tilt_rad = 0.1;
  double sway_period_min_s = 1.5;
  double sway_period_max_s = 4.0;
  // Blind cut: damage with probability base + (1 - base) * hidden fraction;
  // a damaged bunch loses this fraction of berries at most.
  double blind_damage_probability_base = 0.2;
  double blind_damage_loss_max = 0.3;
  double max_episode_s = 40.0;
  // Latency charged in simulated time: fixed values (ms) when given, else
  // the measured compute time when charge_latency.
  bool charge_latency = false;
  std::optional<double> slow_latency_ms;
  std::optional<double> fast_latency_ms;
  // Sampled starts (when no start plan): camera distance to the target and
  // offsets across the bunch's nominal approach axis; initial arm extension.
  double start_distance_min_m = 0.3;
  double start_distance_max_m = 1.1;
  double start_lateral_max_m = 0.15;
  double start_height_max_m = 0.1;
  double start_extension_min_m = 0.05;
  double start_extension_max_m = 0.3;
  // Share of sampled starts placed inside the band (1 ± band_eps) d* of an
  // axis that has a lateral leaf (ground truth), the rest as above: the
  // boundary-focused strategy of the sample plans, for runs without a plan.
  double start_band_fraction = 0.0;
  // Episodes per scene: every bunch of a scene is the target this many times.
  int bunches_per_scene = 6;
  int episodes_per_bunch = 2;
  double band_eps = 0.1;          // in band: |d - d*| <= eps d*
  double expert_budget_s = 20.0;  // the expert skips when no plan succeeds within this
  // The expert's shorter approach stops this far inside the cut reach
  // before it cuts (the longer one goes to the closest reach). A learned
  // policy imitates the cut as a threshold on its distance: 3 cm cut its
  // out-of-reach cuts by two thirds but did not raise its success over
  // both cultivars (docs/trainer.md "Closed loop"), so 1 cm stays.
  double expert_cut_margin_m = 0.01;

  double tick_s() const { return 1.0 / tick_hz; }
  bool IsValid(std::string* error) const;
  Json ToJson() const;
};

// The wrist camera's pinhole model (image size and horizontal field of view
// of the options; principal point at the image centre).
Camera WristCamera(const HarvestOptions& options);

struct RobotState {
  double base_x_m = 0.0;
  double base_y_m = 0.0;
  double heading_rad = 0.0;
  double extension_m = 0.0;
  double wrist_yaw_rad = 0.0;
  double wrist_pitch_rad = 0.0;
};

// One scene's static part, built once and shared (read-only) by its episodes.
class HarvestWorld {
 public:
  HarvestWorld(const Cultivar& cultivar, const SceneOptions& scene_options);
  ~HarvestWorld();
  const VineyardScene& scene() const { return scene_; }
  const Renderer& static_renderer() const { return *static_renderer_; }
  double row_length_m() const { return scene_.summary.row_length_m; }
  // The leaf outline mask (unit leaf, object frame) and the bunch leaves.
  struct SwayLeafBase {
    int leaf_id = 0;
    int32_t instance_id = 0;
    Eigen::Vector3d centre_world;
    Eigen::Matrix3d axes;  // columns: in-plane x, in-plane y, normal (unit)
    double scale_m = 0.0;  // the mesh's object-frame unit in metres (the leaf radius)
    Eigen::Vector3f albedo;
  };
  const std::vector<SwayLeafBase>& sway_leaves() const { return sway_leaves_; }
  bool InsideLeafOutline(double x, double y) const;  // object-frame coordinates of the unit leaf

 private:
  VineyardScene scene_;
  std::unique_ptr<Renderer> static_renderer_;
  std::vector<SwayLeafBase> sway_leaves_;
  int mask_size_ = 0;
  std::vector<uint8_t> mask_;
};

// Where an episode starts: a camera centre (true world) for a target bunch.
struct StartState {
  Eigen::Vector3d camera_centre_world = Eigen::Vector3d::Zero();
  double extension_m = 0.1;
  double heading_offset_rad = 0.0;        // heading error of the base relative to facing the target
  std::optional<int64_t> plan_sample_id;  // when it comes from a start plan
};

// A start at camera distance `d_m` from bunch `bunch`'s cut point, offset
// across its nominal approach axis by `lateral_m` (horizontal) and
// `height_m`, with arm extension at least `extension_m` (more when the base
// would otherwise stand in the row).
StartState StartAroundAxis(const HarvestWorld& world, int bunch, double d_m, double lateral_m, double height_m,
                           double extension_m, const HarvestOptions& options);

// StartAroundAxis at a distance, offsets and extension drawn uniformly over
// the options' start ranges (four draws from `rng`).
StartState RandomStartAroundAxis(const HarvestWorld& world, int bunch, const HarvestOptions& options, Rng* rng);

struct EpisodeSpec {
  int64_t episode_id = 0;
  uint64_t scene_seed = 0;
  int target_bunch = 0;
  StartState start;
  uint64_t seed = 0;  // the episode's seed (sway, estimate error, noise, damage, policy)
};

enum class EpisodeResult { kSuccess, kBlindCut, kOutOfReachCut, kSkipped, kTimeout };
const char* EpisodeResultName(EpisodeResult result);

struct EpisodeOutcome {
  EpisodeResult result = EpisodeResult::kTimeout;
  bool success = false;
  bool undamaged = true;
  int berries_lost = 0;
  double berry_loss_fraction = 0.0;
  double cycle_time_s = 0.0;
  int num_options = 0;  // option switches taken (each pays its restoration)
  int num_ticks = 0;
  double cut_visible_fraction = 0.0;  // at the cut (0 when none)
  double cut_distance_m = 0.0;
};

// The smallest onset distance d* of the leaves that are lateral (criterion,
// leaves at rest) on the axis from bunch `bunch`'s cut point along
// `direction` (towards the camera); none when no leaf is lateral there.
std::optional<double> LateralOnsetDistance(const HarvestWorld& world, int bunch, const Eigen::Vector3d& direction);

// What the start state is, for splitting results.
struct StartClass {
  double d_m = 0.0;
  std::optional<double> d_star_m;  // LateralOnsetDistance on the start's axis
  bool in_band = false;
  int s_phys = 0;
  double visible_fraction = 0.0;
  ApproachSignResult sign;
};

// The option an action runs: the most probable one, the first of equals;
// NaN never wins and an action with no number runs pause.
HarvestOption ChosenOption(const Action& action);

// The simulator state of one episode; copyable, so the expert can roll
// copies forward (HarvestLookahead).
class HarvestEpisodeSim {
 public:
  // Throws InputError (field "start") for an impossible start.
  HarvestEpisodeSim(const HarvestWorld& world, const EpisodeSpec& spec, const HarvestOptions& options);

  struct TickRecord {
    double t_s = 0.0;
    HarvestOption option = HarvestOption::kPause;
    Action action;
    bool restoring = false;
    bool contact = false;  // the motion was stopped by an obstacle
    RobotState state;      // after the tick
    Eigen::Vector3d camera_world = Eigen::Vector3d::Zero();
  };

  // One control tick with `action`; returns false once the episode ended
  // (the tick that ends it still returns true and is recorded).
  bool Step(const Action& action, TickRecord* record);
  bool ended() const { return ended_; }
  const EpisodeOutcome& outcome() const { return outcome_; }
  double time_s() const { return t_; }
  const RobotState& state() const { return state_; }
  Eigen::Vector3d CameraCentre() const { return CameraCentreOf(state_); }
  Eigen::Vector3d CameraCentreOf(const RobotState& state) const;
  const Eigen::Vector3d& target_world() const { return target_; }
  const Eigen::Vector3d& target_estimate_world() const { return target_estimate_; }
  Proprioception Proprio() const;
  // The cut zone's visible fraction and s_phys now (leaves frozen at now).
  double VisibleFraction() const;
  ApproachSignResult PhysicalSign() const;
  StartClass Classify() const;
  // The wrist camera's observation now; `index` picks its noise stream.
  Observation Observe(int index) const;
  Pose CameraPose() const;
  const HarvestWorld& world() const { return *world_; }
  const HarvestOptions& options() const { return *options_; }
  const EpisodeSpec& spec() const { return *spec_; }
  std::string Instruction() const;

 private:
  friend class HarvestOccluder;
  void Finish(EpisodeResult result, double end_time_s);
  void DoCut();

  const HarvestWorld* world_;
  const EpisodeSpec* spec_;
  const HarvestOptions* options_;
  Eigen::Vector3d target_;
  Eigen::Vector3d target_estimate_;
  std::vector<int32_t> target_ids_;
  struct SwayParams {
    double w[3], phase[3];
  };
  std::vector<SwayParams> sway_;
  RobotState state_;
  double t_ = 0.0;
  HarvestOption mode_ = HarvestOption::kPause;
  double mode_elapsed_s_ = 0.0;
  double restore_left_s_ = 0.0;
  bool ended_ = false;
  EpisodeOutcome outcome_;
};

// Ground-truth lookahead for the reference policies: rolls a copy of the
// episode forward with a given controller, from the current tick.
class HarvestLookahead {
 public:
  explicit HarvestLookahead(const HarvestEpisodeSim& sim) : sim_(sim) {}
  const HarvestEpisodeSim& sim() const { return sim_; }
  // Runs `controller` (proprioception -> action) on a copy until the episode
  // ends or `horizon_s` passes; returns the copy's outcome (result
  // kTimeout when the horizon was reached).
  EpisodeOutcome Rollout(const std::function<Action(const Proprioception&)>& controller, double horizon_s,
                         double delay_s) const;

 private:
  const HarvestEpisodeSim& sim_;
};

// ---- Plans: option sequences with goals, followed by a controller --------

struct PlanStep {
  HarvestOption option = HarvestOption::kPause;
  double goal = 0.0;        // approach/lean/back off: camera distance; reposition: base x; pause: seconds
  double goal2 = 0.0;       // reconfigure wrist: (yaw = goal, pitch = goal2)
  bool lean_first = false;  // approach/lean: use the arm before the base
};

std::string PlanToString(const std::vector<PlanStep>& plan);

// Turns a plan into actions from proprioception alone: drives each step to
// its goal at full speed and moves on when it is reached or the motion
// stalls (an obstacle, a limit).
class PlanFollower {
 public:
  PlanFollower() = default;
  PlanFollower(std::vector<PlanStep> plan, const HarvestOptions& options);
  Action Next(const Proprioception& p);
  bool done() const { return index_ >= plan_.size(); }
  size_t index() const { return index_; }
  const std::vector<PlanStep>& plan() const { return plan_; }
  const PlanStep* current() const { return done() ? nullptr : &plan_[index_]; }

 private:
  std::vector<PlanStep> plan_;
  HarvestOptions o_;
  size_t index_ = 0;
  bool base_stalled_ = false;
  int stall_ticks_ = 0;
  double pause_start_s_ = 0.0;
  std::optional<Proprioception> last_;
};

// ---- Reference policies --------------------------------------------------

enum class ReferencePolicy { kAlwaysApproach, kRandom, kExpert, kOracleSign };
const char* ReferencePolicyName(ReferencePolicy policy);
std::optional<ReferencePolicy> ReferencePolicyFromName(const std::string& name);
std::unique_ptr<HarvestPolicy> MakeReferencePolicy(ReferencePolicy policy, const HarvestOptions& options);
// The expert that searches again at every slow call from the state the
// robot is in, keeping its follower when the rest of its plan is found
// again. Its actions label the states another policy drives the robot to
// (the dataset's `rollout` episodes, DAgger-style).
std::unique_ptr<HarvestPolicy> MakeReplanningExpert(const HarvestOptions& options);

// The expert's search (exposed for tests): the fastest successful plan from
// the lookahead's state within options.expert_budget_s, or {skip}.
struct ExpertPlan {
  std::vector<PlanStep> plan;
  EpisodeOutcome predicted;
  int candidates_rolled_out = 0;
  bool direct = false;  // the plan has no viewpoint change (no reposition, wrist or back off)
};
ExpertPlan PlanExpert(const HarvestLookahead& lookahead, const HarvestOptions& options, double delay_s);
// The always-approach plan: approach (base first) to the closest reach, cut.
std::vector<PlanStep> AlwaysApproachPlan(const HarvestOptions& options);

// ---- Episodes, logs and the command's library function --------------------

struct SlowTickRecord {
  double t_s = 0.0;
  double result_ready_s = 0.0;
  double latency_s = 0.0;
  ApproachSignResult sign;
  double d_m = 0.0;
};

struct EpisodeLog {
  EpisodeSpec spec;
  std::string cultivar;
  std::string policy;
  int32_t target_bunch_instance_id = 0;
  std::string instruction;
  StartClass start;
  RobotState start_state;
  EpisodeOutcome outcome;
  std::vector<HarvestEpisodeSim::TickRecord> ticks;
  std::vector<SlowTickRecord> slow_ticks;
  Eigen::Vector3d target_world = Eigen::Vector3d::Zero();
  double fast_latency_s = 0.0;
  double tick_s = 0.1;
};

// Runs one episode of `policy`.
EpisodeLog RunEpisode(const HarvestWorld& world, const EpisodeSpec& spec, const HarvestOptions& options,
                      HarvestPolicy* policy, const std::string& cultivar_name);

// One log line (schemas/harvest_episode.schema.json).
Json EpisodeLogToJson(const EpisodeLog& log);

// Trajectory picture of one episode: top view of the camera and base path
// with the leaves near the target, and the cut zone's visibility over time.
std::string EpisodeSvg(const EpisodeLog& log, const HarvestWorld& world, const HarvestOptions& options);

struct HarvestRunOptions {
  std::string policy = "expert";
  // A policy not built in (an exported model) is made by this factory.
  std::function<std::unique_ptr<HarvestPolicy>()> policy_factory;
  int episodes = 100;
  uint64_t seed = 0;
  int num_threads = 1;
  std::filesystem::path out_dir;
  bool overwrite = false;
  std::string cultivar = "medium_leaf";
  bool cultivar_given = false;  // a start plan then must be of this cultivar
  std::filesystem::path start_plan;
  int svg_episodes = 1;  // trajectory pictures of the first this many episodes
  HarvestOptions harvest;

  bool IsValid(std::string* error) const;
};

struct HarvestRunSummary {
  int episodes = 0;
  double success_rate = 0, undamaged_rate = 0, mean_cycle_time_s = 0;
  int64_t ticks = 0;
  double total_time_s = 0;
  std::filesystem::path out_dir;
  Json summary;
  std::string ToText() const;
};

// The command: episodes, DIR/episodes.jsonl, DIR/summary.json,
// DIR/trajectories/*.svg; the directory appears atomically. Throws
// UsageError for bad options, InputError for a bad start plan or an
// impossible start (nothing written).
HarvestRunSummary RunHarvest(const HarvestRunOptions& options);

// The summary of a set of episode logs (schemas/harvest_summary.schema.json).
Json SummarizeEpisodes(const std::vector<EpisodeLog>& logs, const HarvestRunOptions& options);

}  // namespace seereach::sim
