# Google Benchmark micro-benchmarks, one folder per stage (mirrors src/telemesh/).
file(GLOB _bench_dirs LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir IN LISTS _bench_dirs)
  if(IS_DIRECTORY ${dir} AND EXISTS ${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()

# The PCL peer of `telemesh bench telepresence --peers` (bench/peers/pcl_mesh.cpp), only where PCL is installed
# (scripts/setup --peers); nothing else needs it. It lands beside the telemesh binary, which runs it from there.
find_package(PCL 1.10 QUIET COMPONENTS common search kdtree features surface)
if(PCL_FOUND)
  add_executable(telemesh_pcl_mesh ${CMAKE_CURRENT_SOURCE_DIR}/peers/pcl_mesh.cpp)
  target_include_directories(telemesh_pcl_mesh SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
  target_compile_definitions(telemesh_pcl_mesh PRIVATE ${PCL_DEFINITIONS})
  target_compile_options(telemesh_pcl_mesh PRIVATE ${TELEMESH_WARNINGS})
  target_link_libraries(telemesh_pcl_mesh PRIVATE ${PCL_LIBRARIES} telemesh::io telemesh::core
                        nlohmann_json::nlohmann_json)
  set_target_properties(telemesh_pcl_mesh PROPERTIES RUNTIME_OUTPUT_DIRECTORY $<TARGET_FILE_DIR:telemesh>)
  message(STATUS "PCL ${PCL_VERSION}: building the PCL peer (telemesh_pcl_mesh)")
  # The ground peer of `telemesh bench fleet --peers` (bench/peers/pcl_ground.cpp).
  find_package(PCL 1.10 QUIET COMPONENTS common io filters segmentation)
  add_executable(telemesh_pcl_ground ${CMAKE_CURRENT_SOURCE_DIR}/peers/pcl_ground.cpp)
  target_include_directories(telemesh_pcl_ground SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
  target_compile_definitions(telemesh_pcl_ground PRIVATE ${PCL_DEFINITIONS})
  target_compile_options(telemesh_pcl_ground PRIVATE ${TELEMESH_WARNINGS})
  target_link_libraries(telemesh_pcl_ground PRIVATE ${PCL_LIBRARIES} nlohmann_json::nlohmann_json)
  set_target_properties(telemesh_pcl_ground PROPERTIES RUNTIME_OUTPUT_DIRECTORY $<TARGET_FILE_DIR:telemesh>)
else()
  message(STATUS "PCL not found: bench telepresence --peers skips the PCL peer")
endif()
