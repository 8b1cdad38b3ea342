// Depth fusion's occupancy map against OctoMap's own insertion: with the
// corridor unlimited, FuseDepth's map (its own ray casting, parallel per
// view, applied in view order) is byte for byte the map that
// OcTree::insertPointCloud builds from the same scans; with the default
// corridor, background rays carve less and the map still holds the seen
// leaves. The scans are rebuilt here from the session's depth and masks.

#include <cmath>
#include <limits>
#include <map>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#define OCTOMAP_NODEBUGOUT
#include <octomap/OcTree.h>

#include "core/camera_model.h"
#include "core/session.h"
#include "reconstruction/depth_fusion.h"
#include "sim/capture.h"
#include "sim/cultivar.h"
#include "tests/support/temp_dir.h"

namespace seereach {
namespace {

// The map OctoMap builds when every view is one discretised scan from its
// camera: every leaf and bunch pixel and every `stride`-th background pixel
// in x and y, rays cut at `max_range_m`; serialised as FuseDepth does.
std::string PlainInsertMap(const Session& session, const DepthFusionOptions& o) {
  std::map<int64_t, bool> objects;
  for (const KeypointAnnotation& a : session.annotations->annotations) {
    const KeypointCategory* c = session.annotations->FindCategory(a.category_id);
    if (a.instance_id && c && (c->name == "leaf" || c->name == "bunch")) objects[*a.instance_id] = true;
  }
  octomap::OcTree tree(o.octomap_resolution_m);
  for (const View& view : session.views) {
    const Camera& camera = *session.FindCamera(view.camera_id);
    const cv::Mat depth = cv::imread((session.root / *view.depth).string(), cv::IMREAD_UNCHANGED);
    const cv::Mat mask = cv::imread((session.root / *view.instance_mask).string(), cv::IMREAD_UNCHANGED);
    const Eigen::Matrix3d r = view.world_from_cam.rotation.toRotationMatrix();
    octomap::Pointcloud scan;
    for (int y = 0; y < camera.height; ++y) {
      for (int x = 0; x < camera.width; ++x) {
        const uint16_t d = depth.at<uint16_t>(y, x);
        const bool object = objects.count(mask.at<uint16_t>(y, x)) > 0;
        if (d == 0 || (!object && (y % o.octomap_pixel_stride != 0 || x % o.octomap_pixel_stride != 0))) continue;
        const double z = d * 1e-3;
        if (z < o.min_depth_m || z > o.max_depth_m) continue;
        const auto ray = PixelRayCam(camera, Eigen::Vector2d(x, y));
        if (!ray || !(ray->z() > 1e-6)) continue;
        const Eigen::Vector3f p = (r * (*ray / ray->z() * z) + view.world_from_cam.translation).cast<float>();
        scan.push_back(p.x(), p.y(), p.z());
      }
    }
    const Eigen::Vector3d& c = view.world_from_cam.translation;
    tree.insertPointCloud(
        scan, octomap::point3d(static_cast<float>(c.x()), static_cast<float>(c.y()), static_cast<float>(c.z())),
        o.octomap_max_range_m, /*lazy_eval=*/true, /*discretize=*/true);
  }
  tree.updateInnerOccupancy();
  tree.toMaxLikelihood();
  tree.prune();
  std::ostringstream stream;
  stream << "# Octomap OcTree binary file"
         << "\n# (feel free to add / change comments, but leave the first line as it is!)\n#\n"
         << "id " << tree.getTreeType() << "\nsize " << tree.size() << "\nres " << tree.getResolution() << "\ndata\n";
  tree.writeBinaryData(stream);
  return stream.str();
}

TEST(DepthFusionOctoMap, UnlimitedCorridorEqualsOctoMapsOwnInsertion) {
  test_support::TempDir dir("seereach-octo");
  sim::SceneOptions scene;
  scene.num_bunches = 3;
  scene.seed = 11;
  sim::CaptureOptions capture;
  capture.views_per_bunch = 4;
  capture.width = 320;
  capture.height = 240;
  capture.seed = 11;
  capture.num_threads = 2;
  capture.show_progress = false;
  sim::SimulateCapture(sim::LoadCultivar("medium_leaf"), scene, capture, dir.path() / "session");
  const Session session = LoadSession(dir.path() / "session");

  DepthFusionOptions unlimited;
  unlimited.octomap_corridor_margin_m = std::numeric_limits<double>::infinity();
  unlimited.num_threads = 2;
  const DepthFusionResult full = FuseDepth(session, unlimited);
  const std::string expected = PlainInsertMap(session, unlimited);
  ASSERT_FALSE(full.octomap_binary.empty());
  EXPECT_TRUE(full.octomap_binary == expected)
      << "maps differ: " << full.octomap_binary.size() << " vs " << expected.size() << " bytes";

  // The default corridor: fewer known cells, and the two maps agree on the
  // leaves and bunches, whose rays are never cut.
  DepthFusionOptions corridor;
  corridor.num_threads = 2;
  const DepthFusionResult cut = FuseDepth(session, corridor);
  const OccupancyMap a = OccupancyMap::FromBinary(full.octomap_binary, "full");
  const OccupancyMap b = OccupancyMap::FromBinary(cut.octomap_binary, "corridor");
  EXPECT_LT(b.NumLeaves(), a.NumLeaves());
  int leaves = 0, agree = 0;
  for (const DepthLeaf& leaf : full.leaves) {
    ++leaves;
    agree += a.Query(leaf.centre) == b.Query(leaf.centre);
  }
  ASSERT_GT(leaves, 5);
  EXPECT_GE(agree, leaves - 1);
}

}  // namespace
}  // namespace seereach
