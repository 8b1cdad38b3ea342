# Checks of the source text: the tree stays formatted as .clang-format says
# (scripts/check-format), and no statement draws twice from one random
# number generator, whose order would be the compiler's (scripts/check-rng-order).
add_test(NAME clang_format_test COMMAND ${PROJECT_SOURCE_DIR}/scripts/check-format)
set_tests_properties(clang_format_test PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77)
add_test(NAME rng_order_test COMMAND ${PROJECT_SOURCE_DIR}/scripts/check-rng-order ${PROJECT_SOURCE_DIR})
set_tests_properties(rng_order_test PROPERTIES TIMEOUT 120)
