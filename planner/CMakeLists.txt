# The viewpoint planners that drive the harvest simulator (docs/planner.md).
add_library(seereach_planner active_viewpoint.cc)
# OctoMap stays private to active_viewpoint.cc.
target_include_directories(seereach_planner PRIVATE ${OCTOMAP_INCLUDE_DIRS})
target_link_libraries(seereach_planner PUBLIC seereach_core seereach_labeling seereach_sim PRIVATE ${OCTOMAP_LIBRARIES})
