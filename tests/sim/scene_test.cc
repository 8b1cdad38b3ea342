// Unit meshes (shipped OBJ files loaded through assimp) and vineyard row
// generation, checked against independent expectations: closed-form mesh
// counts, the generator's own output bytes, and the placement geometry
// recomputed from positions with plain vector algebra.

#include "sim/scene.h"

#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <numbers>
#include <set>
#include <string>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "sim/cultivar.h"
#include "sim/mesh_io.h"
#include "sim/tools/mesh_shapes.h"
#include "tests/support/temp_dir.h"

namespace seereach::sim {
namespace {

namespace fs = std::filesystem;

const fs::path kDataDir = fs::path(SEEREACH_SOURCE_DIR) / "data";
const fs::path kMeshDir = kDataDir / "meshes";

// ---- meshes ---------------------------------------------------------------

struct MeshExpectation {
  const char* file;
  size_t vertices;
  size_t triangles;
  double bounding_radius;
};

TEST(MeshIoTest, ShippedMeshesHaveExpectedCountsAndSize) {
  const MeshExpectation expected[] = {
      {"berry.obj", 10 * 16 + 2, 20 * 16, 1.0},  // icosahedron subdivided twice
      {"leaf.obj", 150 + 1, 150, 1.0},           // outline fan around the centre
      {"cane.obj", 2 * 12 + 2, 4 * 12, std::sqrt(2.0)},
      {"post.obj", 2 * 8 + 2, 4 * 8, std::sqrt(2.0)},
      {"ground.obj", 4, 2, std::sqrt(0.5)},
  };
  for (const MeshExpectation& e : expected) {
    const TriangleMesh mesh = LoadTriangleMesh(kMeshDir / e.file);
    EXPECT_EQ(mesh.vertices.size(), e.vertices) << e.file;
    EXPECT_EQ(mesh.triangles.size(), e.triangles) << e.file;
    EXPECT_NEAR(BoundingRadius(mesh), e.bounding_radius, 1e-5) << e.file;
    for (const Eigen::Vector3i& t : mesh.triangles) {
      for (int i = 0; i < 3; ++i) {
        ASSERT_GE(t[i], 0);
        ASSERT_LT(t[i], static_cast<int>(mesh.vertices.size()));
      }
    }
  }
}

TEST(MeshIoTest, ShippedMeshesAreWhatTheGeneratorWrites) {
  for (const ShippedMesh& m : MakeShippedMeshes()) {
    EXPECT_EQ(ReadFileBytes(kMeshDir / m.file_name), MeshToObj(m.mesh, m.comment))
        << m.file_name << " is stale: rerun seereach_make_meshes --out data/meshes";
    const TriangleMesh loaded = LoadTriangleMesh(kMeshDir / m.file_name);
    // Joining identical vertices may reorder them: match each to its nearest.
    ASSERT_EQ(loaded.vertices.size(), m.mesh.vertices.size());
    for (const Eigen::Vector3f& v : m.mesh.vertices) {
      float nearest = std::numeric_limits<float>::infinity();
      for (const Eigen::Vector3f& w : loaded.vertices) nearest = std::min(nearest, (v - w).norm());
      EXPECT_LT(nearest, 2e-6f) << m.file_name;
    }
  }
}

// The berry is closed and wound outward: its signed volume is positive and
// close to the unit sphere's, and every face normal points away from the centre.
TEST(MeshIoTest, BerryIsClosedAndOutward) {
  const TriangleMesh mesh = LoadTriangleMesh(kMeshDir / "berry.obj");
  double volume = 0.0;
  for (const Eigen::Vector3i& t : mesh.triangles) {
    const Eigen::Vector3d a = mesh.vertices[t[0]].cast<double>();
    const Eigen::Vector3d b = mesh.vertices[t[1]].cast<double>();
    const Eigen::Vector3d c = mesh.vertices[t[2]].cast<double>();
    volume += a.dot(b.cross(c)) / 6.0;
    EXPECT_GT((b - a).cross(c - a).dot(a + b + c), 0.0);
  }
  EXPECT_GT(volume, 0.95 * 4.0 / 3.0 * std::numbers::pi);
  EXPECT_LT(volume, 4.0 / 3.0 * std::numbers::pi);
}

// The leaf is flat in z = 0, faces +z, and its circumscribed disk is the
// unit disk: the outline touches it and stays inside it.
TEST(MeshIoTest, LeafIsFlatFacingPlusZInsideUnitDisk) {
  const TriangleMesh mesh = LoadTriangleMesh(kMeshDir / "leaf.obj");
  for (const Eigen::Vector3f& v : mesh.vertices) {
    EXPECT_EQ(v.z(), 0.0f);
    EXPECT_LE(v.norm(), 1.0f + 1e-6f);
  }
  double area = 0.0;
  for (const Eigen::Vector3i& t : mesh.triangles) {
    const Eigen::Vector3f n =
        (mesh.vertices[t[1]] - mesh.vertices[t[0]]).cross(mesh.vertices[t[2]] - mesh.vertices[t[0]]);
    EXPECT_GT(n.z(), 0.0f);
    area += 0.5 * n.z();
  }
  // Lobed, so it covers part of its disk, not all of it.
  EXPECT_GT(area, 0.5 * std::numbers::pi);
  EXPECT_LT(area, 0.8 * std::numbers::pi);
}

// A file with several parts (and quads) loads as one triangle mesh.
TEST(MeshIoTest, MultiPartFileIsMergedAndTriangulated) {
  const test_support::TempDir tmp_dir("seereach-scene-multi");
  const fs::path path = tmp_dir.path() / "two_parts.obj";
  AtomicWriteFile(path,
                  "o first\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n"
                  "o second\nv 0 0 2\nv 1 0 2\nv 0 1 2\nf 5 6 7\n");
  const TriangleMesh mesh = LoadTriangleMesh(path);
  EXPECT_EQ(mesh.vertices.size(), 7u);
  EXPECT_EQ(mesh.triangles.size(), 3u);
  double area = 0.0;
  for (const Eigen::Vector3i& t : mesh.triangles) {
    area += 0.5 * (mesh.vertices[t[1]] - mesh.vertices[t[0]]).cross(mesh.vertices[t[2]] - mesh.vertices[t[0]]).norm();
  }
  EXPECT_NEAR(area, 1.5, 1e-6);
  EXPECT_NEAR(BoundingRadius(mesh), std::sqrt(5.0), 1e-6);
}

TEST(MeshIoTest, MissingMeshNamesTheFile) {
  const test_support::TempDir tmp_dir("seereach-scene-missing");
  const fs::path path = tmp_dir.path() / "absent.obj";
  try {
    LoadTriangleMesh(path);
    FAIL() << "no InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues()[0].file, path.string());
  }
}

TEST(MeshIoTest, CorruptMeshNamesTheFile) {
  const test_support::TempDir tmp_dir("seereach-scene-corrupt");
  const fs::path dir = tmp_dir.path();
  const std::pair<const char*, const char*> cases[] = {
      {"empty.obj", ""},
      {"garbage.obj", "\x01\x02\x03 not a mesh at all \xff\xfe\n"},
      {"bad_index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"},
      {"no_faces.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n"},
      {"unknown.xyz123", "v 0 0 0\n"},
  };
  for (const auto& [name, text] : cases) {
    const fs::path path = dir / name;
    AtomicWriteFile(path, text);
    try {
      LoadTriangleMesh(path);
      FAIL() << "no InputError for " << name;
    } catch (const InputError& e) {
      EXPECT_EQ(e.issues()[0].file, path.string()) << name;
    }
  }
}

// ---- scenes ---------------------------------------------------------------

Cultivar Load(const std::string& name) { return LoadCultivar(name, kDataDir); }

SceneOptions Options(int num_bunches, uint64_t seed) {
  SceneOptions options;
  options.num_bunches = num_bunches;
  options.seed = seed;
  return options;
}

void ExpectSameScene(const VineyardScene& a, const VineyardScene& b) {
  ASSERT_EQ(a.bunches.size(), b.bunches.size());
  for (size_t k = 0; k < a.bunches.size(); ++k) {
    const Bunch& x = a.bunches[k];
    const Bunch& y = b.bunches[k];
    EXPECT_EQ(x.centre_world, y.centre_world);
    EXPECT_EQ(x.radius_m, y.radius_m);
    EXPECT_EQ(x.approach_dir_world, y.approach_dir_world);
    EXPECT_EQ(x.peduncle.cut_point_world, y.peduncle.cut_point_world);
    ASSERT_EQ(x.berries.size(), y.berries.size());
    for (size_t i = 0; i < x.berries.size(); ++i) {
      EXPECT_EQ(x.berries[i].centre_world, y.berries[i].centre_world);
      EXPECT_EQ(x.berries[i].radius_m, y.berries[i].radius_m);
    }
  }
  ASSERT_EQ(a.leaves.size(), b.leaves.size());
  for (size_t j = 0; j < a.leaves.size(); ++j) {
    EXPECT_EQ(a.leaves[j].centre_world, b.leaves[j].centre_world);
    EXPECT_EQ(a.leaves[j].normal_world, b.leaves[j].normal_world);
    EXPECT_EQ(a.leaves[j].radius_m, b.leaves[j].radius_m);
    EXPECT_EQ(a.leaves[j].bunch_id, b.leaves[j].bunch_id);
  }
  ASSERT_EQ(a.render.objects.size(), b.render.objects.size());
  for (size_t i = 0; i < a.render.objects.size(); ++i) {
    const RenderObject& x = a.render.objects[i];
    const RenderObject& y = b.render.objects[i];
    EXPECT_EQ(x.world_from_object.matrix(), y.world_from_object.matrix());
    EXPECT_EQ(x.instance_id, y.instance_id);
    EXPECT_EQ(x.semantic, y.semantic);
    EXPECT_EQ(x.albedo, y.albedo);
    EXPECT_EQ(x.mesh->vertices.size(), y.mesh->vertices.size());
  }
}

TEST(SceneTest, SameSeedSameSceneOtherSeedOtherScene) {
  const Cultivar cultivar = Load("medium_leaf");
  const VineyardScene a = GenerateVineyardRow(cultivar, Options(6, 42));
  const VineyardScene b = GenerateVineyardRow(cultivar, Options(6, 42));
  ExpectSameScene(a, b);
  const VineyardScene c = GenerateVineyardRow(cultivar, Options(6, 43));
  int differing = 0;
  for (size_t k = 0; k < a.bunches.size(); ++k) {
    if (a.bunches[k].centre_world != c.bunches[k].centre_world) ++differing;
  }
  EXPECT_EQ(differing, 6);
  EXPECT_NE(a.leaves[0].centre_world, c.leaves[0].centre_world);
}

// Adding bunches does not move the leaves of a bunch relative to it, since
// each bunch draws from its own stream (only the slot position changes).
TEST(SceneTest, BunchStreamsAreIndependentOfCount) {
  const Cultivar cultivar = Load("small_leaf_sparse");
  SceneOptions options = Options(3, 5);
  options.canopy = false;
  const VineyardScene a = GenerateVineyardRow(cultivar, options);
  options.num_bunches = 4;
  const VineyardScene b = GenerateVineyardRow(cultivar, options);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(a.bunches[k].radius_m, b.bunches[k].radius_m);
    EXPECT_EQ(a.bunches[k].berries.size(), b.bunches[k].berries.size());
    EXPECT_EQ(a.bunches[k].approach_dir_world, b.bunches[k].approach_dir_world);
  }
}

TEST(SceneTest, BerriesLieInsideTheirBunch) {
  for (const char* name : {"small_leaf_sparse", "medium_leaf", "large_leaf_dense"}) {
    const Cultivar cultivar = Load(name);
    const VineyardScene scene = GenerateVineyardRow(cultivar, Options(8, 11));
    for (const Bunch& bunch : scene.bunches) {
      EXPECT_GE(bunch.radius_m, cultivar.bunch.radius_m.min);
      EXPECT_LE(bunch.radius_m, cultivar.bunch.radius_m.max);
      const int n = static_cast<int>(bunch.berries.size());
      EXPECT_GE(n, cultivar.bunch.berry_count.min);
      EXPECT_LE(n, cultivar.bunch.berry_count.max);
      for (const Berry& berry : bunch.berries) {
        EXPECT_LE((berry.centre_world - bunch.centre_world).norm() + berry.radius_m, bunch.radius_m + 1e-12)
            << name << " bunch " << bunch.id;
      }
      // The cut point is on the peduncle, above the bunch.
      const Peduncle& p = bunch.peduncle;
      EXPECT_NEAR((p.cut_point_world - p.top_world).norm() + (p.bottom_world - p.cut_point_world).norm(),
                  (p.bottom_world - p.top_world).norm(), 1e-12);
      EXPECT_GT(p.cut_point_world.z(), bunch.centre_world.z() + bunch.radius_m);
      EXPECT_NEAR((bunch.centre_world - p.bottom_world).norm(), bunch.radius_m, 1e-12);
      EXPECT_EQ(p.cut_zone_radius_m, cultivar.bunch.cut_zone_radius_m);
      // Approach from the robot side (+y) towards the row.
      EXPECT_NEAR(bunch.approach_dir_world.norm(), 1.0, 1e-12);
      EXPECT_GT(-bunch.approach_dir_world.y(), 0.85);
    }
  }
}

TEST(SceneTest, LeafPlacementReproducesSampledOffsetAndDistance) {
  const Cultivar cultivar = Load("large_leaf_dense");
  const VineyardScene scene = GenerateVineyardRow(cultivar, Options(10, 3));
  int bunch_leaves = 0;
  for (const Leaf& leaf : scene.leaves) {
    EXPECT_NEAR(leaf.normal_world.norm(), 1.0, 1e-12);
    if (!leaf.bunch_id) continue;
    ++bunch_leaves;
    const Bunch& bunch = scene.bunches.at(*leaf.bunch_id);
    const Eigen::Vector3d& B = bunch.centre_world;
    const Eigen::Vector3d& P = leaf.centre_world;
    const Eigen::Vector3d& u = bunch.approach_dir_world;
    const double L = (B - P).dot(u);
    const double dL = ((P - B) - (P - B).dot(u) * u).norm();
    ASSERT_TRUE(leaf.placed_distance_m && leaf.placed_offset_m);
    EXPECT_NEAR(L, *leaf.placed_distance_m, 1e-12);
    EXPECT_NEAR(dL, *leaf.placed_offset_m, 1e-12);
    EXPECT_GE(L, cultivar.leaves.distance_m.min);
    EXPECT_LE(L, cultivar.leaves.distance_m.max);
    EXPECT_GE(dL, cultivar.leaves.offset_m.min - 1e-12);
    EXPECT_LE(dL, cultivar.leaves.offset_m.max + 1e-12);
    EXPECT_GE(leaf.radius_m, cultivar.leaves.radius_m.min);
    EXPECT_LE(leaf.radius_m, cultivar.leaves.radius_m.max);
    // Roughly facing the robot.
    EXPECT_GT(leaf.normal_world.dot(-u), 0.0);
  }
  EXPECT_EQ(bunch_leaves, scene.summary.num_bunch_leaves);
}

// All three regimes occur, and the summary counts them as docs/design.md §2
// defines them.
TEST(SceneTest, AllRegimesOccur) {
  for (const char* name : {"small_leaf_sparse", "medium_leaf", "large_leaf_dense"}) {
    const VineyardScene scene = GenerateVineyardRow(Load(name), Options(30, 9));
    int near = 0, lateral = 0, distant = 0;
    for (const Leaf& leaf : scene.leaves) {
      if (!leaf.bunch_id) continue;
      const Bunch& bunch = scene.bunches[*leaf.bunch_id];
      const Eigen::Vector3d d = leaf.centre_world - bunch.centre_world;
      const Eigen::Vector3d& u = bunch.approach_dir_world;
      const double offset = (d - d.dot(u) * u).norm();
      if (offset <= leaf.radius_m) {
        ++near;
      } else if (offset < bunch.radius_m + leaf.radius_m) {
        ++lateral;
      } else {
        ++distant;
      }
    }
    EXPECT_GT(near, 0) << name;
    EXPECT_GT(lateral, 0) << name;
    EXPECT_GT(distant, 0) << name;
    EXPECT_EQ(near, scene.summary.leaves_near_axis) << name;
    EXPECT_EQ(lateral, scene.summary.leaves_lateral) << name;
    EXPECT_EQ(distant, scene.summary.leaves_distant) << name;
  }
}

TEST(SceneTest, CountsMatchOptionsAndCultivar) {
  for (const char* name : {"small_leaf_sparse", "medium_leaf", "large_leaf_dense"}) {
    const Cultivar cultivar = Load(name);
    const VineyardScene scene = GenerateVineyardRow(cultivar, Options(12, 21));
    const VineyardSceneSummary& s = scene.summary;
    EXPECT_EQ(scene.bunches.size(), 12u);
    EXPECT_EQ(s.num_bunches, 12);
    EXPECT_EQ(scene.cultivar, name);
    std::map<int, int> per_bunch;
    int canopy = 0;
    for (const Leaf& leaf : scene.leaves) {
      if (leaf.bunch_id) {
        ++per_bunch[*leaf.bunch_id];
      } else {
        ++canopy;
      }
    }
    for (int k = 0; k < 12; ++k) {
      EXPECT_GE(per_bunch[k], cultivar.leaves.per_bunch.min) << name;
      EXPECT_LE(per_bunch[k], cultivar.leaves.per_bunch.max) << name;
    }
    const long requested = std::lround(cultivar.canopy.leaves_per_m * s.row_length_m);
    EXPECT_EQ(s.canopy_leaves_dropped, 0) << name;
    EXPECT_EQ(canopy, requested) << name;
    EXPECT_EQ(canopy, s.num_canopy_leaves);
    EXPECT_EQ(s.leaves_near_axis + s.leaves_lateral + s.leaves_distant, s.num_bunch_leaves);
    EXPECT_EQ(s.row_length_m, cultivar.trellis.row_length_m);
    EXPECT_FALSE(s.row_extended);
    // Posts at both ends, at most post_spacing apart: 6 m / 5 m -> 0, 3, 6 m.
    ASSERT_EQ(scene.posts.size(), 3u);
    EXPECT_EQ(scene.posts[0].base_world.x(), 0.0);
    EXPECT_NEAR(scene.posts[1].base_world.x(), 3.0, 1e-12);
    EXPECT_NEAR(scene.posts[2].base_world.x(), 6.0, 1e-12);
    // One cordon plus the shoots.
    EXPECT_EQ(scene.canes.size(),
              1u + static_cast<size_t>(std::floor(s.row_length_m / cultivar.trellis.shoot_spacing_m)));
    int berries = 0;
    for (const Bunch& b : scene.bunches) berries += static_cast<int>(b.berries.size());
    EXPECT_EQ(berries, s.num_berries);
    // Berries, a rachis and a peduncle per bunch, leaves, canes, posts, ground.
    EXPECT_EQ(scene.render.objects.size(), static_cast<size_t>(berries + 2 * 12) + scene.leaves.size() +
                                               scene.canes.size() + scene.posts.size() + 1);
    EXPECT_EQ(s.num_render_objects, static_cast<int>(scene.render.objects.size()));
  }
  SceneOptions no_canopy = Options(4, 1);
  no_canopy.canopy = false;
  no_canopy.ground = false;
  const VineyardScene bare = GenerateVineyardRow(Load("medium_leaf"), no_canopy);
  EXPECT_EQ(bare.summary.num_canopy_leaves, 0);
  EXPECT_EQ(static_cast<int>(bare.leaves.size()), bare.summary.num_bunch_leaves);
  for (const RenderObject& o : bare.render.objects) EXPECT_NE(o.semantic, SemanticClass::kGround);
}

TEST(SceneTest, RowGrowsToHoldManyBunches) {
  const Cultivar cultivar = Load("small_leaf_sparse");
  SceneOptions options = Options(40, 2);
  options.canopy = false;
  const VineyardScene scene = GenerateVineyardRow(cultivar, options);
  EXPECT_TRUE(scene.summary.row_extended);
  EXPECT_GT(scene.summary.row_length_m, cultivar.trellis.row_length_m);
  // Neighbouring bunch spheres never overlap.
  for (size_t k = 1; k < scene.bunches.size(); ++k) {
    const Bunch& a = scene.bunches[k - 1];
    const Bunch& b = scene.bunches[k];
    EXPECT_GT((a.centre_world - b.centre_world).norm(), a.radius_m + b.radius_m);
  }
}

// Canopy leaves stay out of every bunch's approach corridor: none lies in
// front of a bunch (L > 0) within r_B + r_L of its axis.
TEST(SceneTest, CanopyLeavesStayOutOfApproachCorridors) {
  const VineyardScene scene = GenerateVineyardRow(Load("large_leaf_dense"), Options(10, 4));
  int canopy = 0;
  for (const Leaf& leaf : scene.leaves) {
    if (leaf.bunch_id) continue;
    ++canopy;
    EXPECT_FALSE(leaf.placed_offset_m.has_value());
    for (const Bunch& bunch : scene.bunches) {
      const Eigen::Vector3d d = leaf.centre_world - bunch.centre_world;
      const Eigen::Vector3d& u = bunch.approach_dir_world;
      const double L = -d.dot(u);
      const double offset = (d - d.dot(u) * u).norm();
      EXPECT_FALSE(L > 0.0 && offset < bunch.radius_m + leaf.radius_m) << "canopy leaf " << leaf.id;
      EXPECT_GE(d.norm(), bunch.radius_m + leaf.radius_m);
    }
  }
  EXPECT_GT(canopy, 100);
}

// Every entity has its documented instance id, each id belongs to exactly
// one entity, and berries and rachis of a bunch share the bunch's id.
TEST(SceneTest, InstanceIdsFollowTheScheme) {
  const VineyardScene scene = GenerateVineyardRow(Load("medium_leaf"), Options(7, 8));
  std::map<int32_t, std::multiset<SemanticClass>> classes_by_id;
  for (const RenderObject& o : scene.render.objects) {
    ASSERT_GT(o.instance_id, 0);
    ASSERT_LT(o.instance_id, 65536);
    classes_by_id[o.instance_id].insert(o.semantic);
  }
  std::set<int32_t> expected_ids;
  for (const Bunch& b : scene.bunches) {
    EXPECT_EQ(b.instance_id, kBunchInstanceBase + b.id);
    EXPECT_EQ(b.peduncle.instance_id, kPeduncleInstanceBase + b.id);
    const auto& classes = classes_by_id[b.instance_id];
    EXPECT_EQ(classes.count(SemanticClass::kBerry), b.berries.size());
    EXPECT_EQ(classes.count(SemanticClass::kRachis), 1u);
    EXPECT_EQ(classes.size(), b.berries.size() + 1);
    EXPECT_EQ(classes_by_id[b.peduncle.instance_id], std::multiset<SemanticClass>{SemanticClass::kPeduncle});
    expected_ids.insert({b.instance_id, b.peduncle.instance_id});
  }
  for (size_t j = 0; j < scene.leaves.size(); ++j) {
    const Leaf& leaf = scene.leaves[j];
    EXPECT_EQ(leaf.id, static_cast<int>(j));
    EXPECT_EQ(leaf.instance_id, kLeafInstanceBase + leaf.id);
    EXPECT_EQ(classes_by_id[leaf.instance_id], std::multiset<SemanticClass>{SemanticClass::kLeaf});
    expected_ids.insert(leaf.instance_id);
  }
  // Bunch leaves come first, in bunch order.
  int last_bunch = -1;
  bool seen_canopy = false;
  for (const Leaf& leaf : scene.leaves) {
    if (leaf.bunch_id) {
      EXPECT_FALSE(seen_canopy);
      EXPECT_GE(*leaf.bunch_id, last_bunch);
      last_bunch = *leaf.bunch_id;
    } else {
      seen_canopy = true;
    }
  }
  for (const Cane& c : scene.canes) {
    EXPECT_EQ(c.instance_id, kCaneInstanceBase + c.id);
    EXPECT_EQ(classes_by_id[c.instance_id], std::multiset<SemanticClass>{SemanticClass::kCane});
    expected_ids.insert(c.instance_id);
  }
  for (const Post& p : scene.posts) {
    EXPECT_EQ(p.instance_id, kPostInstanceBase + p.id);
    EXPECT_EQ(classes_by_id[p.instance_id], std::multiset<SemanticClass>{SemanticClass::kPost});
    expected_ids.insert(p.instance_id);
  }
  EXPECT_EQ(classes_by_id[kGroundInstanceId], std::multiset<SemanticClass>{SemanticClass::kGround});
  expected_ids.insert(kGroundInstanceId);
  EXPECT_EQ(expected_ids.size(), classes_by_id.size());
}

// The render objects put the unit meshes where the semantic truth says.
TEST(SceneTest, RenderObjectsMatchSemanticTruth) {
  const VineyardScene scene = GenerateVineyardRow(Load("small_leaf_sparse"), Options(3, 6));
  std::map<int32_t, const Leaf*> leaf_by_id;
  for (const Leaf& leaf : scene.leaves) leaf_by_id[leaf.instance_id] = &leaf;
  size_t berry_index = 0;
  int32_t current_bunch = -1;
  for (const RenderObject& o : scene.render.objects) {
    ASSERT_TRUE(o.mesh != nullptr);
    for (int i = 0; i < 3; ++i) {
      EXPECT_GE(o.albedo[i], 0.0f);
      EXPECT_LE(o.albedo[i], 1.0f);
    }
    if (o.semantic == SemanticClass::kBerry) {
      if (o.instance_id != current_bunch) {
        current_bunch = o.instance_id;
        berry_index = 0;
      }
      const Berry& berry = scene.bunches[o.instance_id - kBunchInstanceBase].berries[berry_index++];
      EXPECT_LT((o.world_from_object * Eigen::Vector3d::Zero() - berry.centre_world).norm(), 1e-12);
      double max_r = 0.0;
      for (const Eigen::Vector3f& v : o.mesh->vertices) {
        max_r = std::max(max_r, (o.world_from_object * v.cast<double>() - berry.centre_world).norm());
      }
      EXPECT_NEAR(max_r, berry.radius_m, 1e-6);
    } else if (o.semantic == SemanticClass::kLeaf) {
      const Leaf& leaf = *leaf_by_id.at(o.instance_id);
      EXPECT_LT((o.world_from_object * Eigen::Vector3d::Zero() - leaf.centre_world).norm(), 1e-12);
      const Eigen::Vector3d normal = (o.world_from_object.linear() * Eigen::Vector3d::UnitZ()).normalized();
      EXPECT_LT((normal - leaf.normal_world).norm(), 1e-9);
      // The mesh's circumscribed disk is the leaf's disk of radius r_L.
      double max_r = 0.0;
      for (const Eigen::Vector3f& v : o.mesh->vertices) {
        const Eigen::Vector3d w = o.world_from_object * v.cast<double>() - leaf.centre_world;
        EXPECT_LT(std::abs(w.dot(leaf.normal_world)), 1e-9);
        max_r = std::max(max_r, w.norm());
      }
      EXPECT_NEAR(max_r, leaf.radius_m, 1e-6);
    }
  }
  // Peduncle objects run from the cordon attachment to the bunch top.
  for (const Bunch& b : scene.bunches) {
    for (const RenderObject& o : scene.render.objects) {
      if (o.instance_id != b.peduncle.instance_id) continue;
      EXPECT_LT((o.world_from_object * Eigen::Vector3d::Zero() - b.peduncle.top_world).norm(), 1e-12);
      EXPECT_LT((o.world_from_object * Eigen::Vector3d::UnitZ() - b.peduncle.bottom_world).norm(), 1e-12);
    }
  }
}

TEST(SceneTest, InvalidOptionsAreUsageErrors) {
  const Cultivar cultivar = Load("medium_leaf");
  std::string error;
  SceneOptions options = Options(0, 1);
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_THROW(GenerateVineyardRow(cultivar, options), UsageError);
  options = Options(3, 1);
  options.approach_yaw_sd_rad = -0.1;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_THROW(GenerateVineyardRow(cultivar, options), UsageError);
  EXPECT_TRUE(Options(3, 1).IsValid(&error));
}

TEST(SceneTest, MissingMeshAtGenerationNamesTheMeshFile) {
  Cultivar cultivar = Load("medium_leaf");
  const test_support::TempDir tmp_dir("seereach-scene-generation");
  const fs::path dir = tmp_dir.path();
  cultivar.meshes.leaf = dir / "removed_leaf.obj";
  try {
    GenerateVineyardRow(cultivar, Options(2, 1));
    FAIL() << "no InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues()[0].file, cultivar.meshes.leaf.string());
  }
  AtomicWriteFile(dir / "corrupt_berry.obj", "v 0 0 0\nf 1 2 3\n");
  cultivar = Load("medium_leaf");
  cultivar.meshes.berry = dir / "corrupt_berry.obj";
  EXPECT_THROW(GenerateVineyardRow(cultivar, Options(2, 1)), InputError);
}

}  // namespace
}  // namespace seereach::sim
