# Tests of pipeline/ (one seereach_add_test block per test binary).

seereach_add_test(import_export_cli_test NEEDS_BINARY SOURCES import_export_cli_test.cc
                  LIBS seereach_core seereach_test_subprocess)

seereach_add_test(cli_test NEEDS_BINARY SOURCES cli_test.cc LIBS seereach_core seereach_test_subprocess)

seereach_add_test(sim_cli_test NEEDS_BINARY SOURCES sim_cli_test.cc LIBS seereach_core seereach_test_subprocess)

seereach_add_test(colmap_compare_test NEEDS_BINARY SOURCES colmap_compare_test.cc
                  LIBS seereach_io seereach_test_subprocess)

# `seereach run` / merge / slurm (pipeline/run.h).
seereach_add_test(run_config_test SOURCES run_config_test.cc LIBS seereach_batch)
seereach_add_test(run_determinism_test NEEDS_BINARY SOURCES run_determinism_test.cc LIBS seereach_batch seereach_test_subprocess)
seereach_add_test(run_kill_resume_test NEEDS_BINARY SOURCES run_kill_resume_test.cc LIBS seereach_batch seereach_test_subprocess)
seereach_add_test(shard_merge_test NEEDS_BINARY SOURCES shard_merge_test.cc LIBS seereach_batch seereach_test_subprocess)
seereach_add_test(slurm_test NEEDS_BINARY SOURCES slurm_test.cc LIBS seereach_batch seereach_test_subprocess)
seereach_add_test(sample_plan_cli_test NEEDS_BINARY SOURCES sample_plan_cli_test.cc LIBS seereach_core seereach_test_subprocess)

seereach_add_test(belief_label_cli_test NEEDS_BINARY SOURCES belief_label_cli_test.cc
  LIBS seereach_labeling seereach_test_subprocess)

seereach_add_test(audit_browser_test NEEDS_BINARY SOURCES audit_browser_test.cc
  LIBS seereach_core seereach_test_subprocess ${OpenCV_LIBS})

seereach_add_test(harvest_cli_test NEEDS_BINARY SOURCES harvest_cli_test.cc LIBS seereach_sim seereach_test_subprocess)

# The stage option tables against the subcommands and the configuration schema.
seereach_add_test(stage_options_test SOURCES stage_options_test.cc LIBS seereach_pipeline)
