# A two-level project checked by seereach's layering rule
# (cmake/Layering.cmake): sim links core, as it may; with
# -DSEEREACH_BAD_LINK=ON core also links sim, which the rule must refuse.
cmake_minimum_required(VERSION 3.25)
project(layering_check LANGUAGES C)
option(SEEREACH_BAD_LINK "core links sim (a library above it)" OFF)
include(${SEEREACH_LAYERING_FILE})
add_subdirectory(core)
add_subdirectory(sim)
if(SEEREACH_BAD_LINK)
  target_link_libraries(seereach_core PRIVATE seereach_sim)
endif()
seereach_check_layering()
