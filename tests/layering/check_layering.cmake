# layering_rule_test: configures tests/layering/project twice, with the
# allowed link only (must succeed) and with core linking sim (must fail
# with the rule's message naming the link).
#   cmake -DSEEREACH_SOURCE_DIR=... -DWORK_DIR=... -P check_layering.cmake
set(project "${SEEREACH_SOURCE_DIR}/tests/layering/project")
set(layering "${SEEREACH_SOURCE_DIR}/cmake/Layering.cmake")
file(REMOVE_RECURSE "${WORK_DIR}")

execute_process(COMMAND ${CMAKE_COMMAND} -S ${project} -B ${WORK_DIR}/good -DSEEREACH_LAYERING_FILE=${layering}
                RESULT_VARIABLE good_rc OUTPUT_VARIABLE good_out ERROR_VARIABLE good_err)
if(NOT good_rc EQUAL 0)
  message(FATAL_ERROR "the allowed link (sim -> core) was refused:\n${good_out}\n${good_err}")
endif()

execute_process(COMMAND ${CMAKE_COMMAND} -S ${project} -B ${WORK_DIR}/bad -DSEEREACH_LAYERING_FILE=${layering}
                        -DSEEREACH_BAD_LINK=ON
                RESULT_VARIABLE bad_rc OUTPUT_VARIABLE bad_out ERROR_VARIABLE bad_err)
if(bad_rc EQUAL 0)
  message(FATAL_ERROR "core -> sim (a library above it) was accepted:\n${bad_out}\n${bad_err}")
endif()
if(NOT bad_err MATCHES "seereach_core \\(core\\) links seereach_sim \\(sim\\)")
  message(FATAL_ERROR "configuration failed, but not with the layering rule's message:\n${bad_err}")
endif()
message(STATUS "allowed link accepted; core -> sim refused as expected")
file(REMOVE_RECURSE "${WORK_DIR}")
