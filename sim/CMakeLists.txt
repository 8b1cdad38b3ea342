add_library(seereach_sim
  renderer.cc
  embree_packet.cc
  srgb.cc
  visibility.cc
  cultivar.cc
  mesh_io.cc
  scene.cc
  capture.cc
  approach_sign.cc
  harvest_world.cc
  harvest_policies.cc
  harvest_episode.cc
  harvest_run.cc
  harvest_svg.cc
)
target_link_libraries(seereach_sim
  PUBLIC seereach_core seereach_reconstruction seereach_labeling ${OpenCV_LIBS}
  PRIVATE embree assimp::assimp)
# Shipped cultivars and meshes (sim/cultivar.h, DefaultDataDir): installed
# beside the binary, the source tree's for binaries in the build tree;
# $SEEREACH_DATA_DIR overrides at run time.
target_compile_definitions(seereach_sim PRIVATE SEEREACH_DEFAULT_DATA_DIR="${PROJECT_SOURCE_DIR}/data")
set_property(SOURCE cultivar.cc APPEND PROPERTY COMPILE_DEFINITIONS
             SEEREACH_BUILD_DIR="${PROJECT_BINARY_DIR}" SEEREACH_BIN_TO_DATADIR="${SEEREACH_BIN_TO_DATADIR}")

# Procedural unit meshes (berry, leaf, cane, post, ground) used by the
# renderer's tests and benchmark.
add_subdirectory(tools)
