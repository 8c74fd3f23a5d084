get_property(_features GLOBAL PROPERTY TELEMESH_FEATURES)
if(_features)
  list(JOIN _features ", " TELEMESH_FEATURES_TEXT)
else()
  set(TELEMESH_FEATURES_TEXT "none")
endif()
add_custom_target(telemesh_build_info
  COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/build_info.hpp
          -DVERSION=${PROJECT_VERSION} -DBUILD_TYPE=${CMAKE_BUILD_TYPE} "-DFEATURES=${TELEMESH_FEATURES_TEXT}"
          -DGIT=${GIT_EXECUTABLE} -P ${PROJECT_SOURCE_DIR}/cmake/WriteBuildInfo.cmake
  BYPRODUCTS ${CMAKE_CURRENT_BINARY_DIR}/build_info.hpp
  COMMENT "build info")

file(GLOB TELEMESH_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(telemesh ${TELEMESH_APP_SOURCES})
add_dependencies(telemesh telemesh_build_info)
target_include_directories(telemesh PRIVATE ${CMAKE_CURRENT_BINARY_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(telemesh PRIVATE ${TELEMESH_WARNINGS})
# Benchmarks find their peer runners (bench/peers/) in the source tree the binary was built from.
target_compile_definitions(telemesh PRIVATE TELEMESH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
get_property(_stages GLOBAL PROPERTY TELEMESH_STAGES)
target_link_libraries(telemesh PRIVATE ${_stages} CLI11::CLI11 spdlog::spdlog nlohmann_json::nlohmann_json)
# Most of the program's files include the command-line and logging headers (cli.hpp).
telemesh_precompile(telemesh <CLI/CLI.hpp> <nlohmann/json.hpp> <spdlog/spdlog.h>)
telemesh_unity(telemesh)
