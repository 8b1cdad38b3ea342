# Runs the real seereach binary on malformed sessions (cases/*.json).
add_library(seereach_test_subprocess STATIC subprocess.cc)
target_include_directories(seereach_test_subprocess PUBLIC ${PROJECT_SOURCE_DIR})

seereach_add_test(bad_inputs_test NEEDS_BINARY SOURCES bad_inputs_test.cc LIBS seereach_core seereach_test_subprocess)
