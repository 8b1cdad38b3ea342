add_library(seereach_pipeline
  cli.cc
  command_validate.cc
  command_info.cc
  command_triangulate.cc
  command_sim.cc
  command_evaluate.cc
  evaluate.cc
  command_import.cc
  command_export.cc)
target_link_libraries(seereach_pipeline PUBLIC seereach_core seereach_reconstruction seereach_sim CLI11::CLI11)

add_executable(seereach main.cc)
target_link_libraries(seereach PRIVATE seereach_pipeline)
set_target_properties(seereach PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
