#pragma once
// CPU ray-casting renderer over a RenderScene (Embree 3).
//
// The Embree scene is built and committed once, in the constructor; Render()
// then casts one ray per pixel through the pixel centre and can be called
// many times, from any number of threads. A mesh shared by several objects
// (every berry of a cultivar uses one sphere mesh) is stored once and placed
// through Embree instances; a mesh used by one object is flattened into
// world-space triangles, which saves the instance transform on every ray.
//
// Outputs (all the camera's width x height):
//   bgr          CV_8UC3, sRGB-encoded Lambert shading (albedo x (ambient +
//                (1 - ambient) max(0, n.sun))), two-sided, no cast shadows;
//                sky colour where nothing is hit, black where the camera
//                model has no ray (the unprojection fails, or lands where
//                the distortion model folds back on itself)
//   depth_mm     CV_16UC1, z-depth along the optical axis in millimetres (what
//                RGB-D sensors report, not the ray length), rounded to the
//                nearest mm; 0 = no hit or beyond 65.535 m
//   instance_id  CV_32SC1, RenderObject::instance_id of the hit, 0 = nothing
//   semantic     CV_8UC1, SemanticClass of the hit, 0 = background
//
// Pixel centres are at integer coordinates (OpenCV). Rays are unprojected
// through the camera model (iterative undistortion for OPENCV); the per-pixel
// ray table is computed once per distinct camera and cached. Every pixel is
// computed independently by the same code, so the output is byte-identical
// for any thread count.
//
// The renderer also answers exact segment-occlusion queries (rtcOccluded1),
// which sim/visibility builds its visible-fraction measures on.

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/session.h"
#include "sim/render_scene.h"

namespace seereach::sim {

struct RendererOptions {
  // Place meshes shared by two or more objects through Embree instances
  // (false: flatten every object into world-space triangles).
  bool instance_shared_meshes = true;
  // Threads Embree uses to build its BVH; 0 = Embree's default (all cores).
  int num_build_threads = 0;

  bool IsValid(std::string* error) const;
};

struct RenderOptions {
  // Threads casting rays; the output does not depend on it.
  int num_threads = 1;
  // Rays traced together: 1 (rtcIntersect1) or a packet of 4, 8 or 16
  // consecutive pixels of a row (rtcIntersect4/8/16). Packets of 8 measured
  // about twice as fast as single rays on AVX2 (docs/renderer.md).
  int ray_packet_size = 8;
  // Share of the light that does not depend on the sun direction, in [0, 1].
  double ambient = 0.3;
  // Near clipping distance along the optical axis, metres.
  double min_depth_m = 0.0;

  bool IsValid(std::string* error) const;
};

struct RenderSummary {
  int64_t num_rays = 0;            // valid pixels traced
  int64_t num_hits = 0;            // rays that hit an object
  int64_t num_invalid_pixels = 0;  // pixels the camera model cannot unproject
  bool ray_table_cached = false;   // the camera's ray table was reused
  double ray_table_seconds = 0.0;  // time to compute it (0 when cached)
  double trace_seconds = 0.0;      // ray casting and shading
};

struct RenderOutput {
  cv::Mat bgr;          // CV_8UC3
  cv::Mat depth_mm;     // CV_16UC1
  cv::Mat instance_id;  // CV_32SC1
  cv::Mat semantic;     // CV_8UC1
  RenderSummary summary;
};

class Renderer {
 public:
  // Builds the Embree scene. Throws InputError for an object without a mesh,
  // with a non-positive instance id, an out-of-range triangle index or a
  // non-finite transform, and UsageError for invalid options.
  explicit Renderer(const RenderScene& scene, const RendererOptions& options = {});
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // Renders one view. Throws UsageError for invalid options or a camera
  // without positive size and focal lengths. Thread-safe.
  RenderOutput Render(const Camera& camera, const Pose& world_from_cam, const RenderOptions& options) const;

  // For each target point, whether the segment from `from_world` to it is
  // blocked by an object whose instance id is not in
  // `excluded_instance_ids`. The segment stops `clearance_m` short of the
  // point, so a point on a surface is not blocked by that surface itself;
  // a point within `clearance_m` of `from_world` counts as unblocked.
  // Thread-safe.
  std::vector<uint8_t> SegmentsOccluded(const Eigen::Vector3d& from_world, std::span<const Eigen::Vector3d> to_world,
                                        std::span<const int32_t> excluded_instance_ids, double clearance_m) const;

  int num_objects() const;
  int num_instanced_objects() const;     // objects placed through an instance
  int64_t num_unique_triangles() const;  // triangles stored (shared meshes once)
  int64_t num_scene_triangles() const;   // triangles in the world (instances expanded)

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace seereach::sim
