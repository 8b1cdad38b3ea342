#pragma once
// The procedural shapes behind the shipped meshes in data/meshes/. The
// simulator loads those OBJ files through assimp (sim/mesh_io.h) like any
// user-supplied mesh; these builders exist so the shipped files can be
// regenerated (seereach_make_meshes) and checked byte for byte in tests.
//
// Every shape is in unit size, so one mesh serves every object of its kind
// and the per-object size goes into world_from_object:
//   berry   icosphere, radius 1, centred at the origin
//   leaf    flat five-lobed grape leaf in the local xy plane, normal +z,
//           centred at the origin; its circumscribed disk has radius 1
//           (the outline touches the unit circle at the tip of the top lobe)
//   cane    cylinder, radius 1, from z = 0 to z = 1, capped
//   post    octagonal prism, circumradius 1, from z = 0 to z = 1, capped
//   ground  square [-0.5, 0.5]^2 at z = 0, normal +z

#include <filesystem>
#include <string>
#include <vector>

#include "sim/render_scene.h"

namespace seereach::sim {

// Subdivisions of an icosahedron; level n has 10*4^n + 2 vertices.
TriangleMesh MakeIcosphere(int subdivisions);
// `outline_points` samples of the leaf outline, fanned from the centre.
TriangleMesh MakeGrapeLeaf(int outline_points);
TriangleMesh MakeCylinder(int segments);
TriangleMesh MakePrism(int sides);
TriangleMesh MakeGroundSquare();

// Wavefront OBJ text with fixed formatting ("v x y z" at 6 decimals, 1-based
// "f a b c"), so the same mesh always gives the same bytes.
std::string MeshToObj(const TriangleMesh& mesh, const std::string& comment);

// The shipped set, by file name ("berry.obj", "leaf.obj", "cane.obj",
// "post.obj", "ground.obj").
struct ShippedMesh {
  std::string file_name;
  std::string comment;
  TriangleMesh mesh;
};
std::vector<ShippedMesh> MakeShippedMeshes();

// Writes every shipped mesh into `dir` (atomically, one file each).
void WriteShippedMeshes(const std::filesystem::path& dir);

}  // namespace seereach::sim
