# Tests of core/ (one seereach_add_test block per test binary).

seereach_add_test(json_test SOURCES json_test.cc LIBS seereach_core)
seereach_add_test(rng_test SOURCES rng_test.cc LIBS seereach_core)
seereach_add_test(parallel_test SOURCES parallel_test.cc LIBS seereach_core)
seereach_add_test(atomic_file_test SOURCES atomic_file_test.cc LIBS seereach_core)
seereach_add_test(session_test SOURCES session_test.cc LIBS seereach_core)
seereach_add_test(validate_test SOURCES validate_test.cc LIBS seereach_core)

seereach_add_test(camera_model_test SOURCES camera_model_test.cc LIBS seereach_io)
