# Every dependency comes from a Debian 12 package that scripts/setup installs.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(TBB REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(PNG REQUIRED)
find_package(JPEG REQUIRED)
find_package(ZLIB REQUIRED)
find_package(Threads REQUIRED)
find_package(meshoptimizer REQUIRED)  # meshing: decimation
# storage and fleet: the map store's SQLite file and the cluster's Redis client (Debian's hiredis 0.14, no TLS).
find_package(SQLite3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(HIREDIS REQUIRED hiredis)
# Only the include folder and the library: hiredis's pkg-config flags add -D_FILE_OFFSET_BITS=64 (the default on
# 64-bit targets), which would only make the precompiled headers unusable.
add_library(telemesh_hiredis INTERFACE IMPORTED)
target_include_directories(telemesh_hiredis SYSTEM INTERFACE ${HIREDIS_INCLUDE_DIRS})
target_link_libraries(telemesh_hiredis INTERFACE ${HIREDIS_LINK_LIBRARIES})

if(TELEMESH_TESTS)
  find_package(GTest REQUIRED)
endif()
if(TELEMESH_BENCH AND NOT TELEMESH_FUZZ AND NOT TELEMESH_SANITIZE)
  find_package(benchmark REQUIRED)
endif()

# Optional features, reported by `telemesh --version`.
set(TELEMESH_FEATURES "")
