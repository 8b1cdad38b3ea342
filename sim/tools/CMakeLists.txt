# Builders of the shipped unit meshes and the program that writes them.
add_library(seereach_mesh_shapes mesh_shapes.cc)
target_link_libraries(seereach_mesh_shapes PUBLIC seereach_core)

add_executable(seereach_make_meshes make_meshes.cc)
target_link_libraries(seereach_make_meshes PRIVATE seereach_mesh_shapes CLI11::CLI11)
