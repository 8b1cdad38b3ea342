# Tests mirror the source folders. seereach_add_test(NAME SOURCES ... LIBS ...)
# builds one GoogleTest binary and registers its tests with CTest.
set(SEEREACH_TEST_DATA_DIR "${PROJECT_SOURCE_DIR}/tests")
set(SEEREACH_BIN "$<TARGET_FILE:seereach>")

function(seereach_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main GTest::gmock)
  target_compile_definitions(${name} PRIVATE
    SEEREACH_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    SEEREACH_BIN="$<TARGET_FILE:seereach>")
  add_dependencies(${name} seereach)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

add_subdirectory(support)
add_subdirectory(labeling)

add_subdirectory(schemas)
add_subdirectory(core)
add_subdirectory(pipeline)
add_subdirectory(bad_inputs)
add_subdirectory(sim)
add_subdirectory(reconstruction)
