# Tests of the edge runtime (policy/).
seereach_add_test(policy_runtime_test SOURCES runtime_test.cc LIBS seereach_policy)
seereach_add_test(policy_model_file_test SOURCES model_file_test.cc LIBS seereach_policy)
# Own binary: it replaces the global allocation functions to count them.
seereach_add_test(policy_no_alloc_test SOURCES no_alloc_test.cc LIBS seereach_policy)
seereach_add_test(policy_two_rate_test SOURCES two_rate_test.cc LIBS seereach_policy)
