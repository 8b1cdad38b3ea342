#pragma once
// The active-viewpoint baseline (docs/planner.md): a standard policy plus a
// volumetric next-best-view planner. It stands in for ActiveVLA's role in
// the experiments (an agent that moves its camera to see an occluded
// target); it is not the published model.
//
// Every slow observation's depth is fused into an OctoMap occupancy tree,
// with the camera pose the robot knows from its own kinematics and its
// target estimate (proprioception), never the simulator's truth. When the
// depth readings over the estimated target's image disk are much closer
// than the target, the target is occluded; the planner then scores wrist
// turns within the dexterity cone, base side steps along the row and back
// offs by information gain — the number of unknown voxels of the target
// region reached by rays cast from the candidate through the tree,
// occupied voxels stopping them — minus a movement cost, executes the best
// one with the simulator's options through a PlanFollower, and hands
// control back to the inner policy once the target is unoccluded, no move
// is worth its cost, or the move budget is spent.

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/json.h"
#include "core/session.h"
#include "sim/harvest.h"
#include "sim/harvest_policy.h"

namespace seereach::planner {

struct ActiveViewpointOptions {
  // Occupancy map: voxel edge, and the range up to which a depth reading
  // is fused (farther readings carve free space up to this range only).
  double voxel_size_m = 0.02;
  double integration_max_range_m = 1.5;
  int integration_pixel_stride = 1;
  // Target region: voxels whose centre is within this radius of the
  // estimated target count towards the information gain.
  double target_region_radius_m = 0.06;
  // Occlusion test on the depth image: the estimated target's image disk
  // (this radius at the target's depth, at least one pixel) is occluded
  // when at least occlusion_fraction_min of its readings are closer than
  // the target's depth minus occlusion_margin_m.
  double occlusion_radius_m = 0.015;
  double occlusion_margin_m = 0.03;
  double occlusion_fraction_min = 0.05;
  // Candidates: wrist angles at these offsets from the current ones (kept
  // when inside the dexterity cone), base positions along the row at these
  // offsets (world x), and back offs by these camera distances.
  std::vector<double> wrist_yaw_offsets_rad = {-0.6, -0.4, -0.2, 0.0, 0.2, 0.4, 0.6};
  std::vector<double> wrist_pitch_offsets_rad = {-0.4, -0.2, 0.0, 0.2, 0.4};
  std::vector<double> base_offsets_m = {-0.3, -0.2, -0.1, 0.1, 0.2, 0.3};
  std::vector<double> back_off_offsets_m = {0.15};
  // Gain rays: a rays_per_axis x rays_per_axis grid over the target
  // region's angular extent, each cast up to ray_max_range_m.
  int rays_per_axis = 16;
  double ray_max_range_m = 1.5;
  // Movement cost in voxels: per metre of camera travel, per radian of
  // wrist rotation, per second of the option's restoration time.
  double cost_per_m = 20.0;
  double cost_per_rad = 5.0;
  double cost_per_s = 5.0;
  // A move is made only when its gain minus cost beats staying by more
  // than this many voxels.
  double min_utility_voxels = 1.0;
  int max_moves_per_episode = 3;

  // False with the offending field named in `error`.
  bool IsValid(std::string* error) const;
  Json ToJson() const;
};

// The camera centre from the robot's state by the arm's kinematics
// (sim/harvest.h): C = T^ + (D - e)(cos p Rz(y) h + sin p z).
Eigen::Vector3d CameraCentreOf(const Eigen::Vector3d& target_estimate_m, double base_x_m, double base_y_m,
                               double extension_m, double wrist_yaw_rad, double wrist_pitch_rad);
Eigen::Vector3d CameraCentreOf(const sim::Proprioception& p);
Eigen::Vector3d TargetEstimateOf(const sim::Proprioception& p);
// world_from_cam of the wrist camera: at the centre, looking at the estimate.
Pose CameraPoseOf(const sim::Proprioception& p);

enum class VoxelState { kUnknown, kFree, kOccupied };

// An OctoMap occupancy tree (OctoMap stays inside active_viewpoint.cc).
class OccupancyMap {
 public:
  explicit OccupancyMap(double voxel_size_m);
  ~OccupancyMap();
  OccupancyMap(OccupancyMap&&) noexcept;
  OccupancyMap& operator=(OccupancyMap&&) noexcept;

  void Clear();
  double voxel_size_m() const;
  // Fuses a z-depth image (mm, 0 = no reading) taken from world_from_cam:
  // free space along each ray, occupied at its end. Returns the readings used.
  int InsertDepth(const std::vector<uint16_t>& depth_mm, const Camera& camera, const Pose& world_from_cam,
                  double max_range_m, int pixel_stride);
  // One observation of the voxel holding `point_m`.
  void MarkOccupied(const Eigen::Vector3d& point_m);
  void MarkFree(const Eigen::Vector3d& point_m);
  VoxelState State(const Eigen::Vector3d& point_m) const;
  // Voxels whose centre lies within `radius_m` of `centre_m`, and how many
  // of them are unknown.
  int CountVoxelsWithin(const Eigen::Vector3d& centre_m, double radius_m) const;
  int CountUnknownWithin(const Eigen::Vector3d& centre_m, double radius_m) const;
  // Information gain of a camera at `camera_m` looking at `target_m`: the
  // distinct unknown voxels with centre within `region_radius_m` of the
  // target that a rays_per_axis^2 grid of rays over the region's angular
  // extent reaches before its first occupied voxel (unknown voxels let rays
  // through), each ray cast up to max_range_m.
  int InformationGain(const Eigen::Vector3d& camera_m, const Eigen::Vector3d& target_m, double region_radius_m,
                      int rays_per_axis, double max_range_m) const;
  // True when an occupied voxel lies on the segment from a to b.
  bool SegmentBlocked(const Eigen::Vector3d& a_m, const Eigen::Vector3d& b_m) const;
  int64_t num_leaves() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The occlusion test of one observation's depth over the estimated target.
struct OcclusionTest {
  double target_depth_m = 0.0;  // z-depth of the estimated target
  double disk_radius_px = 0.0;
  int pixels = 0;                  // in the disk
  int readings = 0;                // with a depth reading
  int occluders = 0;               // readings closer than the target depth minus the margin
  double occluded_fraction = 0.0;  // occluders / readings (0 without readings)
  bool occluded = false;
  Json ToJson() const;
};
OcclusionTest TestOcclusion(const sim::Observation& observation, const sim::HarvestOptions& harvest,
                            const ActiveViewpointOptions& options);

enum class ViewpointKind { kStay, kWrist, kReposition, kBackOff };
const char* ViewpointKindName(ViewpointKind kind);

struct ViewpointCandidate {
  ViewpointKind kind = ViewpointKind::kStay;
  std::vector<sim::PlanStep> plan;  // empty for kStay
  Eigen::Vector3d camera_centre_m = Eigen::Vector3d::Zero();
  double camera_travel_m = 0.0;
  double wrist_rotation_rad = 0.0;
  double restoration_s = 0.0;
  bool path_blocked = false;  // an occupied voxel on the straight camera path: not taken
  int gain_voxels = 0;
  double cost_voxels = 0.0;
  double utility = 0.0;  // gain - cost
  Json ToJson() const;
};

// The candidate set from the current proprioception: staying first, then
// the wrist grid, the base offsets and the back offs, in option order.
std::vector<ViewpointCandidate> GenerateCandidates(const sim::Proprioception& p, const ActiveViewpointOptions& options,
                                                   const sim::HarvestOptions& harvest);

struct NbvDecision {
  double t_s = 0.0;
  OcclusionTest occlusion;
  int region_voxels = 0;
  int region_unknown_voxels = 0;
  std::vector<ViewpointCandidate> candidates;
  int best = 0;       // index into candidates (0 = stay)
  bool move = false;  // best is a move worth its cost
  // Wall and this thread's CPU time of the evaluation (not written: not
  // reproducible; CPU time is the figure that a loaded machine distorts least).
  double seconds = 0.0;
  double cpu_seconds = 0.0;
  // The decision without its timing; all candidates when `with_candidates`.
  Json ToJson(bool with_candidates) const;
};

// Scores every candidate on `map` and picks the best (ties: the earliest).
NbvDecision PlanNextBestView(const OccupancyMap& map, const sim::Proprioception& p,
                             const ActiveViewpointOptions& options, const sim::HarvestOptions& harvest);

// What the wrapper did in one episode.
struct ActiveViewpointEpisodeReport {
  int64_t episode_id = 0;
  std::string inner_policy;
  int slow_calls = 0;
  int occluded_observations = 0;
  int nbv_moves = 0;
  // Where control stood at the last event: "never_occluded" (the planner
  // never acted), "moving" (a move decided or running), "after_move" (a move
  // done, no observation since), or why the inner policy has it:
  // "unoccluded", "no_gain" (no move worth its cost), "budget" (moves spent).
  std::string handed_back = "never_occluded";
  std::vector<NbvDecision> decisions;
  Json ToJson() const;  // schemas/active_viewpoint_episode.schema.json
};

// Collects the reports of many episodes (one policy object each, possibly
// on several threads).
class ActiveViewpointReportSink {
 public:
  void Add(ActiveViewpointEpisodeReport report);
  // In episode order.
  std::vector<ActiveViewpointEpisodeReport> Reports() const;

 private:
  mutable std::mutex mutex_;
  std::vector<ActiveViewpointEpisodeReport> reports_;
};

class ActiveViewpointPolicy final : public sim::HarvestPolicy {
 public:
  ActiveViewpointPolicy(std::unique_ptr<sim::HarvestPolicy> inner, const ActiveViewpointOptions& options,
                        const sim::HarvestOptions& harvest, std::shared_ptr<ActiveViewpointReportSink> sink);
  ~ActiveViewpointPolicy() override;
  std::string Name() const override;
  void BeginEpisode(const sim::EpisodeContext& context) override;
  // Ground truth only ever goes to an inner reference policy that asks.
  bool WantsPrivileged() const override { return inner_->WantsPrivileged(); }
  void Privileged(const sim::PrivilegedInfo& info) override { inner_->Privileged(info); }
  sim::SlowResult Slow(const sim::Observation& observation) override;
  sim::Action Fast(const sim::SlowResult& cached, const sim::Proprioception& proprio) override;

  const ActiveViewpointEpisodeReport& report() const { return report_; }
  const OccupancyMap& map() const { return map_; }

 private:
  void FlushReport();

  std::unique_ptr<sim::HarvestPolicy> inner_;
  ActiveViewpointOptions options_;
  sim::HarvestOptions harvest_;
  std::shared_ptr<ActiveViewpointReportSink> sink_;
  OccupancyMap map_;
  ActiveViewpointEpisodeReport report_;
  bool episode_open_ = false;
  // A move decided at a slow call starts when that call's result arrives.
  bool move_pending_ = false;
  double move_observation_s_ = 0.0;
  std::vector<sim::PlanStep> move_plan_;
  bool moving_ = false;
  sim::PlanFollower follower_;
};

// DIR/active_viewpoint.json (schemas/active_viewpoint_report.schema.json):
// the options, totals and every episode's report, in episode order.
Json ActiveViewpointRunJson(const std::vector<ActiveViewpointEpisodeReport>& reports,
                            const ActiveViewpointOptions& options);
// One line for the log: episodes occluded, moves, and the median and 90th
// percentile wall and CPU time of one NBV evaluation (not written to files:
// not reproducible).
std::string ActiveViewpointRunText(const std::vector<ActiveViewpointEpisodeReport>& reports);

// The standard model (or a reference policy) `inner` with the planner on
// top. With a sink, every episode's report is added to it when the next
// episode begins or the policy is destroyed.
std::unique_ptr<sim::HarvestPolicy> MakeActiveViewpointPolicy(
    std::unique_ptr<sim::HarvestPolicy> inner, const ActiveViewpointOptions& options,
    const sim::HarvestOptions& harvest, std::shared_ptr<ActiveViewpointReportSink> sink = nullptr);

}  // namespace seereach::planner
