#include "sim/mesh_io.h"

#include <algorithm>
#include <cmath>
#include <string>

#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <assimp/Importer.hpp>

#include "core/error.h"

namespace seereach::sim {
namespace {

void AppendNode(const aiScene& scene, const aiNode& node, const aiMatrix4x4& file_from_parent, TriangleMesh* out) {
  const aiMatrix4x4 file_from_node = file_from_parent * node.mTransformation;
  for (unsigned int m = 0; m < node.mNumMeshes; ++m) {
    const aiMesh& mesh = *scene.mMeshes[node.mMeshes[m]];
    const int base = static_cast<int>(out->vertices.size());
    for (unsigned int v = 0; v < mesh.mNumVertices; ++v) {
      const aiVector3D p = file_from_node * mesh.mVertices[v];
      out->vertices.emplace_back(p.x, p.y, p.z);
    }
    for (unsigned int f = 0; f < mesh.mNumFaces; ++f) {
      const aiFace& face = mesh.mFaces[f];
      // Points and lines left after triangulation carry no surface.
      if (face.mNumIndices != 3) continue;
      out->triangles.emplace_back(base + static_cast<int>(face.mIndices[0]), base + static_cast<int>(face.mIndices[1]),
                                  base + static_cast<int>(face.mIndices[2]));
    }
  }
  for (unsigned int c = 0; c < node.mNumChildren; ++c) {
    AppendNode(scene, *node.mChildren[c], file_from_node, out);
  }
}

}  // namespace

TriangleMesh LoadTriangleMesh(const std::filesystem::path& path) {
  const std::string file = path.string();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw InputError(Issue{file, "", "", "mesh file does not exist or is not a regular file"});
  }
  Assimp::Importer importer;
  // ValidateDataStructure makes assimp fail on out-of-range face indices
  // instead of handing them on.
  const aiScene* scene = importer.ReadFile(file, aiProcess_Triangulate | aiProcess_JoinIdenticalVertices |
                                                     aiProcess_SortByPType | aiProcess_ValidateDataStructure);
  if (scene == nullptr) {
    throw InputError(Issue{file, "", "", std::string("cannot read mesh: ") + importer.GetErrorString()});
  }
  if ((scene->mFlags & AI_SCENE_FLAGS_INCOMPLETE) != 0 || scene->mRootNode == nullptr) {
    throw InputError(Issue{file, "", "", "mesh file is incomplete"});
  }
  TriangleMesh mesh;
  AppendNode(*scene, *scene->mRootNode, aiMatrix4x4(), &mesh);
  if (mesh.triangles.empty()) {
    throw InputError(Issue{file, "", "", "mesh file holds no triangles"});
  }
  for (const Eigen::Vector3f& p : mesh.vertices) {
    if (!p.allFinite()) throw InputError(Issue{file, "", "", "mesh has a non-finite vertex"});
  }
  return mesh;
}

double BoundingRadius(const TriangleMesh& mesh) {
  double r = 0.0;
  for (const Eigen::Vector3f& p : mesh.vertices) r = std::max(r, static_cast<double>(p.norm()));
  return r;
}

}  // namespace seereach::sim
