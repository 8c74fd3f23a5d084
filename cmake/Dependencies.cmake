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

if(TELEMESH_TESTS)
  find_package(GTest REQUIRED)
endif()
if(TELEMESH_BENCH AND NOT TELEMESH_FUZZ AND NOT TELEMESH_SANITIZE)
  find_package(benchmark REQUIRED)
endif()

# Optional features, reported by `telemesh --version`.
set(TELEMESH_FEATURES "")
