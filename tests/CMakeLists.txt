# Tests mirror the source folders. seereach_add_test(NAME [NEEDS_BINARY] SOURCES ... LIBS ...)
# builds one GoogleTest binary and registers its tests with CTest.
set(SEEREACH_TEST_DATA_DIR "${PROJECT_SOURCE_DIR}/tests")
# Per-test limit. Sanitizer builds run 5-12x slower (the smoke train with its
# 200 closed-loop episodes took over 600 s under ASan on a loaded 2-core
# machine), so they get three times as long.
if(SEEREACH_SANITIZER)
  set(SEEREACH_TEST_TIMEOUT_S 1800)
else()
  set(SEEREACH_TEST_TIMEOUT_S 600)
endif()

# Tests that run the `seereach` executable (SEEREACH_BIN) say NEEDS_BINARY,
# so library tests build without waiting for (or linking) the whole CLI.
function(seereach_add_test name)
  cmake_parse_arguments(ARG "NEEDS_BINARY" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main GTest::gmock)
  target_compile_definitions(${name} PRIVATE SEEREACH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  if(ARG_NEEDS_BINARY)
    # 0 in a build without libtorch (SEEREACH_TORCH=OFF): no seereach-torch beside seereach.
    target_compile_definitions(${name} PRIVATE SEEREACH_HAS_TORCH=$<BOOL:${SEEREACH_TORCH}>)
    target_compile_definitions(${name} PRIVATE SEEREACH_BIN="$<TARGET_FILE:seereach>")
    add_dependencies(${name} seereach)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${SEEREACH_TEST_TIMEOUT_S})
endfunction()

add_subdirectory(support)
add_subdirectory(labeling)

add_subdirectory(schemas)
add_subdirectory(core)
add_subdirectory(io)
add_subdirectory(pipeline)
add_subdirectory(bad_inputs)
add_subdirectory(sim)
add_subdirectory(dataset)
add_subdirectory(reconstruction)
if(SEEREACH_TORCH)
  add_subdirectory(trainer)
endif()
add_subdirectory(policy)
if(SEEREACH_TORCH)
  add_subdirectory(experiment)
endif()
add_subdirectory(layering)
add_subdirectory(format)
if(SEEREACH_TORCH)
  add_subdirectory(install)  # also checks the installed seereach-torch
endif()
add_subdirectory(planner)
