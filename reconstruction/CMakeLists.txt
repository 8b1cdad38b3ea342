add_library(seereach_reconstruction
  camera_model.cc
  synthetic.cc)
target_link_libraries(seereach_reconstruction PUBLIC seereach_core)
