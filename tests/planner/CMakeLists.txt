# Tests of the viewpoint planners (planner/).
seereach_add_test(planner_active_viewpoint_test SOURCES active_viewpoint_test.cc LIBS seereach_planner)
