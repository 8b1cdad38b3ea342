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
option(SEEREACH_FUZZ "libFuzzer targets for the parsers (needs clang and SEEREACH_SANITIZE=address; see scripts/fuzz)" OFF)
option(SEEREACH_TORCH "Build the libtorch half: trainer, model export, experiments and seereach-torch" ON)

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

# The normal build's debug information (-g) stays in a .dwo file beside
# each object (split DWARF) instead of being copied into every executable
# that links it: 6.7 of the build folder's 9.2 GB were those copies, about
# 90 executables of up to 400 MB, and CI's disk is not always that large.
# gdb and perf find the .dwo files through the objects' paths. Split DWARF
# makes GCC add name tables for gdb to every object (another 200 MB in the
# larger executables, and -gno-pubnames does not remove them); lld's
# --gdb-index turns them into one index and drops them.
find_program(SEEREACH_LLD ld.lld)
if(NOT SEEREACH_SANITIZER)
  add_compile_options(-gsplit-dwarf)
  if(SEEREACH_LLD)
    add_link_options(-fuse-ld=lld -Wl,--gdb-index)
  endif()
endif()

# Fuzz builds (scripts/fuzz, scripts/test-sanitize-layers) are clang ASan +
# UBSan builds whose every translation unit also carries libFuzzer's coverage
# instrumentation, so one set of objects serves the fuzz targets and the
# sanitizer tests.
if(SEEREACH_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "SEEREACH_FUZZ=ON needs clang (CC=clang CXX=clang++), not ${CMAKE_CXX_COMPILER_ID}")
  endif()
  if(NOT SEEREACH_SANITIZER STREQUAL "address")
    message(FATAL_ERROR "SEEREACH_FUZZ=ON needs SEEREACH_SANITIZE=address")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
# Debian 12's clang (14) cannot compile libtorch 1.13's headers as C++20:
# C++20's constexpr std::vector destructor needs c10::IValue complete where
# ATen's List.h has it forward-declared only.
if(SEEREACH_TORCH AND CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "clang cannot compile libtorch 1.13's headers as C++20; configure with -DSEEREACH_TORCH=OFF "
                      "(no trainer, model export, experiments or seereach-torch) or build with GCC")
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
if(SEEREACH_TORCH)
  add_subdirectory(trainer)
endif()
add_subdirectory(policy)
add_subdirectory(policy_export)
if(SEEREACH_TORCH)
  add_subdirectory(experiment)
endif()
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
install(TARGETS seereach RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
if(SEEREACH_TORCH)
  install(TARGETS seereach-torch RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()
install(DIRECTORY data/ DESTINATION ${SEEREACH_INSTALL_DATADIR}/data)
install(DIRECTORY schemas/ DESTINATION ${SEEREACH_INSTALL_DATADIR}/schemas)

# Every seereach library links only libraries at or below its level
# (docs/design.md §5); checked now that every target exists.
seereach_check_layering()
