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

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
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
  set(TELEMESH_FUZZED_STAGES core io codec)
endif()

include(cmake/Dependencies.cmake)
include(cmake/TelemeshStage.cmake)
include(cmake/Version.cmake)

add_subdirectory(src/telemesh)
if(NOT TELEMESH_FUZZ)
  add_subdirectory(apps/telemesh)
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

# Everything but the unit tests: the program, the micro-benchmarks and the peers (scripts/build --programs; the
# Release pass of scripts/test, whose unit tests run in the sanitizer build).
if(TARGET telemesh)
  get_property(_benches GLOBAL PROPERTY TELEMESH_BENCHES)
  set(_programs telemesh ${_benches})
  if(TARGET telemesh_pcl_mesh)
    list(APPEND _programs telemesh_pcl_mesh)
  endif()
  add_custom_target(programs DEPENDS ${_programs})
endif()
