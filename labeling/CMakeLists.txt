add_library(seereach_labeling
  criterion.cc
  disk_raycast.cc)
target_link_libraries(seereach_labeling PUBLIC seereach_core Eigen3::Eigen)
