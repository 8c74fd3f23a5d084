include(GoogleTest)

# Shared helpers for tests: where ../shared/data is, temporary folders.
add_library(telemesh_test_support STATIC support/test_data.cpp
            support/redis_server.cpp)
target_include_directories(telemesh_test_support PUBLIC ${PROJECT_SOURCE_DIR}/tests)
target_compile_options(telemesh_test_support PRIVATE ${TELEMESH_WARNINGS})
target_compile_definitions(telemesh_test_support PRIVATE TELEMESH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(telemesh_test_support PUBLIC telemesh::core GTest::gtest)

# One folder per stage, mirroring src/telemesh/.
file(GLOB _test_dirs LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir IN LISTS _test_dirs)
  # The command-line tests run the program, which the sanitizer build does not have.
  if(dir MATCHES "/cli$" AND NOT TARGET telemesh)
    continue()
  endif()
  if(IS_DIRECTORY ${dir} AND EXISTS ${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()

# Every GoogleTest executable, and nothing else: the sanitizer pass of scripts/test builds only this.
get_property(_unit_tests GLOBAL PROPERTY TELEMESH_UNIT_TESTS)
add_custom_target(unit_tests DEPENDS ${_unit_tests})
