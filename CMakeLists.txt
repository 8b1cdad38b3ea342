cmake_minimum_required(VERSION 3.25)
# C is enabled because PCL's config pulls VTK, which looks for MPI::MPI_C.
project(seereach VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

set(SEEREACH_SANITIZE "" CACHE STRING
    "Sanitizer build: address (AddressSanitizer + UndefinedBehaviorSanitizer), thread (ThreadSanitizer), or empty")
option(SEEREACH_BUILD_TESTS "Build the tests" ON)
option(SEEREACH_BUILD_BENCHMARKS "Build the Google Benchmark binaries" ON)
option(SEEREACH_WERROR "Treat compiler warnings as errors (CI turns it on)" OFF)
option(SEEREACH_FUZZ "libFuzzer targets for the parsers (needs clang; see scripts/fuzz)" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
  set(CMAKE_C_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
if(SEEREACH_WERROR)
  add_compile_options(-Werror)
endif()
# Sanitizer builds compile at -O1 with line tables only (-g1): enough for
# symbolised reports, and about half the compile time of -O2 -g on the
# Eigen/PCL/Ceres translation units. The later -O1 -g1 override the build
# type's flags.
if(SEEREACH_SANITIZE MATCHES "^(ON|on|On|TRUE|true|1|address)$")
  add_compile_options(-O1 -g1 -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
  # Under AddressSanitizer Eigen stops trusting malloc's 16-byte alignment
  # and switches to its own offset allocator, while Debian's PCL, built
  # without it, frees Eigen's memory with plain free: the two copies of
  # Eigen's aligned_malloc/free disagree (ASan: bad-free in
  # pcl::RandomSampleConsensus). Keep this build's Eigen on malloc, as PCL's
  # is; malloc stays 16-byte aligned under ASan on x86-64.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
  set(SEEREACH_SANITIZER address)
elseif(SEEREACH_SANITIZE STREQUAL "thread")
  add_compile_options(-O1 -g1 -fno-omit-frame-pointer -fsanitize=thread)
  add_link_options(-fsanitize=thread)
  set(SEEREACH_SANITIZER thread)
elseif(SEEREACH_SANITIZE AND NOT SEEREACH_SANITIZE MATCHES "^(OFF|off|Off|FALSE|false|0)$")
  message(FATAL_ERROR "SEEREACH_SANITIZE must be address, thread or empty, got '${SEEREACH_SANITIZE}'")
else()
  set(SEEREACH_SANITIZER "")
endif()

include(cmake/Dependencies.cmake)

# Version string compiled into the binary (also part of cache keys later).
set(SEEREACH_VERSION_STRING "${PROJECT_VERSION}")

include(GNUInstallDirs)
set(SEEREACH_INSTALL_DATADIR "${CMAKE_INSTALL_DATADIR}/seereach")
# The installed binary's way from its own folder to its data, compiled in
# (sim/cultivar.cc), so an installed tree can be moved as a whole.
file(RELATIVE_PATH SEEREACH_BIN_TO_DATADIR "/${CMAKE_INSTALL_BINDIR}" "/${SEEREACH_INSTALL_DATADIR}")
include(cmake/EmbedSchemas.cmake)
include(cmake/Layering.cmake)

add_subdirectory(core)
add_subdirectory(io)
add_subdirectory(reconstruction)
add_subdirectory(labeling)
add_subdirectory(sim)
add_subdirectory(planner)
add_subdirectory(dataset)
add_subdirectory(trainer)
add_subdirectory(policy)
add_subdirectory(policy_export)
add_subdirectory(experiment)
add_subdirectory(pipeline)
add_subdirectory(tools)

if(SEEREACH_BUILD_TESTS)
  enable_testing()
  include(GoogleTest)
  add_subdirectory(tests)
endif()
if(SEEREACH_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
if(SEEREACH_FUZZ)
  add_subdirectory(fuzz)
endif()

# `cmake --install BUILD --prefix P`: P/bin/seereach and P/bin/seereach-torch, the shipped data in
# P/share/seereach/data and the schemas in P/share/seereach/schemas. The
# binary finds its data relative to its own path (sim/cultivar.h).
install(TARGETS seereach seereach-torch RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY data/ DESTINATION ${SEEREACH_INSTALL_DATADIR}/data)
install(DIRECTORY schemas/ DESTINATION ${SEEREACH_INSTALL_DATADIR}/schemas)

# Every seereach library links only libraries at or below its level
# (docs/design.md §5); checked now that every target exists.
seereach_check_layering()
