# The tree stays formatted as .clang-format says (scripts/check-format).
add_test(NAME clang_format_test COMMAND ${PROJECT_SOURCE_DIR}/scripts/check-format)
set_tests_properties(clang_format_test PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77)
