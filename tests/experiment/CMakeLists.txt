# Tests of experiment/ (the experiment runner).
seereach_add_test(experiment_stats_test SOURCES stats_test.cc LIBS seereach_experiment)
seereach_add_test(experiment_config_test SOURCES config_test.cc LIBS seereach_experiment seereach_trainer)
# experiments/smoke.yaml through the executable, and its report in Chromium.
seereach_add_test(experiment_smoke_test NEEDS_BINARY SOURCES smoke_test.cc LIBS seereach_core seereach_test_subprocess)
