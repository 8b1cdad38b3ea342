# Tests of pipeline/ (one seereach_add_test block per test binary).

seereach_add_test(import_export_cli_test NEEDS_BINARY SOURCES import_export_cli_test.cc LIBS seereach_reconstruction)

seereach_add_test(cli_test NEEDS_BINARY SOURCES cli_test.cc LIBS seereach_core seereach_test_subprocess)

seereach_add_test(sim_cli_test NEEDS_BINARY SOURCES sim_cli_test.cc LIBS seereach_test_subprocess)

seereach_add_test(colmap_compare_test NEEDS_BINARY SOURCES colmap_compare_test.cc
                  LIBS seereach_core seereach_test_subprocess)
