# Runs the real seereach binary on malformed sessions (cases/*.json).
seereach_add_test(bad_inputs_test NEEDS_BINARY SOURCES bad_inputs_test.cc LIBS seereach_core seereach_test_subprocess)
