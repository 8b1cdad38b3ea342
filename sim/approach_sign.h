#pragma once
// The physical sign of approaching, by ray casting (docs/harvest.md
// "Physical sign").
//
// The criterion (labeling/criterion.h) predicts from disk geometry whether
// moving the camera towards a target helps or hurts. The physical sign
// s_phys answers the same question on the actual scene: cast the target's
// visibility along the approach line
//     C(d') = B - d' u,   u = (B - C) / |B - C|,   d' from d down to d_adm,
// where d_adm is the closest admissible reach: the arm's closest cutting
// distance, or, when an obstacle (a leaf) lies on the line, that obstacle
// plus a clearance, because the camera cannot pass through a leaf. With
// "visible" meaning a visible fraction >= v_min:
//     +1  hidden now and visible at some d' on the way,
//     -1  hidden all the way, or visible now and hidden at some d' later,
//      0  visible now and all the way.
// The scene is frozen at the instant asked about (swaying leaves stay where
// they are). Any occluder can be queried through SegmentOccluder, so the
// same function serves the harvest simulator (static scene plus swaying
// leaves) and a ground-truth writer with one Renderer.

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "sim/visibility.h"

namespace seereach::sim {

class Renderer;

// Segment-occlusion queries against some scene.
class SegmentOccluder {
 public:
  virtual ~SegmentOccluder() = default;
  // blocked[i] = 1 when the segment from `from_world` to `to_world[i]`,
  // stopped `clearance_m` short of its end, meets an object whose instance
  // id is not in `excluded_instance_ids`.
  virtual void Occluded(const Eigen::Vector3d& from_world, std::span<const Eigen::Vector3d> to_world,
                        std::span<const int32_t> excluded_instance_ids, double clearance_m,
                        std::vector<uint8_t>* blocked) const = 0;
};

// A Renderer's exact queries (Renderer::SegmentsOccluded).
class RendererOccluder : public SegmentOccluder {
 public:
  explicit RendererOccluder(const Renderer& renderer) : renderer_(renderer) {}
  void Occluded(const Eigen::Vector3d& from_world, std::span<const Eigen::Vector3d> to_world,
                std::span<const int32_t> excluded_instance_ids, double clearance_m,
                std::vector<uint8_t>* blocked) const override;

 private:
  const Renderer& renderer_;
};

struct ApproachSignOptions {
  double visible_fraction_min = 0.95;  // v_min
  double closest_reach_m = 0.15;       // the arm's closest cutting distance
  double obstacle_clearance_m = 0.01;  // the camera stops this far before an obstacle
  double step_m = 0.02;                // spacing of the distances d' cast
  DiskSampling sampling;               // points on the target disk
  double ray_clearance_m = 1e-4;       // rays stop this short of a target point

  bool IsValid(std::string* error) const;
};

struct ApproachSignResult {
  int sign = 0;  // +1, -1, 0
  double d_m = 0.0;
  double visible_fraction_now = 0.0;
  double closest_admissible_m = 0.0;  // d_adm
  bool stopped_by_obstacle = false;   // d_adm comes from an obstacle on the line
  // Hidden now: the largest d' < d at which the target is visible.
  std::optional<double> clear_distance_m;
  // Visible now: the largest d' < d at which it is hidden.
  std::optional<double> hidden_distance_m;
  int num_distances = 0;  // distances cast, d included
};

// Visible fraction of a disk target (centre, radius, facing `camera`) from
// `camera_world`, ignoring `target_instance_ids`: the share of the
// sampling's points that are visible, or with !sampling.rim_counts_as_area
// the share of its interior points (equal areas), and with every interior
// point visible but a rim point hidden 1 − 0.5 / interior points (touched:
// not visible under v_min = 1, visible under any v_min < 1 that the
// interior can resolve).
double DiskVisibleFraction(const SegmentOccluder& occluder, const Eigen::Vector3d& camera_world,
                           const Eigen::Vector3d& target_world, double target_radius_m,
                           std::span<const int32_t> target_instance_ids, const DiskSampling& sampling,
                           double ray_clearance_m);

// Distance from `from_world` along the unit `direction` to the first object
// not in `excluded_instance_ids`, searched up to `max_distance_m`; none when
// the segment is free. Found by bisection to 0.1 mm.
std::optional<double> FirstObstacleDistance(const SegmentOccluder& occluder, const Eigen::Vector3d& from_world,
                                            const Eigen::Vector3d& direction, double max_distance_m,
                                            std::span<const int32_t> excluded_instance_ids);

// s_phys of the camera at `camera_world` for the disk target (centre,
// radius) whose own instances are `target_instance_ids`. Throws UsageError
// for invalid options; a camera closer than kMinCameraDistance_m gives 0
// with d_m = 0.
ApproachSignResult PhysicalApproachSign(const SegmentOccluder& occluder, const Eigen::Vector3d& camera_world,
                                        const Eigen::Vector3d& target_world, double target_radius_m,
                                        std::span<const int32_t> target_instance_ids,
                                        const ApproachSignOptions& options = {});

// The visible-fraction curve along the approach line down to a closest
// admissible distance the caller decides (the ground-truth writer stops the
// camera at the plane of a leaf whose disk crosses the line), and the sign
// it implies under the rule above. Unlike PhysicalApproachSign it casts
// every distance, so the whole curve is recorded.
struct ApproachCurveOptions {
  double visible_fraction_min = 0.95;  // v_min
  int min_distances = 32;              // distances cast from d down to d_adm, both included
  double max_step_m = 0.02;            // and at most this far apart
  // The share of the area: 256 interior points, 0.4 % of it each, a
  // twelfth of the default 1 − v_min (DiskSampling's default 48 are 2.1 %
  // each, so a share near 5 % read as 1 to 3 points), and the rim only
  // for "touched".
  DiskSampling sampling{256, 16, false};
  double ray_clearance_m = 1e-4;

  bool IsValid(std::string* error) const;
};

struct ApproachCurve {
  int sign = 0;  // +1, -1, 0 by the rule of PhysicalApproachSign
  double d_m = 0.0;
  double closest_admissible_m = 0.0;
  // distance_m[0] = d, decreasing to distance_m.back() = d_adm (one entry
  // when d ≤ d_adm); visible_fraction[i] at distance_m[i].
  std::vector<double> distance_m;
  std::vector<double> visible_fraction;
  std::optional<double> clear_distance_m;   // hidden now: the largest d' at which it is visible
  std::optional<double> hidden_distance_m;  // visible now: the largest d' at which it is hidden
};

// Throws UsageError for invalid options. A camera closer than
// kMinCameraDistance_m gives sign 0 and an empty curve.
ApproachCurve CastApproachCurve(const SegmentOccluder& occluder, const Eigen::Vector3d& camera_world,
                                const Eigen::Vector3d& target_world, double target_radius_m,
                                std::span<const int32_t> target_instance_ids, double closest_admissible_m,
                                const ApproachCurveOptions& options = {});

}  // namespace seereach::sim
