#pragma once
// Loads triangle meshes through assimp (OBJ, PLY, STL, glTF, ... whatever
// the installed assimp reads). Assimp stays inside mesh_io.cc; the rest of
// the simulator sees only sim::TriangleMesh.
//
// Polygons are triangulated and identical vertices joined, so an OBJ written
// by sim/tools/mesh_shapes.cc loads back with its own vertex and triangle
// counts. Node transforms of multi-part files are applied, and every part is
// merged into one mesh.

#include <filesystem>
#include <memory>

#include "sim/render_scene.h"

namespace seereach::sim {

// Throws InputError naming `path` when the file is missing, unreadable,
// corrupt, holds no triangles, or has non-finite vertices.
TriangleMesh LoadTriangleMesh(const std::filesystem::path& path);

// Largest distance of a vertex from the mesh-frame origin.
double BoundingRadius(const TriangleMesh& mesh);

}  // namespace seereach::sim
