add_library(seereach_reconstruction
  triangulation.cc
  bundle_adjustment.cc
  covariance.cc
  cramer_rao.cc
  objects.cc
  evaluation.cc
  reconstruction_io.cc
  triangulate.cc
  depth_merge.cc
  association.cc
  depth_fusion.cc
  leaf_disk.cc
  leaf_outline.cc
  point_filters.cc
  sphere_fit.cc)
target_link_libraries(seereach_reconstruction PUBLIC seereach_core)
target_link_libraries(seereach_reconstruction PRIVATE Ceres::ceres)
# Depth fusion: PCL and OctoMap stay private to depth_fusion.cc.
target_include_directories(seereach_reconstruction PRIVATE ${PCL_INCLUDE_DIRS} ${OCTOMAP_INCLUDE_DIRS})
target_link_libraries(seereach_reconstruction PRIVATE ${PCL_LIBRARIES} ${OCTOMAP_LIBRARIES})
