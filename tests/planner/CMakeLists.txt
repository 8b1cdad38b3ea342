# Tests of the viewpoint planners (planner/).
seereach_add_test(planner_active_viewpoint_test SOURCES active_viewpoint_test.cc LIBS seereach_planner)
seereach_add_test(planner_active_viewpoint_cli_test NEEDS_BINARY SOURCES active_viewpoint_cli_test.cc
                  LIBS seereach_core seereach_test_subprocess)
