# Tests of experiment/ (the experiment runner).
seereach_add_test(experiment_stats_test SOURCES stats_test.cc LIBS seereach_experiment)
seereach_add_test(experiment_config_test SOURCES config_test.cc LIBS seereach_experiment seereach_trainer)
# experiments/smoke.yaml through the executable, and its report in Chromium:
# about 2 minutes on 2 idle cores, far more on a shared machine, so its own
# timeout instead of seereach_add_test's 600 s.
add_executable(experiment_smoke_test smoke_test.cc)
target_link_libraries(experiment_smoke_test PRIVATE seereach_core seereach_test_subprocess GTest::gtest GTest::gtest_main)
target_compile_definitions(experiment_smoke_test PRIVATE SEEREACH_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                           SEEREACH_BIN="$<TARGET_FILE:seereach>")
add_dependencies(experiment_smoke_test seereach)
gtest_discover_tests(experiment_smoke_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 2400)
