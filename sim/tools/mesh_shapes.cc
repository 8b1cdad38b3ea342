#include "sim/tools/mesh_shapes.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <utility>

#include <fmt/format.h>

#include "core/atomic_file.h"
#include "core/error.h"

namespace seereach::sim {
namespace {

constexpr double kPi = std::numbers::pi;

// Angle difference wrapped into (-pi, pi].
double WrapAngle(double a) {
  a = std::fmod(a + kPi, 2.0 * kPi);
  if (a < 0) a += 2.0 * kPi;
  return a - kPi;
}

// Rounds to the precision written in OBJ and turns -0 into +0, so the text
// does not depend on the sign of values that round to zero.
double Canonical(float v) {
  const double r = std::round(static_cast<double>(v) * 1e6) / 1e6;
  return r == 0.0 ? 0.0 : r;
}

}  // namespace

TriangleMesh MakeIcosphere(int subdivisions) {
  SEEREACH_CHECK(subdivisions >= 0 && subdivisions <= 6, "icosphere subdivisions out of range");
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Eigen::Vector3d> v = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                                    {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  for (Eigen::Vector3d& p : v) p.normalize();
  std::vector<Eigen::Vector3i> f = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                                    {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                                    {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (int level = 0; level < subdivisions; ++level) {
    std::map<std::pair<int, int>, int> midpoint;
    auto mid = [&](int a, int b) {
      const std::pair<int, int> key(std::min(a, b), std::max(a, b));
      auto it = midpoint.find(key);
      if (it != midpoint.end()) return it->second;
      v.push_back((v[a] + v[b]).normalized());
      const int id = static_cast<int>(v.size()) - 1;
      midpoint.emplace(key, id);
      return id;
    };
    std::vector<Eigen::Vector3i> next;
    next.reserve(f.size() * 4);
    for (const Eigen::Vector3i& tri : f) {
      const int a = mid(tri[0], tri[1]);
      const int b = mid(tri[1], tri[2]);
      const int c = mid(tri[2], tri[0]);
      next.emplace_back(tri[0], a, c);
      next.emplace_back(tri[1], b, a);
      next.emplace_back(tri[2], c, b);
      next.emplace_back(a, b, c);
    }
    f = std::move(next);
  }
  TriangleMesh mesh;
  for (const Eigen::Vector3d& p : v) mesh.vertices.push_back(p.cast<float>());
  mesh.triangles = std::move(f);
  return mesh;
}

TriangleMesh MakeGrapeLeaf(int outline_points) {
  SEEREACH_CHECK(outline_points >= 10, "leaf outline needs at least 10 points");
  // Polar outline r(theta): five palmate lobes (the middle one along +y),
  // a tooth ripple of six teeth per lobe, a deep petiolar sinus along -y
  // where the stalk attaches, and the top lobe a little longer than the
  // side lobes. Sampling starts at the top-lobe tip (theta = pi/2).
  std::vector<double> radius(outline_points);
  std::vector<double> theta(outline_points);
  for (int i = 0; i < outline_points; ++i) {
    theta[i] = kPi / 2.0 + 2.0 * kPi * i / outline_points;
    const double from_tip = theta[i] - kPi / 2.0;
    const double sinus = WrapAngle(theta[i] + kPi / 2.0);
    // Broad lobes with narrow sinuses between them: a square root of the
    // raised cosine keeps the lobe tips wide.
    const double lobe = std::sqrt(std::max(0.0, 0.5 * (1.0 + std::cos(5.0 * from_tip))));
    radius[i] =
        (0.60 + 0.36 * lobe + 0.025 * std::cos(30.0 * from_tip) - 0.28 * std::exp(-(sinus * sinus) / (0.18 * 0.18))) *
        (1.0 + 0.05 * std::sin(theta[i]));
  }
  const double max_radius = *std::max_element(radius.begin(), radius.end());
  TriangleMesh mesh;
  mesh.vertices.emplace_back(0.0f, 0.0f, 0.0f);
  for (int i = 0; i < outline_points; ++i) {
    const double r = radius[i] / max_radius;
    mesh.vertices.emplace_back(static_cast<float>(r * std::cos(theta[i])), static_cast<float>(r * std::sin(theta[i])),
                               0.0f);
  }
  for (int i = 0; i < outline_points; ++i) {
    mesh.triangles.emplace_back(0, 1 + i, 1 + (i + 1) % outline_points);
  }
  return mesh;
}

namespace {

TriangleMesh MakeCappedPrism(int sides, double angle_offset) {
  TriangleMesh mesh;
  for (int ring = 0; ring < 2; ++ring) {
    for (int i = 0; i < sides; ++i) {
      const double a = angle_offset + 2.0 * kPi * i / sides;
      mesh.vertices.emplace_back(static_cast<float>(std::cos(a)), static_cast<float>(std::sin(a)),
                                 static_cast<float>(ring));
    }
  }
  const int bottom_centre = 2 * sides;
  const int top_centre = 2 * sides + 1;
  mesh.vertices.emplace_back(0.0f, 0.0f, 0.0f);
  mesh.vertices.emplace_back(0.0f, 0.0f, 1.0f);
  for (int i = 0; i < sides; ++i) {
    const int j = (i + 1) % sides;
    const int b0 = i, b1 = j, t0 = sides + i, t1 = sides + j;
    mesh.triangles.emplace_back(b0, b1, t1);
    mesh.triangles.emplace_back(b0, t1, t0);
    mesh.triangles.emplace_back(bottom_centre, b1, b0);
    mesh.triangles.emplace_back(top_centre, t0, t1);
  }
  return mesh;
}

}  // namespace

TriangleMesh MakeCylinder(int segments) {
  SEEREACH_CHECK(segments >= 3, "cylinder needs at least 3 segments");
  return MakeCappedPrism(segments, 0.0);
}

TriangleMesh MakePrism(int sides) {
  SEEREACH_CHECK(sides >= 3, "prism needs at least 3 sides");
  // Turned by half a side so that faces, not edges, face the row axes.
  return MakeCappedPrism(sides, kPi / sides);
}

TriangleMesh MakeGroundSquare() {
  TriangleMesh mesh;
  mesh.vertices = {{-0.5f, -0.5f, 0.0f}, {0.5f, -0.5f, 0.0f}, {0.5f, 0.5f, 0.0f}, {-0.5f, 0.5f, 0.0f}};
  mesh.triangles = {{0, 1, 2}, {0, 2, 3}};
  return mesh;
}

std::string MeshToObj(const TriangleMesh& mesh, const std::string& comment) {
  std::string out = "# " + comment + "\n# generated by seereach_make_meshes (sim/tools/mesh_shapes.cc)\n";
  out += fmt::format("# {} vertices, {} triangles\n", mesh.vertices.size(), mesh.triangles.size());
  for (const Eigen::Vector3f& p : mesh.vertices) {
    out += fmt::format("v {:.6f} {:.6f} {:.6f}\n", Canonical(p.x()), Canonical(p.y()), Canonical(p.z()));
  }
  for (const Eigen::Vector3i& t : mesh.triangles) {
    out += fmt::format("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
  }
  return out;
}

std::vector<ShippedMesh> MakeShippedMeshes() {
  std::vector<ShippedMesh> meshes;
  meshes.push_back({"berry.obj", "seereach berry: icosphere (2 subdivisions), radius 1", MakeIcosphere(2)});
  meshes.push_back({"leaf.obj", "seereach grape leaf: five lobes in the xy plane, normal +z, circumscribed radius 1",
                    MakeGrapeLeaf(150)});
  meshes.push_back({"cane.obj", "seereach cane segment: cylinder, radius 1, z from 0 to 1, capped", MakeCylinder(12)});
  meshes.push_back(
      {"post.obj", "seereach trellis post: octagonal prism, circumradius 1, z from 0 to 1, capped", MakePrism(8)});
  meshes.push_back(
      {"ground.obj", "seereach ground tile: square [-0.5, 0.5]^2 at z = 0, normal +z", MakeGroundSquare()});
  return meshes;
}

void WriteShippedMeshes(const std::filesystem::path& dir) {
  for (const ShippedMesh& m : MakeShippedMeshes()) {
    AtomicWriteFile(dir / m.file_name, MeshToObj(m.mesh, m.comment));
  }
}

}  // namespace seereach::sim
