# Warnings that project targets treat as errors (docs/CONTRIBUTING.md, "Code style").
set(TELEMESH_WARNINGS -Wall -Wextra -Wpedantic -Wconversion -Wshadow -Werror)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # GCC 12 at -O3 reports std::vector<small struct>::resize as writing into a region of size 0 (false positives,
  # GCC bugs 105651 and 106199); the sanitizer build checks real overflows.
  list(APPEND TELEMESH_WARNINGS -Wno-stringop-overflow)
elseif(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  # clang's -Wconversion also warns on every signed/unsigned mix (GCC's does not); the GCC builds hold the code to
  # the same -Wconversion, and the clang build (sanitizers, fuzzers) to the rest.
  # Branch-free `&`/`|` on booleans in the pixel loops is deliberate.
  list(APPEND TELEMESH_WARNINGS -Wno-sign-conversion -Wno-implicit-int-float-conversion
       -Wno-bitwise-instead-of-logical)
endif()

# telemesh_add_stage(NAME SOURCES ... DEPENDS ... [PUBLIC_LIBS ...] [PRIVATE_LIBS ...])
# Builds the static library telemesh_<NAME>, aliased telemesh::<NAME>. DEPENDS lists other stages; the allowed
# edges are in docs/ARCHITECTURE.md and checked by scripts/check-deps.
function(telemesh_add_stage name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPENDS;PUBLIC_LIBS;PRIVATE_LIBS" ${ARGN})
  add_library(telemesh_${name} STATIC ${ARG_SOURCES})
  add_library(telemesh::${name} ALIAS telemesh_${name})
  target_include_directories(telemesh_${name} PUBLIC ${PROJECT_SOURCE_DIR}/src)
  target_compile_options(telemesh_${name} PRIVATE ${TELEMESH_WARNINGS})
  if(TELEMESH_FUZZ AND name IN_LIST TELEMESH_FUZZED_STAGES)
    target_compile_options(telemesh_${name} PRIVATE -fsanitize=fuzzer-no-link)
  endif()
  foreach(dep IN LISTS ARG_DEPENDS)
    target_link_libraries(telemesh_${name} PUBLIC telemesh::${dep})
  endforeach()
  target_link_libraries(telemesh_${name} PUBLIC ${ARG_PUBLIC_LIBS} PRIVATE ${ARG_PRIVATE_LIBS})
  telemesh_unity(telemesh_${name})
  set_property(GLOBAL APPEND PROPERTY TELEMESH_STAGES telemesh::${name})
endfunction()

# telemesh_unity(TARGET): compiles TARGET in unity batches when TELEMESH_UNITY is on.
function(telemesh_unity target)
  if(TELEMESH_UNITY)
    set_target_properties(${target} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE ${TELEMESH_UNITY_BATCH})
    if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
      # In a batch every source is an included file, so GCC takes a class with a member of a type from the file's
      # anonymous namespace (the pimpl structs) for one that a header shares between files.
      target_compile_options(${target} PRIVATE -Wno-subobject-linkage)
    endif()
  endif()
endfunction()

# telemesh_add_feature(NAME): records an optional feature that this build has, for `telemesh --version`.
function(telemesh_add_feature name)
  set_property(GLOBAL APPEND PROPERTY TELEMESH_FEATURES ${name})
endfunction()

# telemesh_add_test(NAME SOURCES ... LIBS ... [SHARED_FIXTURES Suite ...] [INTEGRATION_TESTS Pattern ...]): one
# GoogleTest executable registered with CTest, one CTest test per GoogleTest test (label `unit`). A suite in
# SHARED_FIXTURES is one CTest test instead, so its SetUpTestSuite (an expensive shared fixture such as a rendered
# studio frame) runs once rather than once per test. Tests matching an INTEGRATION_TESTS pattern (GoogleTest filter
# syntax, e.g. `Suite.Name` or `Suite.*`: long accuracy runs over real data) are labelled `integration` instead and
# run only in the optimized build, which then builds this executable with the programs; the sanitizer build leaves
# them out.
function(telemesh_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS;SHARED_FIXTURES;INTEGRATION_TESTS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_compile_options(${name} PRIVATE ${TELEMESH_WARNINGS})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} telemesh_test_support GTest::gtest GTest::gmock GTest::gtest_main)
  set(_env "TELEMESH_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  set(_filter "")
  foreach(suite IN LISTS ARG_SHARED_FIXTURES)
    add_test(NAME ${suite} COMMAND ${name} --gtest_filter=${suite}.*)
    set_tests_properties(${suite} PROPERTIES LABELS unit ENVIRONMENT "${_env}"
                                             SKIP_REGULAR_EXPRESSION "\\[  SKIPPED \\]")
    string(APPEND _filter "${suite}.*:")
  endforeach()
  string(JOIN ":" _integration ${ARG_INTEGRATION_TESTS})
  if(_integration)
    string(APPEND _filter "${_integration}")
  endif()
  if(_filter)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_FILTER "-${_filter}"
                         PROPERTIES LABELS unit ENVIRONMENT "${_env}")
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS unit ENVIRONMENT "${_env}")
  endif()
  if(_integration AND NOT TELEMESH_SANITIZE AND NOT TELEMESH_FUZZ)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_FILTER "${_integration}"
                         PROPERTIES LABELS integration ENVIRONMENT "${_env}")
    set_property(GLOBAL APPEND PROPERTY TELEMESH_INTEGRATION_TESTS ${name})
  endif()
  set_property(GLOBAL APPEND PROPERTY TELEMESH_UNIT_TESTS ${name})
endfunction()

# telemesh_add_bench(NAME SOURCES ... LIBS ...): one Google Benchmark executable.
function(telemesh_add_bench name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_compile_options(${name} PRIVATE ${TELEMESH_WARNINGS})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} benchmark::benchmark benchmark::benchmark_main)
  set_property(GLOBAL APPEND PROPERTY TELEMESH_BENCHES ${name})
endfunction()

# telemesh_add_fuzzer(NAME SOURCES ... LIBS ...): one libFuzzer target.
function(telemesh_add_fuzzer name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer-no-link)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  set_property(GLOBAL APPEND PROPERTY TELEMESH_FUZZERS ${name})
endfunction()
