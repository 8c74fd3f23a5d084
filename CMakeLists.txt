cmake_minimum_required(VERSION 3.25)
project(telemesh VERSION 0.1.0 LANGUAGES C CXX)

# C++20 everywhere: the project's own Expected<T> (core/expected.hpp) stands in for std::expected, because the
# libFuzzer builds use clang 14, which cannot compile GCC 12's <expected>.
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(TELEMESH_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(TELEMESH_FUZZ "Build the libFuzzer targets under fuzz/ (needs clang)" OFF)
option(TELEMESH_TESTS "Build the unit tests" ON)
option(TELEMESH_BENCH "Build the Google Benchmark micro-benchmarks" ON)
# Precompiled headers: each stage and the program parse Eigen, TBB, fmt and the standard headers once instead of once
# per file (about a third of the program's compile time). OFF checks that every file includes what it uses.
option(TELEMESH_PCH "Precompile the heavy third-party headers per target" ON)
# Unity builds: each stage and the program compile their sources in a few batches of TELEMESH_UNITY_BATCH files, so
# the shared headers are parsed, and their inline functions and templates optimised, once per batch instead of once
# per file. The sanitizer and fuzz builds compile file by file.
if(TELEMESH_SANITIZE OR TELEMESH_FUZZ)
  set(_unity_default OFF)
else()
  set(_unity_default ON)
endif()
option(TELEMESH_UNITY "Compile each stage and the program as unity batches" ${_unity_default})
set(TELEMESH_UNITY_BATCH 16 CACHE STRING "Source files per unity batch (TELEMESH_UNITY)")
if(TELEMESH_FUZZ AND TELEMESH_UNITY)
  message(STATUS "TELEMESH_FUZZ is on: TELEMESH_UNITY turned off")
  set(TELEMESH_UNITY OFF CACHE BOOL "Compile each stage and the program as unity batches" FORCE)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  if(TELEMESH_PCH)
    # ccache caches compiles that use a precompiled header only with these sloppiness options (ccache's manual,
    # "Precompiled headers": the project's headers use neither __DATE__ nor __TIME__).
    set(_ccache ${CMAKE_COMMAND} -E env CCACHE_SLOPPINESS=pch_defines,time_macros ${CCACHE_PROGRAM})
  else()
    set(_ccache ${CCACHE_PROGRAM})
  endif()
  set(CMAKE_CXX_COMPILER_LAUNCHER ${_ccache})
  set(CMAKE_C_COMPILER_LAUNCHER ${_ccache})
endif()

if(TELEMESH_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(TELEMESH_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "TELEMESH_FUZZ needs clang (configure with CXX=clang++)")
  endif()
  # The sanitizer build (scripts/build --asan) is this one build with the unit tests on: the same
  # ASan+UBSan objects serve the unit tests and the libFuzzer targets, so the tree compiles once. Only the
  # stages that fuzzers exercise (TELEMESH_FUZZED_STAGES) and the fuzzers themselves carry libFuzzer's coverage
  # instrumentation: its comparison tracing slows the other stages' unit tests several times over.
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
  set(TELEMESH_FUZZED_STAGES core io codec fusion fleet)
endif()

include(cmake/Dependencies.cmake)
include(cmake/TelemeshStage.cmake)
include(cmake/Version.cmake)

# telemesh_precompile(TARGET HEADER ...): adds headers to TARGET's precompiled header (when TELEMESH_PCH is on).
# Every stage and the program get TELEMESH_PCH_HEADERS; a stage's CMakeLists adds what only it includes often.
set(TELEMESH_PCH_HEADERS <algorithm> <array> <cmath> <cstdint> <cstring> <filesystem> <limits> <memory> <optional>
    <span> <string> <string_view> <vector> <Eigen/Core> <Eigen/Geometry> <fmt/format.h> <tbb/blocked_range.h>
    <tbb/parallel_for.h> <tbb/parallel_reduce.h> <tbb/task_arena.h>)
if(TELEMESH_PCH AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # With the standard headers precompiled, GCC 12 at -O3 reports moves of std::string into a vector as reading past
  # the string (the false positives of GCC bugs 105651 and 106199 again, as -Warray-bounds and
  # -Wstringop-overread); the sanitizer build checks real overflows.
  list(APPEND TELEMESH_WARNINGS -Wno-array-bounds -Wno-stringop-overread)
endif()
function(telemesh_precompile target)
  if(TELEMESH_PCH)
    target_precompile_headers(${target} PRIVATE ${ARGN})
    if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
      # Without a timestamp in the PCH, ccache can cache the files that use it (ccache's manual).
      target_compile_options(${target} PRIVATE "SHELL:-Xclang -fno-pch-timestamp")
    endif()
  endif()
endfunction()

add_subdirectory(src/telemesh)
if(NOT TELEMESH_FUZZ)
  add_subdirectory(apps/telemesh)
endif()
# With GCC, the stages that add no headers of their own share core's precompiled header (the same headers and
# flags; GCC checks that the macros the header uses are defined alike, and -Winvalid-pch with -Werror stops the build
# when they are not) instead of each precompiling the same headers. Clang rejects a precompiled header whose
# command-line macros differ, so its builds keep one per stage.
get_property(_stages GLOBAL PROPERTY TELEMESH_STAGES)
foreach(_stage IN LISTS _stages)
  get_target_property(_target ${_stage} ALIASED_TARGET)
  get_target_property(_own ${_target} PRECOMPILE_HEADERS)
  if(TELEMESH_PCH AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND NOT _own AND NOT _target STREQUAL "telemesh_core")
    target_precompile_headers(${_target} REUSE_FROM telemesh_core)
  else()
    telemesh_precompile(${_target} ${TELEMESH_PCH_HEADERS})
  endif()
endforeach()
if(TARGET telemesh)
  telemesh_precompile(telemesh ${TELEMESH_PCH_HEADERS})
endif()

if(TELEMESH_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(TELEMESH_BENCH AND NOT TELEMESH_FUZZ AND NOT TELEMESH_SANITIZE)
  add_subdirectory(bench)
endif()
if(TELEMESH_FUZZ)
  add_subdirectory(fuzz)
endif()

# Everything but the unit tests: the program, the micro-benchmarks, the peers and the integration tests
# (scripts/build --programs; the Release pass of scripts/test, whose unit tests run in the sanitizer build).
if(TARGET telemesh)
  get_property(_benches GLOBAL PROPERTY TELEMESH_BENCHES)
  # The test executables that hold integration tests (telemesh_add_test INTEGRATION_TESTS) come with the programs.
  get_property(_integration_tests GLOBAL PROPERTY TELEMESH_INTEGRATION_TESTS)
  set(_programs telemesh ${_benches} ${_integration_tests})
  if(TARGET telemesh_pcl_mesh)
    list(APPEND _programs telemesh_pcl_mesh)
  endif()
  add_custom_target(programs DEPENDS ${_programs})
endif()
