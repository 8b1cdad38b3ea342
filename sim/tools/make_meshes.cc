// Writes the shipped unit meshes (data/meshes/*.obj). Run after changing
// sim/tools/mesh_shapes.cc; scene_test checks the committed files match.
//
//   seereach_make_meshes --out data/meshes

#include <cstdio>
#include <exception>

#include <CLI/CLI.hpp>

#include "sim/tools/mesh_shapes.h"

int main(int argc, char** argv) {
  CLI::App app{"Write the seereach unit meshes as OBJ files"};
  std::string out_dir;
  app.add_option("--out", out_dir, "output directory")->required();
  CLI11_PARSE(app, argc, argv);
  try {
    seereach::sim::WriteShippedMeshes(out_dir);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
