#include "sim/renderer.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <unordered_map>

#include <embree3/rtcore.h>
#include <fmt/format.h>
#include <Eigen/Geometry>
#include <Eigen/LU>

#include "core/camera_model.h"
#include "core/error.h"
#include "sim/embree_packet.h"
#include "sim/srgb.h"

namespace seereach::sim {
namespace {

constexpr unsigned kNoId = RTC_INVALID_GEOMETRY_ID;
constexpr float kInf = std::numeric_limits<float>::infinity();
// Cameras whose ray tables are kept; a capture uses a handful of cameras.
constexpr size_t kMaxCachedRayTables = 16;

// What shading and the masks need about the object a ray hit.
struct ObjectInfo {
  int32_t instance_id = 0;
  uint8_t semantic = 0;
  Eigen::Vector3f albedo = Eigen::Vector3f::Zero();
  // Maps Embree's geometric normal to world: Embree 3 reports it in the
  // instanced mesh's object frame, so instanced objects need the inverse
  // transpose of their linear part; flattened objects use the identity.
  Eigen::Matrix3f world_normal_from_hit_normal = Eigen::Matrix3f::Identity();
};

// Normalised image coordinates (x, y) of each pixel centre; the ray in the
// camera frame is (x, y, 1), so the hit distance along it is the z-depth.
struct RayTable {
  std::vector<float> xy;  // 2 per pixel, row-major; NaN where there is no ray
  int64_t num_invalid = 0;
};

bool SameCamera(const Camera& a, const Camera& b) {
  return a.model == b.model && a.width == b.width && a.height == b.height && a.fx == b.fx && a.fy == b.fy &&
         a.cx == b.cx && a.cy == b.cy && a.distortion == b.distortion;
}

// Runs fn(row, worker) for every row, rows handed out in order from a shared
// counter. Results must depend on the row only, which makes them independent
// of the thread count.
template <typename Fn>
void ForEachRow(int num_rows, int num_threads, Fn&& fn) {
  std::atomic<int> next_row{0};
  auto work = [&](int worker) {
    for (int row = next_row.fetch_add(1); row < num_rows; row = next_row.fetch_add(1)) {
      fn(row, worker);
    }
  };
  const int num_workers = std::max(1, std::min(num_threads, num_rows));
  std::vector<std::thread> threads;
  threads.reserve(num_workers - 1);
  for (int w = 1; w < num_workers; ++w) threads.emplace_back(work, w);
  work(0);
  for (auto& t : threads) t.join();
}

// Context for occlusion queries: Embree passes it to the filter, which
// rejects hits on the excluded instances so traversal goes on past them.
struct OcclusionContext {
  RTCIntersectContext context;  // first member: Embree sees only this part
  const std::vector<ObjectInfo>* objects = nullptr;
  std::span<const int32_t> excluded_instance_ids;
};

void RejectExcludedHits(const RTCFilterFunctionNArguments* args) {
  const auto* ctx = reinterpret_cast<const OcclusionContext*>(args->context);
  for (unsigned i = 0; i < args->N; ++i) {
    if (args->valid[i] != -1) continue;
    const unsigned inst = RTCHitN_instID(args->hit, args->N, i, 0);
    const unsigned object = inst != kNoId ? inst : RTCHitN_geomID(args->hit, args->N, i);
    const int32_t id = (*ctx->objects)[object].instance_id;
    const auto& ex = ctx->excluded_instance_ids;
    if (std::find(ex.begin(), ex.end(), id) != ex.end()) args->valid[i] = 0;
  }
}

}  // namespace

bool RendererOptions::IsValid(std::string* error) const {
  if (num_build_threads < 0) {
    *error = fmt::format("num_build_threads must be >= 0, got {}", num_build_threads);
    return false;
  }
  return true;
}

bool RenderOptions::IsValid(std::string* error) const {
  if (num_threads < 1) {
    *error = fmt::format("num_threads must be >= 1, got {}", num_threads);
    return false;
  }
  if (ray_packet_size != 1 && ray_packet_size != 4 && ray_packet_size != 8 && ray_packet_size != 16) {
    *error = fmt::format("ray_packet_size must be 1, 4, 8 or 16, got {}", ray_packet_size);
    return false;
  }
  if (!(ambient >= 0.0 && ambient <= 1.0)) {
    *error = fmt::format("ambient must be in [0, 1], got {}", ambient);
    return false;
  }
  if (!(min_depth_m >= 0.0 && std::isfinite(min_depth_m))) {
    *error = fmt::format("min_depth_m must be finite and >= 0, got {}", min_depth_m);
    return false;
  }
  return true;
}

struct Renderer::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  std::vector<RTCScene> mesh_scenes;  // one per instanced mesh, owned
  std::vector<ObjectInfo> objects;    // indexed by top-level geometry id
  Eigen::Vector3f sun_world;
  Eigen::Vector3f sky_rgb;
  int num_instanced = 0;
  int64_t num_unique_triangles = 0;
  int64_t num_scene_triangles = 0;

  mutable std::mutex cache_mutex;
  mutable std::vector<std::pair<Camera, std::shared_ptr<const RayTable>>> ray_tables;

  Impl(const RenderScene& render_scene, const RendererOptions& options);
  ~Impl();

  void ThrowOnDeviceError(const char* what) const {
    const RTCError code = rtcGetDeviceError(device);
    if (code != RTC_ERROR_NONE) {
      throw std::runtime_error(fmt::format("Embree error {} while {}", static_cast<int>(code), what));
    }
  }

  RTCGeometry NewTriangleGeometry(const TriangleMesh& mesh, const Eigen::Affine3d* world_from_object) const;
  std::shared_ptr<const RayTable> GetRayTable(const Camera& camera, int num_threads, RenderSummary* summary) const;
  void ShadeHit(int pixel, unsigned inst, unsigned geom, float t, float ng_x, float ng_y, float ng_z,
                const Eigen::Vector3f& dir_world, float ambient, RenderOutput* out) const;
  template <int N>
  void TraceRowPacket(int row, const RayTable& table, int width, const Eigen::Matrix3f& world_from_cam_r,
                      const Eigen::Vector3f& origin, const RenderOptions& options, RenderOutput* out,
                      int64_t* num_hits) const;
  void TraceRowSingle(int row, const RayTable& table, int width, const Eigen::Matrix3f& world_from_cam_r,
                      const Eigen::Vector3f& origin, const RenderOptions& options, RenderOutput* out,
                      int64_t* num_hits) const;
};

Renderer::Impl::Impl(const RenderScene& render_scene, const RendererOptions& options) {
  sun_world = render_scene.sun_direction_world.normalized().cast<float>();
  sky_rgb = render_scene.sky_rgb;
  if (!sun_world.allFinite()) {
    throw InputError(Issue{"", "render scene", "/sun_direction_world", "sun direction must be finite and non-zero"});
  }

  // Validate everything before touching Embree, so a bad scene leaks nothing.
  std::unordered_map<const TriangleMesh*, int> mesh_use_count;
  for (size_t i = 0; i < render_scene.objects.size(); ++i) {
    const RenderObject& o = render_scene.objects[i];
    const std::string item = fmt::format("render object {}", i);
    if (!o.mesh) throw InputError(Issue{"", item, "/mesh", "object has no mesh"});
    if (o.instance_id <= 0) {
      throw InputError(Issue{"", item, "/instance_id", fmt::format("instance id must be > 0, got {}", o.instance_id)});
    }
    const Eigen::Matrix3d linear = o.world_from_object.linear();
    if (!o.world_from_object.matrix().allFinite() || !(std::abs(linear.determinant()) > 0.0)) {
      throw InputError(Issue{"", item, "/world_from_object", "transform must be finite and invertible"});
    }
    const auto num_vertices = static_cast<int64_t>(o.mesh->vertices.size());
    for (const Eigen::Vector3i& tri : o.mesh->triangles) {
      for (int k = 0; k < 3; ++k) {
        if (tri[k] < 0 || tri[k] >= num_vertices) {
          throw InputError(Issue{"", item, "/mesh/triangles",
                                 fmt::format("vertex index {} out of range [0, {})", tri[k], num_vertices)});
        }
      }
    }
    for (const Eigen::Vector3f& v : o.mesh->vertices) {
      if (!v.allFinite()) throw InputError(Issue{"", item, "/mesh/vertices", "vertex is not finite"});
    }
    ++mesh_use_count[o.mesh.get()];
  }

  const std::string config =
      options.num_build_threads > 0 ? fmt::format("threads={}", options.num_build_threads) : std::string();
  device = rtcNewDevice(config.c_str());
  if (device == nullptr) {
    throw std::runtime_error(
        fmt::format("Embree device creation failed (error {})", static_cast<int>(rtcGetDeviceError(nullptr))));
  }
  // Robust traversal: no rays slipping through shared edges of a watertight
  // mesh (holes in the ground, false "visible" through a closed berry).
  const auto flags = static_cast<RTCSceneFlags>(RTC_SCENE_FLAG_ROBUST | RTC_SCENE_FLAG_CONTEXT_FILTER_FUNCTION);
  scene = rtcNewScene(device);
  rtcSetSceneFlags(scene, flags);

  std::unordered_map<const TriangleMesh*, RTCScene> scene_of_mesh;
  objects.resize(render_scene.objects.size());
  for (size_t i = 0; i < render_scene.objects.size(); ++i) {
    const RenderObject& o = render_scene.objects[i];
    ObjectInfo& info = objects[i];
    info.instance_id = o.instance_id;
    info.semantic = static_cast<uint8_t>(o.semantic);
    info.albedo = o.albedo;
    const auto num_tris = static_cast<int64_t>(o.mesh->triangles.size());
    num_scene_triangles += num_tris;
    if (num_tris == 0) continue;  // nothing to hit; the id stays unused

    const bool instanced = options.instance_shared_meshes && mesh_use_count[o.mesh.get()] >= 2;
    RTCGeometry geometry;
    if (instanced) {
      RTCScene& mesh_scene = scene_of_mesh[o.mesh.get()];
      if (mesh_scene == nullptr) {
        mesh_scene = rtcNewScene(device);
        mesh_scenes.push_back(mesh_scene);
        rtcSetSceneFlags(mesh_scene, flags);
        RTCGeometry mesh_geometry = NewTriangleGeometry(*o.mesh, nullptr);
        rtcAttachGeometryByID(mesh_scene, mesh_geometry, 0);
        rtcReleaseGeometry(mesh_geometry);
        rtcCommitScene(mesh_scene);
        num_unique_triangles += num_tris;
      }
      geometry = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_INSTANCE);
      rtcSetGeometryInstancedScene(geometry, mesh_scene);
      const Eigen::Matrix<float, 3, 4> m = o.world_from_object.matrix().topRows<3>().cast<float>();
      const Eigen::Matrix3d linear = o.world_from_object.linear();
      rtcSetGeometryTransform(geometry, 0, RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, m.data());
      rtcCommitGeometry(geometry);
      info.world_normal_from_hit_normal = linear.inverse().transpose().cast<float>();
      ++num_instanced;
    } else {
      geometry = NewTriangleGeometry(*o.mesh, &o.world_from_object);
      num_unique_triangles += num_tris;
    }
    // The geometry id is the object index, so a hit maps straight to it.
    rtcAttachGeometryByID(scene, geometry, static_cast<unsigned>(i));
    rtcReleaseGeometry(geometry);
  }
  rtcCommitScene(scene);
  ThrowOnDeviceError("building the scene");
}

Renderer::Impl::~Impl() {
  if (scene != nullptr) rtcReleaseScene(scene);
  for (RTCScene s : mesh_scenes) rtcReleaseScene(s);
  if (device != nullptr) rtcReleaseDevice(device);
}

RTCGeometry Renderer::Impl::NewTriangleGeometry(const TriangleMesh& mesh,
                                                const Eigen::Affine3d* world_from_object) const {
  RTCGeometry geometry = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* vertices = static_cast<float*>(rtcSetNewGeometryBuffer(geometry, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                               3 * sizeof(float), mesh.vertices.size()));
  auto* indices = static_cast<unsigned*>(rtcSetNewGeometryBuffer(geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                                 3 * sizeof(unsigned), mesh.triangles.size()));
  ThrowOnDeviceError("allocating mesh buffers");
  for (size_t v = 0; v < mesh.vertices.size(); ++v) {
    Eigen::Vector3f p = mesh.vertices[v];
    if (world_from_object != nullptr) p = ((*world_from_object) * p.cast<double>()).cast<float>();
    vertices[3 * v + 0] = p.x();
    vertices[3 * v + 1] = p.y();
    vertices[3 * v + 2] = p.z();
  }
  for (size_t t = 0; t < mesh.triangles.size(); ++t) {
    for (int k = 0; k < 3; ++k) indices[3 * t + k] = static_cast<unsigned>(mesh.triangles[t][k]);
  }
  rtcCommitGeometry(geometry);
  return geometry;
}

std::shared_ptr<const RayTable> Renderer::Impl::GetRayTable(const Camera& camera, int num_threads,
                                                            RenderSummary* summary) const {
  {
    std::lock_guard<std::mutex> lock(cache_mutex);
    for (const auto& [cached_camera, table] : ray_tables) {
      if (SameCamera(cached_camera, camera)) {
        summary->ray_table_cached = true;
        return table;
      }
    }
  }
  // Computed outside the lock; two threads racing on a new camera compute
  // the same table, and either copy may be kept.
  const auto start = std::chrono::steady_clock::now();
  auto table = std::make_shared<RayTable>();
  table->xy.resize(2 * static_cast<size_t>(camera.width) * camera.height);
  std::vector<int64_t> invalid_per_row(camera.height, 0);
  ForEachRow(camera.height, num_threads, [&](int y, int) {
    float* row = table->xy.data() + 2 * static_cast<size_t>(y) * camera.width;
    for (int x = 0; x < camera.width; ++x) {
      const auto n = UnprojectToNormalized(camera, Eigen::Vector2d(x, y));
      if (n && n->allFinite() && InUnfoldedRegion(camera, *n)) {
        row[2 * x] = static_cast<float>(n->x());
        row[2 * x + 1] = static_cast<float>(n->y());
      } else {
        row[2 * x] = row[2 * x + 1] = std::numeric_limits<float>::quiet_NaN();
        ++invalid_per_row[y];
      }
    }
  });
  for (int64_t n : invalid_per_row) table->num_invalid += n;
  summary->ray_table_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  std::lock_guard<std::mutex> lock(cache_mutex);
  if (ray_tables.size() >= kMaxCachedRayTables) ray_tables.erase(ray_tables.begin());
  ray_tables.emplace_back(camera, table);
  return table;
}

void Renderer::Impl::ShadeHit(int pixel, unsigned inst, unsigned geom, float t, float ng_x, float ng_y, float ng_z,
                              const Eigen::Vector3f& dir_world, float ambient, RenderOutput* out) const {
  const unsigned index = inst != kNoId ? inst : geom;
  const ObjectInfo& o = objects[index];
  Eigen::Vector3f n = o.world_normal_from_hit_normal * Eigen::Vector3f(ng_x, ng_y, ng_z);
  // Two-sided: leaves are open surfaces seen from both sides.
  if (n.dot(dir_world) > 0.0f) n = -n;
  const float norm = n.norm();
  const float cos_sun = norm > 0.0f ? std::max(0.0f, n.dot(sun_world) / norm) : 0.0f;
  const float shade = ambient + (1.0f - ambient) * cos_sun;
  const SrgbEncoder& srgb = Srgb();
  uint8_t* bgr = out->bgr.ptr<uint8_t>() + 3 * static_cast<size_t>(pixel);
  bgr[0] = srgb(o.albedo.z() * shade);
  bgr[1] = srgb(o.albedo.y() * shade);
  bgr[2] = srgb(o.albedo.x() * shade);
  // The ray direction has z = 1 in the camera frame, so t is the z-depth.
  const float depth_mm = t * 1000.0f + 0.5f;
  out->depth_mm.ptr<uint16_t>()[pixel] = depth_mm < 65536.0f ? static_cast<uint16_t>(depth_mm) : 0;
  out->instance_id.ptr<int32_t>()[pixel] = o.instance_id;
  out->semantic.ptr<uint8_t>()[pixel] = o.semantic;
}

void Renderer::Impl::TraceRowSingle(int row, const RayTable& table, int width, const Eigen::Matrix3f& world_from_cam_r,
                                    const Eigen::Vector3f& origin, const RenderOptions& options, RenderOutput* out,
                                    int64_t* num_hits) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  const float ambient = static_cast<float>(options.ambient);
  const float tnear = static_cast<float>(options.min_depth_m);
  const float* xy = table.xy.data() + 2 * static_cast<size_t>(row) * width;
  for (int x = 0; x < width; ++x) {
    if (std::isnan(xy[2 * x])) continue;
    const Eigen::Vector3f dir = world_from_cam_r * Eigen::Vector3f(xy[2 * x], xy[2 * x + 1], 1.0f);
    RTCRayHit rh;
    rh.ray.org_x = origin.x();
    rh.ray.org_y = origin.y();
    rh.ray.org_z = origin.z();
    rh.ray.dir_x = dir.x();
    rh.ray.dir_y = dir.y();
    rh.ray.dir_z = dir.z();
    rh.ray.tnear = tnear;
    rh.ray.tfar = kInf;
    rh.ray.time = 0.0f;
    rh.ray.mask = ~0u;
    rh.ray.id = 0;
    rh.ray.flags = 0;
    rh.hit.geomID = kNoId;
    rh.hit.instID[0] = kNoId;
    rtcIntersect1(scene, &context, &rh);
    if (rh.hit.geomID == kNoId) continue;
    ++*num_hits;
    ShadeHit(row * width + x, rh.hit.instID[0], rh.hit.geomID, rh.ray.tfar, rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z, dir,
             ambient, out);
  }
}

template <int N>
void Renderer::Impl::TraceRowPacket(int row, const RayTable& table, int width, const Eigen::Matrix3f& world_from_cam_r,
                                    const Eigen::Vector3f& origin, const RenderOptions& options, RenderOutput* out,
                                    int64_t* num_hits) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  const float ambient = static_cast<float>(options.ambient);
  const float tnear = static_cast<float>(options.min_depth_m);
  const float* xy = table.xy.data() + 2 * static_cast<size_t>(row) * width;
  typename Packet<N>::RayHit rh;
  PacketMask<N> valid;
  Eigen::Vector3f dirs[N];
  for (int x0 = 0; x0 < width; x0 += N) {
    bool any = false;
    for (int i = 0; i < N; ++i) {
      const int x = x0 + i;
      valid.lane[i] = (x < width && !std::isnan(xy[2 * x])) ? -1 : 0;
      if (valid.lane[i] == 0) continue;
      any = true;
      dirs[i] = world_from_cam_r * Eigen::Vector3f(xy[2 * x], xy[2 * x + 1], 1.0f);
      rh.ray.org_x[i] = origin.x();
      rh.ray.org_y[i] = origin.y();
      rh.ray.org_z[i] = origin.z();
      rh.ray.dir_x[i] = dirs[i].x();
      rh.ray.dir_y[i] = dirs[i].y();
      rh.ray.dir_z[i] = dirs[i].z();
      rh.ray.tnear[i] = tnear;
      rh.ray.tfar[i] = kInf;
      rh.ray.time[i] = 0.0f;
      rh.ray.mask[i] = ~0u;
      rh.ray.id[i] = 0;
      rh.ray.flags[i] = 0;
      rh.hit.geomID[i] = kNoId;
      rh.hit.instID[0][i] = kNoId;
    }
    if (!any) continue;
    Packet<N>::Intersect(valid, scene, &context, &rh);
    for (int i = 0; i < N; ++i) {
      if (valid.lane[i] == 0 || rh.hit.geomID[i] == kNoId) continue;
      ++*num_hits;
      ShadeHit(row * width + x0 + i, rh.hit.instID[0][i], rh.hit.geomID[i], rh.ray.tfar[i], rh.hit.Ng_x[i],
               rh.hit.Ng_y[i], rh.hit.Ng_z[i], dirs[i], ambient, out);
    }
  }
}

Renderer::Renderer(const RenderScene& scene, const RendererOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("renderer options: " + error);
  impl_ = std::make_unique<Impl>(scene, options);
}

Renderer::~Renderer() = default;

RenderOutput Renderer::Render(const Camera& camera, const Pose& world_from_cam, const RenderOptions& options) const {
  std::string error;
  if (!options.IsValid(&error)) throw UsageError("render options: " + error);
  if (camera.width <= 0 || camera.height <= 0 || !(camera.fx > 0.0) || !(camera.fy > 0.0) ||
      !std::isfinite(camera.fx) || !std::isfinite(camera.fy) || !std::isfinite(camera.cx) ||
      !std::isfinite(camera.cy)) {
    throw UsageError(fmt::format("camera {}: needs positive size and focal lengths", camera.id));
  }

  RenderOutput out;
  const std::shared_ptr<const RayTable> table = impl_->GetRayTable(camera, options.num_threads, &out.summary);
  const auto start = std::chrono::steady_clock::now();
  const int width = camera.width;
  const int height = camera.height;
  const Eigen::Vector3f sky = impl_->sky_rgb;
  const SrgbEncoder& srgb = Srgb();
  out.bgr.create(height, width, CV_8UC3);
  out.bgr.setTo(cv::Scalar(srgb(sky.z()), srgb(sky.y()), srgb(sky.x())));
  out.depth_mm = cv::Mat::zeros(height, width, CV_16UC1);
  out.instance_id = cv::Mat::zeros(height, width, CV_32SC1);
  out.semantic = cv::Mat::zeros(height, width, CV_8UC1);
  // Pixels without a ray are black, so they are not mistaken for sky.
  if (table->num_invalid > 0) {
    for (int i = 0; i < width * height; ++i) {
      if (std::isnan(table->xy[2 * i])) out.bgr.at<cv::Vec3b>(i / width, i % width) = cv::Vec3b(0, 0, 0);
    }
  }

  const Eigen::Matrix3f r = world_from_cam.rotation.normalized().toRotationMatrix().cast<float>();
  const Eigen::Vector3f origin = world_from_cam.translation.cast<float>();
  std::vector<int64_t> hits_per_row(height, 0);
  ForEachRow(height, options.num_threads, [&](int y, int) {
    switch (options.ray_packet_size) {
      case 4: impl_->TraceRowPacket<4>(y, *table, width, r, origin, options, &out, &hits_per_row[y]); break;
      case 8: impl_->TraceRowPacket<8>(y, *table, width, r, origin, options, &out, &hits_per_row[y]); break;
      case 16: impl_->TraceRowPacket<16>(y, *table, width, r, origin, options, &out, &hits_per_row[y]); break;
      default: impl_->TraceRowSingle(y, *table, width, r, origin, options, &out, &hits_per_row[y]); break;
    }
  });
  for (int64_t h : hits_per_row) out.summary.num_hits += h;
  out.summary.num_invalid_pixels = table->num_invalid;
  out.summary.num_rays = static_cast<int64_t>(width) * height - table->num_invalid;
  out.summary.trace_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

std::vector<uint8_t> Renderer::SegmentsOccluded(const Eigen::Vector3d& from_world,
                                                std::span<const Eigen::Vector3d> to_world,
                                                std::span<const int32_t> excluded_instance_ids,
                                                double clearance_m) const {
  OcclusionContext ctx;
  rtcInitIntersectContext(&ctx.context);
  ctx.context.filter = RejectExcludedHits;
  ctx.objects = &impl_->objects;
  ctx.excluded_instance_ids = excluded_instance_ids;
  std::vector<uint8_t> occluded(to_world.size(), 0);
  for (size_t i = 0; i < to_world.size(); ++i) {
    const Eigen::Vector3d segment = to_world[i] - from_world;
    const double length = segment.norm();
    if (!(length > clearance_m)) continue;
    RTCRay ray;
    ray.org_x = static_cast<float>(from_world.x());
    ray.org_y = static_cast<float>(from_world.y());
    ray.org_z = static_cast<float>(from_world.z());
    ray.dir_x = static_cast<float>(segment.x() / length);
    ray.dir_y = static_cast<float>(segment.y() / length);
    ray.dir_z = static_cast<float>(segment.z() / length);
    ray.tnear = 0.0f;
    ray.tfar = static_cast<float>(length - clearance_m);
    ray.time = 0.0f;
    ray.mask = ~0u;
    ray.id = 0;
    ray.flags = 0;
    rtcOccluded1(impl_->scene, &ctx.context, &ray);
    // Embree marks an occluded ray by setting tfar to -inf.
    occluded[i] = ray.tfar < 0.0f ? 1 : 0;
  }
  return occluded;
}

int Renderer::num_objects() const { return static_cast<int>(impl_->objects.size()); }
int Renderer::num_instanced_objects() const { return impl_->num_instanced; }
int64_t Renderer::num_unique_triangles() const { return impl_->num_unique_triangles; }
int64_t Renderer::num_scene_triangles() const { return impl_->num_scene_triangles; }

}  // namespace seereach::sim
