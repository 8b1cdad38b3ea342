seereach_add_test(reconstruction_triangulation_test SOURCES triangulation_test.cc LIBS seereach_reconstruction)
seereach_add_test(reconstruction_adjustment_test SOURCES bundle_adjustment_test.cc LIBS seereach_reconstruction)
seereach_add_test(reconstruction_objects_test SOURCES objects_test.cc LIBS seereach_reconstruction)
seereach_add_test(reconstruction_triangulate_test NEEDS_BINARY SOURCES triangulate_test.cc
                  LIBS seereach_reconstruction seereach_test_subprocess)
seereach_add_test(reconstruction_association_test SOURCES association_test.cc LIBS seereach_reconstruction seereach_sim)
seereach_add_test(reconstruction_depth_fusion_test SOURCES depth_fusion_test.cc LIBS seereach_reconstruction seereach_sim)
seereach_add_test(reconstruction_cramer_rao_test SOURCES cramer_rao_test.cc LIBS seereach_reconstruction)
seereach_add_test(reconstruction_point_filters_test SOURCES point_filters_test.cc LIBS seereach_reconstruction)
seereach_add_test(reconstruction_depth_fusion_octomap_test SOURCES depth_fusion_octomap_test.cc
                  LIBS seereach_reconstruction seereach_sim ${OCTOMAP_LIBRARIES})
target_include_directories(reconstruction_depth_fusion_octomap_test PRIVATE ${OCTOMAP_INCLUDE_DIRS})
