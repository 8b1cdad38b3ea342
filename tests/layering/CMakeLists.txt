# The layering rule (cmake/Layering.cmake) refuses a wrong link: a tiny
# project configured with and without one.
add_test(NAME layering_rule_test
         COMMAND ${CMAKE_COMMAND} -DSEEREACH_SOURCE_DIR=${PROJECT_SOURCE_DIR}
                 -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/work -P ${CMAKE_CURRENT_SOURCE_DIR}/check_layering.cmake)
set_tests_properties(layering_rule_test PROPERTIES TIMEOUT 120)
